// Adaptive gamma correction benchmarks: the full truncated AGC (histogram + LUT build + apply)
// and the LUT apply alone, for every compiled backend and method, against baselines run in the
// same binary: cv::LUT, a plain scalar histogram, a per-pixel std::pow gamma and memcpy.
//
// Frames: the shipped EuRoC frame resized to 752x480, 640x480 and 1280x720 and darkened by the
// night sensor model (so the dim gate opens). OpenCV runs single-threaded (cv::setNumThreads(1)).
// The `ratio_*` benchmarks time a candidate and its baseline alternately inside one benchmark
// (thread CPU time, so other processes on a shared machine do not bias one side) and report
// `ratio` = candidate time / baseline time (below 1 = candidate faster). On a loaded machine
// read the CPU column of the other benchmarks.
#include <benchmark/benchmark.h>

#include "bench_support.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <random>
#include <string>
#include <utility>

#include <time.h>

#include "quadnav/image/agc.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/image/sensor_model.hpp"

namespace qi = quadnav::image;
namespace qs = quadnav::simd;

namespace {

/// A darkened real frame of the given size (cached).
const cv::Mat& night_frame(int w, int h) {
  static std::map<std::pair<int, int>, cv::Mat> cache;
  auto it = cache.find({w, h});
  if (it != cache.end()) return it->second;
  cv::Mat src = cv::imread(std::string(QUADNAV_TEST_DATA_DIR) +
                               "/euroc/V1_01_easy_mini/mav0/cam0/data/1403715274312143104.png",
                           cv::IMREAD_GRAYSCALE);
  if (src.empty()) {  // fall back to noise so the benchmark still runs
    src = cv::Mat(480, 752, CV_8UC1);
    cv::randu(src, 0, 256);
  }
  cv::Mat clean, dark(h, w, CV_8UC1);
  cv::resize(src, clean, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
  qi::night_sensor sensor;
  (void)sensor.render(
      quadnav::const_gray8_view(clean.data, w, h, static_cast<std::ptrdiff_t>(clean.step)),
      quadnav::gray8_view(dark.data, w, h, static_cast<std::ptrdiff_t>(dark.step)));
  return cache.emplace(std::make_pair(w, h), dark).first->second;
}

qi::lut8 some_lut() {
  qi::lut8 t{};
  for (int a = 0; a < 256; ++a)
    t.v[a] = static_cast<std::uint8_t>(std::lround(255.0 * std::pow(a / 255.0, 0.45)));
  return t;
}

void set_bytes(benchmark::State& st, const cv::Mat& m) {
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations()) *
                       static_cast<std::int64_t>(m.total()));
}

/// The naive histogram: one table, one increment per pixel.
void plain_histogram(const cv::Mat& m, std::uint32_t* h) {
  std::memset(h, 0, 256 * sizeof(std::uint32_t));
  for (int y = 0; y < m.rows; ++y) {
    const std::uint8_t* p = m.ptr<std::uint8_t>(y);
    for (int x = 0; x < m.cols; ++x) ++h[p[x]];
  }
}

/// The baseline pipeline of the speed goal: plain histogram, the same LUT build, cv::LUT.
void baseline_agc(const cv::Mat& in, cv::Mat& out, cv::Mat& lut_mat, qi::histogram256& h) {
  plain_histogram(in, h.bins);
  h.count = static_cast<std::uint32_t>(in.total());
  qi::lut8 t;
  double g0, g1;
  qi::detail::build_wd_gamma_lut(h.bins, h.count, 0.5, 0.3, t, g0, g1);
  std::memcpy(lut_mat.data, t.v, 256);
  cv::LUT(in, lut_mat, out);
}

// ---- the full AGC -------------------------------------------------------------------------------

template <class B>
void full_agc(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1);
  qi::truncated_agc_params p;
  p.row_step = static_cast<int>(st.range(2));
  qi::basic_truncated_agc<B> agc(p);
  for (auto _ : st) {
    benchmark::DoNotOptimize(agc.apply(quadnav::view_of(in), quadnav::view_of(out)).ok());
    benchmark::ClobberMemory();
  }
  if (!agc.report().applied) st.SkipWithError("gate closed: frame not dark");
  set_bytes(st, in);
}

