// Speed of the PIV engine on the 1008x1012 OpenPIV pair (CHUTELAB_SHARED_DIR/piv_ref) with the
// paper's window scheme, per preset, with the time split by stage (counters, wall seconds per
// pair; search_s = the initial search, which on this pair finds it does not need to be used).
//
//   piv_speed --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//   piv_speed --benchmark_filter='preset:0/threads:2'   # the figure
#include <benchmark/benchmark.h>
#include <omp.h>

#include <ctime>
#include <filesystem>
#include <string>

#include "chutelab/core/image.h"
#include "chutelab/piv/piv.h"
#include "chutelab/synth/particle_images.h"

namespace {

using namespace chutelab;

piv::PivOptions Preset(int preset) {
  piv::PivOptions options;  // 0: default: bspline7, 32/50 % x1 then 16/0 % x<=3
  if (preset == 1) {        // 1: bspline5, 16/0 % x2
    options.interpolation = piv::Interpolation::kBspline5;
    options.passes = {{32, 0.5, 1}, {16, 0.0, 2}};
  } else if (preset == 2) {  // 2: fast: bspline3, 16/0 % x2
    options.interpolation = piv::Interpolation::kBspline3;
    options.passes = {{32, 0.5, 1}, {16, 0.0, 2}};
  } else if (preset == 3) {  // 3: fastest: bspline3, 16/0 % x1
    options.interpolation = piv::Interpolation::kBspline3;
    options.passes = {{32, 0.5, 1}, {16, 0.0, 1}};
  }
  return options;
}

const char* kPresetNames[] = {"default_bspline7_1+3", "bspline5_1+2", "fast_bspline3_1+2",
                              "fastest_bspline3_1+1"};

double CpuSeconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

void BM_PivPair(benchmark::State& state, const cv::Mat& a, const cv::Mat& b) {
  const piv::PivOptions options = Preset(static_cast<int>(state.range(0)));
  omp_set_num_threads(static_cast<int>(state.range(1)));
  piv::StageSeconds total;
  double cpu = 0.0;
  for (auto _ : state) {
    piv::PivSummary summary;
    const double c0 = CpuSeconds();
    benchmark::DoNotOptimize(piv::ProcessPair(a, b, options, {}, &summary));
    cpu += CpuSeconds() - c0;
    total.prepare += summary.seconds.prepare;
    total.predictor += summary.seconds.predictor;
    total.deform += summary.seconds.deform;
    total.correlate += summary.seconds.correlate;
    total.validate += summary.seconds.validate;
    total.search += summary.seconds.search;
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["pairs_per_s"] = benchmark::Counter(n, benchmark::Counter::kIsRate);
  state.counters["cpu_s_per_pair"] = cpu / n;
  state.counters["prepare_s"] = total.prepare / n;
  state.counters["predictor_s"] = total.predictor / n;
  state.counters["deform_s"] = total.deform / n;
  state.counters["correlate_s"] = total.correlate / n;
  state.counters["validate_s"] = total.validate / n;
  state.counters["search_s"] = total.search / n;
  state.SetLabel(kPresetNames[state.range(0)]);
}

}  // namespace

int main(int argc, char** argv) {
  const std::string dir = std::string(CHUTELAB_SHARED_DIR) + "/piv_ref/openpiv_test2/";
  static cv::Mat a, b;
  if (std::filesystem::exists(dir + "2image_00.tif")) {
    a = ReadImage(dir + "2image_00.tif");
    b = ReadImage(dir + "2image_01.tif");
  } else {  // no reference data: a synthetic pair of the same size
    synth::ParticleImageOptions options;
    options.width = 1008;
    options.height = 1012;
    const auto pair = synth::RenderParticlePair(options, synth::AnalyticFlow::Uniform(-6.8, -1.4));
    a = pair.a;
    b = pair.b;
  }
  benchmark::RegisterBenchmark("PivPair1008x1012", BM_PivPair, a, b)
      ->ArgsProduct({{0, 1, 2, 3}, {1, 2}})
      ->ArgNames({"preset", "threads"})
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
