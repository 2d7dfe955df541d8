// Issue 14: `chutelab ptv` with its defaults (settings chosen from the data, no --set) on a
// recording it did not make (issue_scene.h), unclipped and with every true peak at 2x full
// scale, scored against the exact truth (issue_score.h). A 12-frame cut of the issue's 30-frame
// sequence (same cameras, density and flow) keeps the suite short; the full sequence is
// measured by bench/ptv/ptv_issue_bench (bench/RESULTS.md).
#include <gtest/gtest.h>

#include "issue_score.h"

namespace chutelab::ptv {
namespace {

// The issue's bounds: yield >= 0.97, ghosts <= 0.5 %, position RMS <= 1.5x the propagated
// centroid noise, >= 90 % of true tracks >= 90 % complete; clipped: yield within 0.01 of the
// unclipped run and RMS <= 1.5x the unclipped run's.
TEST(Defaults, IssueSequenceUnclippedAndClipped) {
  testing::IssueSceneOptions o;
  o.frames = 12;  // 9600 true positions per run; tracks longer than 10 frames still counted
  const testing::Figures plain = testing::RunDefaults(o, "unclipped");
  EXPECT_GE(plain.yield, 0.97) << "measured " << plain.yield;
  EXPECT_LE(plain.ghosts, 0.005) << "measured " << plain.ghosts;
  EXPECT_LE(plain.rms_m / plain.expected_m, 1.5)
      << "measured " << plain.rms_m << " m, propagated " << plain.expected_m << " m";
  EXPECT_GE(plain.complete, 0.90) << "measured " << plain.complete;
  o.peak = 510;
  const testing::Figures clipped = testing::RunDefaults(o, "clipped");
  EXPECT_GE(clipped.summary.measured.clipped_share, 0.9);
  EXPECT_GE(clipped.yield, plain.yield - 0.01) << "measured " << clipped.yield;
  EXPECT_LE(clipped.ghosts, 0.005) << "measured " << clipped.ghosts;
  EXPECT_LE(clipped.rms_m / plain.rms_m, 1.5)
      << "measured " << clipped.rms_m << " m, unclipped " << plain.rms_m << " m";
  EXPECT_GE(clipped.complete, 0.90) << "measured " << clipped.complete;
}

// Issue 35: the same 800 tracers with the box confined to about 350 x 310 px of each frame, so
// the seeding is 0.001 particles/px over the frame but about 0.008 where the particles are. The
// density is read where the particles are, the iterative reconstruction chosen from it, and the
// issue's bounds hold: yield >= 0.985, ghosts <= 0.5 %, >= 98 % of true tracks >= 90 % complete,
// wrong links <= 1 %. With every peak clipped (2 x full scale) the reconstruction is chosen too,
// its particle models fitted on the unclipped flanks: yield within 0.01 of the unclipped run and
// >= 95 % of the true tracks >= 90 % complete.
TEST(Defaults, DenseWhereTheParticlesAreChoosesTheReconstruction) {
  testing::IssueSceneOptions o;
  o.frames = 12;
  o.focal_px = 2600;
  const testing::Figures plain = testing::RunDefaults(o, "confined");
  EXPECT_GE(plain.summary.measured.local_ppp, 5 * plain.summary.measured.ppp);
  EXPECT_GT(plain.summary.used.correspondence.ipr_passes, 0);
  EXPECT_GE(plain.yield, 0.985) << "measured " << plain.yield;
  EXPECT_LE(plain.ghosts, 0.005) << "measured " << plain.ghosts;
  EXPECT_GE(plain.complete, 0.98) << "measured " << plain.complete;
  EXPECT_LE(plain.wrong_links, 0.01) << "measured " << plain.wrong_links;
  o.peak = 510;
  const testing::Figures clipped = testing::RunDefaults(o, "confined_clipped");
  EXPECT_GE(clipped.summary.measured.clipped_share, 0.9);
  EXPECT_GT(clipped.summary.used.correspondence.ipr_passes, 0);
  EXPECT_GE(clipped.yield, plain.yield - 0.01)
      << "measured " << clipped.yield << ", unclipped " << plain.yield;
  EXPECT_GE(clipped.complete, 0.95) << "measured " << clipped.complete;
  EXPECT_LE(clipped.wrong_links, 0.01) << "measured " << clipped.wrong_links;
}

}  // namespace
}  // namespace chutelab::ptv