void baseline_plain_hist_cv_lut(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1), lut_mat(1, 256, CV_8UC1);
  qi::histogram256 h{};
  for (auto _ : st) {
    baseline_agc(in, out, lut_mat, h);
    benchmark::ClobberMemory();
  }
  set_bytes(st, in);
}

// ---- the parts ------------------------------------------------------------------------------

template <class B>
void histogram_quadnav(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  qi::histogram256 h{};
  qi::histogram_scratch scratch;
  for (auto _ : st) {
    benchmark::DoNotOptimize(qi::compute_histogram<B>(quadnav::view_of(in), h, scratch, 1).ok());
    benchmark::ClobberMemory();
  }
  set_bytes(st, in);
}

void histogram_plain(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  std::uint32_t h[256];
  for (auto _ : st) {
    plain_histogram(in, h);
    benchmark::DoNotOptimize(h);
    benchmark::ClobberMemory();
  }
  set_bytes(st, in);
}

void lut_build(benchmark::State& st) {
  const cv::Mat& in = night_frame(752, 480);
  qi::histogram256 h{};
  (void)qi::compute_histogram(quadnav::view_of(in), h);
  qi::lut8 t;
  double g0, g1;
  for (auto _ : st) {
    qi::detail::build_wd_gamma_lut(h.bins, h.count, 0.5, 0.3, t, g0, g1);
    benchmark::DoNotOptimize(t);
    benchmark::ClobberMemory();
  }
}

using row_fn = void (*)(const std::uint8_t*, std::uint8_t*, std::ptrdiff_t, const std::uint8_t*);

template <row_fn F>
void apply_method(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1);
  const qi::lut8 t = some_lut();
  for (auto _ : st) {
    for (int y = 0; y < in.rows; ++y)
      F(in.ptr<std::uint8_t>(y), out.ptr<std::uint8_t>(y), in.cols, t.v);
    benchmark::ClobberMemory();
  }
  set_bytes(st, in);
}

template <class B>
void apply_lut_backend(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1);
  const qi::lut8 t = some_lut();
  for (auto _ : st) {
    benchmark::DoNotOptimize(qi::apply_lut<B>(quadnav::view_of(in), quadnav::view_of(out), t).ok());
    benchmark::ClobberMemory();
  }
  set_bytes(st, in);
}

void baseline_cv_lut(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1), lut_mat(1, 256, CV_8UC1);
  const qi::lut8 t = some_lut();
  std::memcpy(lut_mat.data, t.v, 256);
  for (auto _ : st) {
    cv::LUT(in, lut_mat, out);
    benchmark::ClobberMemory();
  }
  set_bytes(st, in);
}

void baseline_pow_per_pixel(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1);
  for (auto _ : st) {
    for (int y = 0; y < in.rows; ++y) {
      const std::uint8_t* p = in.ptr<std::uint8_t>(y);
      std::uint8_t* q = out.ptr<std::uint8_t>(y);
      for (int x = 0; x < in.cols; ++x)
        q[x] = static_cast<std::uint8_t>(255.0 * std::pow(p[x] / 255.0, 0.45) + 0.5);
    }
    benchmark::ClobberMemory();
  }
  set_bytes(st, in);
}

void baseline_memcpy(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1);
  for (auto _ : st) {
    std::memcpy(out.data, in.data, in.total());
    benchmark::ClobberMemory();
  }
  set_bytes(st, in);
}

// ---- paired ratios (candidate / baseline, interleaved in one benchmark: bench_support.hpp) ------

