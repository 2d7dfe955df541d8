// chutelab beside openpiv-python on the same synthetic pairs (issue 13): renders each case with
// chutelab's generator into OUTDIR, runs chutelab (in process, default settings) and
// openpiv-python's windef (a subprocess, the paper's windows 32/16 px then 16/0 px) on the same
// files, and prints both errors against the exact truth and both times per case.
//
//   bench/piv/run_side_by_side.sh [OUTDIR]     # sets up openpiv-python's environment, runs this
//   piv_side_by_side OUTDIR PEER_DIR [threads] # PEER_DIR: ../shared/peers/openpiv-python
//   piv_side_by_side OUTDIR - [threads]        # chutelab only (the peer's columns empty)
//
// The peer's output has y up from the bottom row, v negated and node labels at w/2 from the
// window start (the window's centre is 0.5 px before, in pixel-centre coordinates); its vectors
// are compared with the truth at its own labels and at the window centres, and the smaller error
// of the two readings is reported for each case (its labels give the smaller one in gradients).
// Errors: every node at least one final window (16 px) inside the image, replaced vectors
// included, for both codes. Times: wall seconds per pair; chutelab's in process on `threads`
// threads (default 1), openpiv-python's as its driver prints it (without the interpreter start).
#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "chutelab/core/image.h"
#include "chutelab/piv/piv.h"
#include "chutelab/synth/particle_images.h"

namespace {

using namespace chutelab;

constexpr int kSize = 256;
constexpr double kBorder = 16.0;

struct Sums {
  double sum2 = 0, su = 0, sv = 0;
  int n = 0, outliers = 0;
  void Add(double du, double dv) {
    sum2 += du * du + dv * dv;
    su += du;
    sv += dv;
    outliers += std::hypot(du, dv) > 0.5;
    ++n;
  }
  double Rms() const { return n ? std::sqrt(sum2 / n) : NAN; }
  double MaxBias() const { return n ? std::max(std::abs(su), std::abs(sv)) / n : NAN; }
};

bool Inside(double x, double y) {
  return x >= kBorder && y >= kBorder && x <= kSize - 1 - kBorder && y <= kSize - 1 - kBorder;
}

struct Node {
  double x, y, u, v;  // image coordinates, px
};

std::vector<Node> OursNodes(const piv::PivField& field) {
  std::vector<Node> nodes;
  for (int j = 0; j < field.ny; ++j) {
    for (int i = 0; i < field.nx; ++i) {
      const std::size_t k = field.Index(i, j);
      nodes.push_back({field.x[i], field.y[j], field.u[k], field.v[k]});
    }
  }
  return nodes;
}

// openpiv-python's text output (`# x y u v flags mask`, y up, v negated) in image coordinates,
// node labels moved by -centre_offset.
std::vector<Node> PeerNodes(const std::string& path, double centre_offset) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": no openpiv-python output");
  std::vector<Node> nodes;
  std::string line;
  double y_min = 1e30, y_max = -1e30;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    Node node{};
    fields >> node.x >> node.y >> node.u >> node.v;
    y_min = std::min(y_min, node.y);
    y_max = std::max(y_max, node.y);
    nodes.push_back(node);
  }
  for (Node& node : nodes) {
    node.y = y_min + y_max - node.y - centre_offset;  // the top row first, as in the image
    node.x -= centre_offset;
    node.v = -node.v;
  }
  return nodes;
}

void AddErrors(const std::vector<Node>& nodes, const synth::AnalyticFlow& flow, Sums* all,
               Sums* one) {
  for (const Node& node : nodes) {
    if (!Inside(node.x, node.y)) continue;
    const auto truth = flow.Displacement(node.x, node.y);
    all->Add(node.u - truth.x(), node.v - truth.y());
    one->Add(node.u - truth.x(), node.v - truth.y());
  }
}

struct Pair {
  synth::ParticleImageOptions image;
  synth::AnalyticFlow flow;
};

