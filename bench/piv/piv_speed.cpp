// Speed of the PIV engine on the 1008x1012 OpenPIV pair (CHUTELAB_SHARED_DIR/piv_ref) with the
// paper's window scheme, per preset, with the time split by stage (counters, wall seconds per
// pair; search_s = the initial search, which on this pair finds it does not need to be used).
// The Floor* benchmarks time what bounds each stage on this CPU, one thread (issue 34 item 3):
// the memory bandwidth, FFTW's own time for one window's three transforms, one window's whole
// correlation and peak search, and the deformation per pixel on a tile that stays in cache
// against the whole image.
//
//   piv_speed --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//   piv_speed --benchmark_filter='preset:0/threads:2'   # the figure
//   piv_speed --benchmark_filter=Floor
#include <benchmark/benchmark.h>
#include <fftw3.h>
#include <omp.h>

#include <cstring>
#include <ctime>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "chutelab/core/image.h"
#include "chutelab/piv/correlation.h"
#include "chutelab/piv/interpolation.h"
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

// Read and write bandwidth: one pass over two 1-MP float images (what a stage that streams
// them once must move), bytes_per_second = bytes read + written.
void BM_FloorStreamCopy(benchmark::State& state) {
  const std::size_t n = 2 * 1008 * 1012;
  std::vector<float> from(n, 1.0f), to(n);
  for (auto _ : state) {
    std::memcpy(to.data(), from.data(), n * sizeof(float));
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * 2 * n * sizeof(float)));
}

// FFTW alone: two r2c and one c2r of one window (the transforms Correlate runs), the planner's
// FFTW_ESTIMATE plans as the engine makes them; FFTW_MEASURE for what a timed plan would give.
void BM_FloorFftOfOneWindow(benchmark::State& state) {
  const int size = static_cast<int>(state.range(0));
  const unsigned flags = state.range(1) ? FFTW_MEASURE : FFTW_ESTIMATE;
  const std::size_t n = static_cast<std::size_t>(size) * size;
  const std::size_t nc = static_cast<std::size_t>(size) * (size / 2 + 1);
  float* a = fftwf_alloc_real(n);
  float* plane = fftwf_alloc_real(n);
  fftwf_complex* fa = fftwf_alloc_complex(nc);
  fftwf_complex* fb = fftwf_alloc_complex(nc);
  const fftwf_plan forward = fftwf_plan_dft_r2c_2d(size, size, a, fa, flags);
  const fftwf_plan inverse = fftwf_plan_dft_c2r_2d(size, size, fb, plane, flags);
  std::mt19937 random(1);
  for (std::size_t i = 0; i < n; ++i) a[i] = std::uniform_real_distribution<float>()(random);
  for (auto _ : state) {
    fftwf_execute_dft_r2c(forward, a, fa);
    fftwf_execute_dft_r2c(forward, a, fb);
    fftwf_execute_dft_c2r(inverse, fb, plane);
    benchmark::DoNotOptimize(plane[0]);
  }
  fftwf_destroy_plan(forward);
  fftwf_destroy_plan(inverse);
  fftwf_free(a);
  fftwf_free(plane);
  fftwf_free(fa);
  fftwf_free(fb);
  state.SetLabel(state.range(1) ? "FFTW_MEASURE" : "FFTW_ESTIMATE (the engine's)");
}

// The CPU's peak of 8-lane fused multiply-adds (AVX2 where the CPU has it, as the deformation is
// built), on 16 independent chains: the deformation's arithmetic floor is its vector operations
// per pixel at this rate. fma_per_s counts 8-lane operations.
__attribute__((target_clones("arch=x86-64-v3", "default"))) void BM_FloorFmaPeak(
    benchmark::State& state) {
  using Lanes = float __attribute__((vector_size(32)));
  Lanes acc[16];
  for (int k = 0; k < 16; ++k) acc[k] = Lanes{} + static_cast<float>(k);
  const Lanes x = Lanes{} + 0.999f, y = Lanes{} + 1e-3f;
  constexpr int kRounds = 1000;
  for (auto _ : state) {
    for (int round = 0; round < kRounds; ++round) {
      for (int k = 0; k < 16; ++k) acc[k] = acc[k] * x + y;
    }
    benchmark::DoNotOptimize(acc);
  }
  state.counters["fma_per_s"] =
      benchmark::Counter(16.0 * kRounds, benchmark::Counter::kIsIterationInvariantRate);
}

