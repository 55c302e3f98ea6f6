// ORB extractor benchmarks: quadnav's extractor against cv::ORB (same parameters, same binary,
// single thread: cv::setNumThreads(1)). Per-stage times are reported as counters (ms), and the
// paired benchmark reports the ratio quadnav / cv::ORB measured on alternating frames.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "quadnav/features/orb.hpp"
#include "quadnav/features/stereo.hpp"
#include "quadnav/image/agc.hpp"

using namespace quadnav;

namespace {

cv::Mat frame(int width, int height, const char* cam = "cam0", int index = 0) {
  static const char* names[] = {"1403715274312143104.png", "1403715274362142976.png"};
  const std::string path = std::string(QUADNAV_TEST_DATA_DIR) + "/euroc/V1_01_easy_mini/mav0/" +
                           cam + "/data/" + names[index];
  cv::Mat im = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (im.empty()) return im;
  const int x = (im.cols - width) / 2, y = (im.rows - height) / 2;
  return im(cv::Rect(x, y, width, height)).clone();
}

const_gray8_view view_of(const cv::Mat& m) {
  return const_gray8_view(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
}

cv::Ptr<cv::ORB> make_cv_orb(int nfeatures, int score) {
  // ORB-SLAM's parameters: 8 levels of 1.2, edge 19 (ORB-SLAM's EDGE_THRESHOLD), patch 31,
  // FAST threshold 20; score FAST_SCORE ranks by the FAST score as ORB-SLAM does.
  return cv::ORB::create(nfeatures, 1.2f, 8, 19, 0, 2,
                         score == 0 ? cv::ORB::FAST_SCORE : cv::ORB::HARRIS_SCORE, 31, 20);
}

// The features backend the default extractor runs (FAST, 3x3 maxima and window blur; the
// other kernels run features::kernel_backend_t of it): as the label, and its vector width in
// bytes as a counter (64 = AVX-512, 32 = AVX2, 16 = SSE4.1 / NEON, 1 = scalar).
void label_backend(benchmark::State& state) {
  state.SetLabel(std::string("backend=") + features::best_backend_name());
  state.counters["backend_lanes"] = static_cast<double>(features::best_backend::lanes8);
}

template <class Extractor>
void run_quadnav(benchmark::State& state, Extractor& orb, const cv::Mat& im) {
  std::vector<features::orb_keypoint> kps(Extractor::max_keypoints_for(orb.params()));
  std::vector<features::orb_descriptor> desc(kps.size());
  auto warm = orb.extract(view_of(im), kps, desc);
  if (!warm.has_value()) {
    state.SkipWithError(warm.error().message());
    return;
  }
  features::orb_stage_times sum{};
  std::size_t n = 0;
  for (auto _ : state) {
    auto r = orb.extract(view_of(im), kps, desc);
    benchmark::DoNotOptimize(r);
    n = r.value_or(0);
    const auto& t = orb.last_times();
    sum.enhance += t.enhance;
    sum.pyramid += t.pyramid;
    sum.detect += t.detect;
    sum.angle += t.angle;
    sum.blur += t.blur;
    sum.describe += t.describe;
  }
  const double it = static_cast<double>(state.iterations());
  state.counters["keypoints"] = static_cast<double>(n);
  state.counters["enhance_ms"] = sum.enhance / it;
  state.counters["pyramid_ms"] = sum.pyramid / it;
  state.counters["detect_ms"] = sum.detect / it;
  state.counters["angle_ms"] = sum.angle / it;
  state.counters["blur_ms"] = sum.blur / it;
  state.counters["describe_ms"] = sum.describe / it;
  label_backend(state);
}

void BM_quadnav_orb(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat im = frame(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  features::orb_params p;
  p.nfeatures = static_cast<int>(state.range(2));
  features::orb_extractor<> orb(p);
  run_quadnav(state, orb, im);
}

void BM_quadnav_orb_agc(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat im = frame(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  features::orb_params p;
  p.nfeatures = static_cast<int>(state.range(2));
  features::orb_extractor<image::truncated_agc> orb(p);
  run_quadnav(state, orb, im);
}

void BM_cv_orb(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat im = frame(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  auto orb = make_cv_orb(static_cast<int>(state.range(2)), static_cast<int>(state.range(3)));
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  for (auto _ : state) {
    orb->detectAndCompute(im, cv::noArray(), kps, desc);
    benchmark::DoNotOptimize(desc.data);
  }
  state.counters["keypoints"] = static_cast<double>(kps.size());
}

double thread_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

// Both in one loop, alternating, timed separately by this thread's CPU clock (the machine is
// shared, so wall time would count other processes): the ratio is the headline figure.
void BM_ratio_quadnav_over_cv(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat im = frame(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  features::orb_params p;
  p.nfeatures = static_cast<int>(state.range(2));
  features::orb_extractor<> orb(p);
  auto cvorb = make_cv_orb(p.nfeatures, static_cast<int>(state.range(3)));
  std::vector<features::orb_keypoint> kps(orb.max_keypoints_for(p));
  std::vector<features::orb_descriptor> desc(kps.size());
  std::vector<cv::KeyPoint> ckps;
  cv::Mat cdesc;
  std::vector<double> tq, tc;
  for (auto _ : state) {
    const double a = thread_cpu_ms();
    auto r = orb.extract(view_of(im), kps, desc);
    benchmark::DoNotOptimize(r);
    const double b = thread_cpu_ms();
    cvorb->detectAndCompute(im, cv::noArray(), ckps, cdesc);
    benchmark::DoNotOptimize(cdesc.data);
    const double c = thread_cpu_ms();
    tq.push_back(b - a);
    tc.push_back(c - b);
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  const double mq = median(tq), mc = median(tc);
  state.counters["quadnav_ms"] = mq;
  state.counters["cv_orb_ms"] = mc;
  state.counters["ratio"] = mq / mc;
  label_backend(state);
}

// The spread rules and cv::ORB in one loop, alternating, each timed by this thread's CPU clock:
// the default (ANMS share 0.4, c_robust 1, among the strongest 2 budgets), the quadtree share
// 0.4 and ANMS among all corners (anms_pool 0; docs/features.md). Ratios of medians.
void BM_ratio_spread_rules(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat im = frame(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  features::orb_params p;
  p.nfeatures = static_cast<int>(state.range(2));
  features::orb_extractor<> def(p);  // the default: ANMS share 0.4 among the strongest 2 budgets
  p.spread_by = features::spread_rule::quadtree;
  features::orb_extractor<> tree(p);  // the quadtree share 0.4
  p.spread_by = features::spread_rule::anms;
  p.anms_pool = 0.0f;
  features::orb_extractor<> all(p);  // ANMS among all corners
  auto cvorb = make_cv_orb(p.nfeatures, 0);
  std::vector<features::orb_keypoint> kps(features::orb_extractor<>::max_keypoints_for(p));
  std::vector<features::orb_descriptor> desc(kps.size());
  std::vector<cv::KeyPoint> ckps;
  cv::Mat cdesc;
  std::vector<double> td, tt, ta, tc;
  double detect_d = 0, detect_t = 0, detect_a = 0;
  for (auto _ : state) {
    const double a = thread_cpu_ms();
    auto r0 = def.extract(view_of(im), kps, desc);
    benchmark::DoNotOptimize(r0);
    const double b = thread_cpu_ms();
    auto r1 = tree.extract(view_of(im), kps, desc);
    benchmark::DoNotOptimize(r1);
    const double c = thread_cpu_ms();
    auto r2 = all.extract(view_of(im), kps, desc);
    benchmark::DoNotOptimize(r2);
    const double d = thread_cpu_ms();
    cvorb->detectAndCompute(im, cv::noArray(), ckps, cdesc);
    benchmark::DoNotOptimize(cdesc.data);
    const double e = thread_cpu_ms();
    td.push_back(b - a);
    tt.push_back(c - b);
    ta.push_back(d - c);
    tc.push_back(e - d);
    detect_d += def.last_times().detect;
    detect_t += tree.last_times().detect;
    detect_a += all.last_times().detect;
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  const double md = median(td), mt = median(tt), ma = median(ta), mc = median(tc);
  const double it = static_cast<double>(state.iterations());
  state.counters["default_ms"] = md;
  state.counters["quadtree_ms"] = mt;
  state.counters["anms_all_ms"] = ma;
  state.counters["cv_orb_ms"] = mc;
  state.counters["ratio_default"] = md / mc;
  state.counters["ratio_quadtree"] = mt / mc;
  state.counters["ratio_anms_all"] = ma / mc;
  state.counters["default_over_quadtree"] = md / mt;
  state.counters["detect_default_ms"] = detect_d / it;
  state.counters["detect_quadtree_ms"] = detect_t / it;
  state.counters["detect_anms_all_ms"] = detect_a / it;
  label_backend(state);
}

void BM_stereo_pair_concurrent(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat l = frame(752, 480, "cam0"), r = frame(752, 480, "cam1");
  features::stereo_orb_extractor<> stereo(features::orb_params{});
  auto& out = stereo.outputs();
  if (!stereo.extract(view_of(l), view_of(r)).ok()) {
    state.SkipWithError("stereo extraction failed");
    return;
  }
  for (auto _ : state) {
    auto s = stereo.extract(view_of(l), view_of(r));
    benchmark::DoNotOptimize(s);
  }
  state.counters["left"] = static_cast<double>(out.left_count);
  state.counters["right"] = static_cast<double>(out.right_count);
}

void BM_stereo_pair_sequential(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat l = frame(752, 480, "cam0"), r = frame(752, 480, "cam1");
  features::orb_extractor<> a, b;
  std::vector<features::orb_keypoint> kps(a.max_keypoints_for(a.params()));
  std::vector<features::orb_descriptor> desc(kps.size());
  for (auto _ : state) {
    auto x = a.extract(view_of(l), kps, desc);
    auto y = b.extract(view_of(r), kps, desc);
    benchmark::DoNotOptimize(x);
    benchmark::DoNotOptimize(y);
  }
}

}  // namespace

BENCHMARK(BM_quadnav_orb)
    ->Args({752, 480, 1000})
    ->Args({752, 480, 1200})
    ->Args({640, 480, 1000})
    ->Args({640, 480, 1200})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_quadnav_orb_agc)->Args({752, 480, 1000})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_cv_orb)
    ->ArgNames({"w", "h", "n", "harris"})
    ->Args({752, 480, 1000, 0})
    ->Args({752, 480, 1000, 1})
    ->Args({752, 480, 1200, 0})
    ->Args({640, 480, 1000, 0})
    ->Args({640, 480, 1200, 0})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ratio_quadnav_over_cv)
    ->ArgNames({"w", "h", "n", "harris"})
    ->Args({752, 480, 1000, 0})
    ->Args({752, 480, 1000, 1})
    ->Args({752, 480, 1200, 0})
    ->Args({640, 480, 1000, 0})
    ->Args({640, 480, 1200, 0})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ratio_spread_rules)
    ->ArgNames({"w", "h", "n"})
    ->Args({752, 480, 1000})
    ->Args({752, 480, 2000})
    ->Args({640, 480, 1000})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_stereo_pair_concurrent)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_stereo_pair_sequential)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