struct Case {
  std::string name;
  std::vector<Pair> pairs;
  bool bias = false;  // report the largest |bias| of one pair
};

synth::ParticleImageOptions Gaussian() {
  synth::ParticleImageOptions image;
  image.sheet = synth::SheetProfile::kGaussian;
  image.peak_intensity = 0.8;
  return image;
}

std::vector<Case> Cases() {
  const double c = 0.5 * (kSize - 1);
  std::vector<Case> cases;
  for (const bool gaussian : {false, true}) {
    Case sweep{gaussian ? "Gaussian sheet sweep 0-2 px (9 shifts, v = -0.6 u)"
                        : "top-hat sweep 0-2 px (9 shifts, v = -0.6 u)",
               {},
               true};
    for (int k = 0; k <= 8; ++k) {
      synth::ParticleImageOptions image = gaussian ? Gaussian() : synth::ParticleImageOptions{};
      image.seed = 500 + k + (gaussian ? 100 : 0);
      sweep.pairs.push_back({image, synth::AnalyticFlow::Uniform(0.25 * k, -0.15 * k)});
    }
    cases.push_back(sweep);
  }
  Case small{"Gaussian sheet, near zero: (0, 0.11) px", {}, true};
  for (int seed = 1; seed <= 3; ++seed) {
    synth::ParticleImageOptions image = Gaussian();
    image.seed = 700 + seed;
    small.pairs.push_back({image, synth::AnalyticFlow::Uniform(0.0, 0.11)});
  }
  cases.push_back(small);
  Case large{"Gaussian sheet, uniform (7.6, -3.2) px", {}, true};
  for (int seed = 1; seed <= 3; ++seed) {
    synth::ParticleImageOptions image = Gaussian();
    image.seed = 800 + seed;
    large.pairs.push_back({image, synth::AnalyticFlow::Uniform(7.6, -3.2)});
  }
  cases.push_back(large);
  Case vortex{"Gaussian sheet, Lamb-Oseen vortex, 4 px peak, 40 px core", {}, false};
  for (int seed = 1; seed <= 3; ++seed) {
    synth::ParticleImageOptions image = Gaussian();
    image.seed = 900 + seed;
    vortex.pairs.push_back({image, synth::AnalyticFlow::LambOseen(c, c, 4.0, 40.0)});
  }
  cases.push_back(vortex);
  Case noise{"top-hat, 5 % noise + 20 % out-of-plane loss, (1.3, -0.7) px", {}, false};
  for (int seed = 1; seed <= 3; ++seed) {
    synth::ParticleImageOptions image;
    image.seed = 1000 + seed;
    image.noise_std = 0.05;
    image.background = 0.1;
    image.out_of_plane_loss = 0.2;
    noise.pairs.push_back({image, synth::AnalyticFlow::Uniform(1.3, -0.7)});
  }
  cases.push_back(noise);
  Case sine{
      "Gaussian sheet, sine 2 px (160 px), d = 2.8 px, 5 % noise, out-of-plane 1/2 half-width",
      {},
      false};
  for (int seed = 1; seed <= 3; ++seed) {
    synth::ParticleImageOptions image = Gaussian();
    image.seed = 1100 + seed;
    image.diameter_px = 2.8;
    image.noise_std = 0.05;
    image.out_of_plane_loss = 0.25;  // the sheet spans z in [-1, 1]; it moves 2 * loss = 0.5
    sine.pairs.push_back({image, synth::AnalyticFlow::Sinusoid(2.0, 160.0)});
  }
  cases.push_back(sine);
  return cases;
}

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: piv_side_by_side OUTDIR PEER_DIR [threads]\n");
    return 2;
  }
  const std::filesystem::path out = argv[1];
  const std::string peer = argv[2];
  const int threads = argc > 3 ? std::atoi(argv[3]) : 1;
  omp_set_num_threads(threads);
  std::filesystem::create_directories(out);
  std::printf(
      "| case | pairs | chutelab RMS px | openpiv-python RMS px | chutelab max \\|bias\\| px | "
      "openpiv-python max \\|bias\\| px | chutelab outliers | openpiv-python outliers | "
      "chutelab s/pair | openpiv-python s/pair |\n|---|---|---|---|---|---|---|---|---|---|\n");
  int index = 0;
  bool all_better = true;
  for (const Case& c : Cases()) {
    Sums ours, theirs[2];  // the peer at its labels, at its window centres
    double ours_bias = 0, theirs_bias[2] = {0, 0}, ours_s = 0, theirs_s = 0;
    for (const Pair& p : c.pairs) {
      const synth::ImagePair pair = synth::RenderParticlePair(p.image, p.flow);
      const std::string a = fmt::format("case{:03d}_a.png", index);
      const std::string b = fmt::format("case{:03d}_b.png", index);
      WriteImage((out / a).string(), pair.a);
      WriteImage((out / b).string(), pair.b);
      // Both codes read the same files.
      const cv::Mat ra = ReadImage((out / a).string()), rb = ReadImage((out / b).string());
      const auto start = std::chrono::steady_clock::now();
      const piv::PivField field = piv::ProcessPair(ra, rb, piv::PivOptions{});
      ours_s += Seconds(start);
      Sums one;
      AddErrors(OursNodes(field), p.flow, &ours, &one);
      ours_bias = std::max(ours_bias, one.MaxBias());

      if (peer == "-") {
        ++index;
        continue;
      }
      const std::string suffix = fmt::format("case{:03d}", index);
      const std::string log = (out / (suffix + ".log")).string();
      const std::string command = fmt::format(
          "OPENPIV_SRC='{0}' /usr/bin/python3 '{0}/run_windef.py' '{1}' {2} {3} '{1}' {4} 32,16 "
          "16,0 > '{5}' 2>&1",
          peer, out.string(), a, b, suffix, log);
      if (std::system(command.c_str()) != 0) {
        std::fprintf(stderr, "openpiv-python failed on %s (see %s)\n", a.c_str(), log.c_str());
        return 1;
      }
      std::ifstream in(log);
      std::string word;
      double wall = NAN;
      while (in >> word) {
        if (word == "WALL_s") in >> wall;
      }
      theirs_s += wall;
      const std::string field_path =
          (out / ("OpenPIV_results_16_" + suffix) / "field_A0000.txt").string();
      for (int reading = 0; reading < 2; ++reading) {
        Sums peer_one;
        AddErrors(PeerNodes(field_path, 0.5 * reading), p.flow, &theirs[reading], &peer_one);
        theirs_bias[reading] = std::max(theirs_bias[reading], peer_one.MaxBias());
      }
      ++index;
    }
    const double n = static_cast<double>(c.pairs.size());
    if (peer == "-") {
      std::printf("| %s | %zu | %.4f | | %s | | %d | | %.3f | |\n", c.name.c_str(), c.pairs.size(),
                  ours.Rms(), c.bias ? fmt::format("{:.4f}", ours_bias).c_str() : "", ours.outliers,
                  ours_s / n);
      std::fflush(stdout);
      continue;
    }
    const int best = theirs[1].Rms() < theirs[0].Rms() ? 1 : 0;
    const bool better = ours.Rms() < theirs[best].Rms();
    all_better = all_better && better;
    std::printf("| %s | %zu | %s%.4f%s | %.4f | %s | %s | %d | %d | %.3f | %.3f |\n",
                c.name.c_str(), c.pairs.size(), better ? "**" : "", ours.Rms(), better ? "**" : "",
                theirs[best].Rms(), c.bias ? fmt::format("{:.4f}", ours_bias).c_str() : "",
                c.bias ? fmt::format("{:.4f}", theirs_bias[best]).c_str() : "", ours.outliers,
                theirs[best].outliers, ours_s / n, theirs_s / n);
    std::fflush(stdout);
  }
  if (peer == "-") return 0;
  std::printf("\nchutelab more accurate on every row: %s\n", all_better ? "yes" : "NO");
  return all_better ? 0 : 3;
}
