// Issue 14's measurement on its full sequence: `chutelab ptv` with its defaults (settings chosen
// from the data) on the synth recording of issue_scene.h (three distorted cameras 1024 x 768,
// 800 tracers, 30 frames), unclipped and with every true peak at 2x full scale, scored against
// the exact truth (issue_score.h). Prints the table of bench/RESULTS.md; the suite runs a
// 12-frame cut with the bounds (tests/ptv/defaults_test.cpp). focal_px 2600 confines the box to
// about 350 x 310 px of each frame: issue 35's sequence, 0.008 particles/px where they are.
//
//   ptv_issue_bench [frames=30] [tracers=800] [focal_px=5200] [keep]
//
// `keep` leaves each recording (cam1..3/%05d.tif, cam1..3.yaml) in the temporary folder printed,
// for timing the whole `chutelab ptv` command on it.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "issue_score.h"

int main(int argc, char** argv) {
  using namespace chutelab::ptv::testing;
  IssueSceneOptions o;
  if (argc > 1) o.frames = std::atoi(argv[1]);
  if (argc > 2) o.tracers = std::atoi(argv[2]);
  if (argc > 3) o.focal_px = std::atof(argv[3]);
  o.keep_files = argc > 4 && std::string(argv[4]) == "keep";
  const Figures plain = RunDefaults(o, "unclipped");
  o.peak = 510;
  const Figures clipped = RunDefaults(o, "clipped");
  std::printf(
      "\n| peaks | IPR passes chosen | yield | ghosts | position RMS | propagated centroid noise | "
      "ratio | true tracks >= 90 %% complete | wrong links "
      "|\n|---|---|---|---|---|---|---|---|---|\n");
  for (const Figures* f : {&plain, &clipped}) {
    std::printf("| %s | %d | %.4f | %.4f | %.2f um | %.2f um | %.2f | %.3f | %.4f |\n",
                f == &plain ? "~210 counts, unclipped" : "true peak 2x full scale",
                f->summary.used.correspondence.ipr_passes, f->yield, f->ghosts, 1e6 * f->rms_m,
                1e6 * f->expected_m, f->rms_m / f->expected_m, f->complete, f->wrong_links);
  }
  std::printf(
      "\nbounds: yield >= 0.97 (%s), ghosts <= 0.005 (%s), RMS <= 1.5 x propagated (%s), tracks "
      ">= 0.90 (%s); clipped: yield >= unclipped - 0.01 (%s), RMS <= 1.5 x unclipped (%.2f: %s)\n",
      plain.yield >= 0.97 ? "met" : "MISS", plain.ghosts <= 0.005 ? "met" : "MISS",
      plain.rms_m <= 1.5 * plain.expected_m ? "met" : "MISS",
      plain.complete >= 0.9 && clipped.complete >= 0.9 ? "met" : "MISS",
      clipped.yield >= plain.yield - 0.01 ? "met" : "MISS", clipped.rms_m / plain.rms_m,
      clipped.rms_m <= 1.5 * plain.rms_m ? "met" : "MISS");
  return 0;
}