/// Full truncated AGC (best backend, row_step = range(2)) / (plain histogram + cv::LUT).
void ratio_full_agc_vs_plain_hist_cv_lut(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1), out2(in.size(), CV_8UC1), lut_mat(1, 256, CV_8UC1);
  qi::truncated_agc_params p;
  p.row_step = static_cast<int>(st.range(2));
  qi::truncated_agc agc(p);
  qi::histogram256 h{};
  quadnav_bench::paired(
      st,
      [&] {
        benchmark::DoNotOptimize(agc.apply(quadnav::view_of(in), quadnav::view_of(out)).ok());
      },
      [&] { baseline_agc(in, out2, lut_mat, h); });
}

/// LUT apply (best backend) / cv::LUT.
void ratio_apply_vs_cv_lut(benchmark::State& st) {
  const cv::Mat& in = night_frame(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)));
  cv::Mat out(in.size(), CV_8UC1), out2(in.size(), CV_8UC1), lut_mat(1, 256, CV_8UC1);
  const qi::lut8 t = some_lut();
  std::memcpy(lut_mat.data, t.v, 256);
  quadnav_bench::paired(
      st,
      [&] {
        benchmark::DoNotOptimize(
            qi::apply_lut(quadnav::view_of(in), quadnav::view_of(out), t).ok());
      },
      [&] { cv::LUT(in, lut_mat, out2); });
}

void sizes(benchmark::internal::Benchmark* b) {
  b->Args({752, 480})->Args({640, 480})->Args({1280, 720});
}
void sizes_steps(benchmark::internal::Benchmark* b) {
  for (int s : {1, 2, 4}) b->Args({752, 480, s});
  b->Args({640, 480, 1})->Args({1280, 720, 1});
}

}  // namespace

BENCHMARK_TEMPLATE(full_agc, qs::scalar_t)->Apply(sizes_steps);
#if QUADNAV_HAS_SSE
BENCHMARK_TEMPLATE(full_agc, qs::sse_t)->Apply(sizes_steps);
#endif
#if QUADNAV_HAS_AVX2
BENCHMARK_TEMPLATE(full_agc, qs::avx2_t)->Apply(sizes_steps);
#endif
#if QUADNAV_HAS_NEON
BENCHMARK_TEMPLATE(full_agc, qs::neon_t)->Apply(sizes_steps);
#endif
BENCHMARK(baseline_plain_hist_cv_lut)->Apply(sizes);
BENCHMARK(ratio_full_agc_vs_plain_hist_cv_lut)->Apply(sizes_steps);

BENCHMARK_TEMPLATE(histogram_quadnav, qs::best_backend)->Apply(sizes);
BENCHMARK(histogram_plain)->Apply(sizes);
BENCHMARK(lut_build);

BENCHMARK_TEMPLATE(apply_lut_backend, qs::scalar_t)->Apply(sizes);
#if QUADNAV_HAS_SSE
BENCHMARK_TEMPLATE(apply_method, qi::detail::lut_row_sse_blend)
    ->Name("apply_sse_blend_tree")
    ->Apply(sizes);
BENCHMARK_TEMPLATE(apply_method, qi::detail::lut_row_sse_satoff)
    ->Name("apply_sse_saturating_offset")
    ->Apply(sizes);
#endif
#if QUADNAV_HAS_AVX2
BENCHMARK_TEMPLATE(apply_method, qi::detail::lut_row_avx2_blend)
    ->Name("apply_avx2_blend_tree")
    ->Apply(sizes);
BENCHMARK_TEMPLATE(apply_method, qi::detail::lut_row_avx2_satoff)
    ->Name("apply_avx2_saturating_offset")
    ->Apply(sizes);
#endif
#if QUADNAV_HAS_NEON
BENCHMARK_TEMPLATE(apply_lut_backend, qs::neon_t)->Apply(sizes);
#endif
BENCHMARK(baseline_cv_lut)->Apply(sizes);
BENCHMARK(ratio_apply_vs_cv_lut)->Apply(sizes);
BENCHMARK(baseline_pow_per_pixel)->Apply(sizes);
BENCHMARK(baseline_memcpy)->Apply(sizes);

int main(int argc, char** argv) {
  cv::setNumThreads(1);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::AddCustomContext("simd_backend", qs::best_backend_name());
  benchmark::AddCustomContext("opencv_threads", "1");
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