// One window's whole correlation as the engine runs it: means removed, three transforms, the
// spectrum product, the peak and its ratio.
void BM_FloorCorrelateOneWindow(benchmark::State& state) {
  const int size = static_cast<int>(state.range(0));
  piv::CorrelationWorkspace workspace(size);
  std::mt19937 random(1);
  std::vector<float> a(static_cast<std::size_t>(size) * size), b(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    a[i] = std::uniform_real_distribution<float>(0, 255)(random);
    b[i] = a[(i + 1) % a.size()];
  }
  for (auto _ : state) {
    std::memcpy(workspace.window_a(), a.data(), a.size() * sizeof(float));
    std::memcpy(workspace.window_b(), b.data(), b.size() * sizeof(float));
    workspace.Correlate(true);
    benchmark::DoNotOptimize(piv::FindPeak(workspace.plane(), size, piv::Subpixel::kGaussian));
  }
}

// The deformation of both images by a smooth field (displacements up to 4 px), per pixel: on a
// 128 x 128 tile (its images stay in L2: the arithmetic's own speed) and on the 1-MP pair.
void BM_FloorDeformPerPixel(benchmark::State& state, const cv::Mat& a, const cv::Mat& b) {
  omp_set_num_threads(1);
  const int side = static_cast<int>(state.range(0));
  const cv::Rect tile(0, 0, std::min(side, a.cols), std::min(side, a.rows));
  cv::Mat fa, fb;
  a(tile).convertTo(fa, CV_32F);
  b(tile).convertTo(fb, CV_32F);
  const piv::InterpolatedImage ia(fa, piv::Interpolation::kBspline7);
  const piv::InterpolatedImage ib(fb, piv::Interpolation::kBspline7);
  cv::Mat du(fa.size(), CV_32F), dv(fa.size(), CV_32F), out_a, out_b;
  for (int r = 0; r < du.rows; ++r) {
    for (int c = 0; c < du.cols; ++c) {
      du.at<float>(r, c) = 4.0f * std::sin(0.01f * static_cast<float>(r));
      dv.at<float>(r, c) = 2.0f * std::cos(0.013f * static_cast<float>(c));
    }
  }
  for (auto _ : state) {
    piv::DeformPair(ia, ib, du, dv, 0, du.rows, &out_a, &out_b);
    benchmark::DoNotOptimize(out_a.ptr<float>(0));
  }
  state.counters["pixels_per_s"] = benchmark::Counter(
      static_cast<double>(du.total()), benchmark::Counter::kIsIterationInvariantRate);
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
  benchmark::RegisterBenchmark("FloorStreamCopy2x1MP", BM_FloorStreamCopy);
  benchmark::RegisterBenchmark("FloorFmaPeak", BM_FloorFmaPeak);
  benchmark::RegisterBenchmark("FloorFftOfOneWindow", BM_FloorFftOfOneWindow)
      ->ArgsProduct({{16, 32}, {0, 1}})
      ->ArgNames({"size", "measure"});
  benchmark::RegisterBenchmark("FloorCorrelateOneWindow", BM_FloorCorrelateOneWindow)
      ->Arg(16)
      ->Arg(32)
      ->ArgName("size");
  benchmark::RegisterBenchmark("FloorDeformPerPixel", BM_FloorDeformPerPixel, a, b)
      ->Arg(128)
      ->Arg(2048)
      ->ArgName("side")
      ->Unit(benchmark::kMillisecond);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
