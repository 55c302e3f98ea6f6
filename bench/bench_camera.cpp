// Camera and rectification benchmarks.
//
// Remap of a real 752x480 EuRoC frame through the cam0 rectification table, for every compiled
// backend, against baselines in the same binary: a naive per-pixel float bilinear remap over
// float maps (the obvious implementation), and OpenCV's cv::remap on its fixed-point
// CV_16SC2 maps (single-threaded, cv::setNumThreads(1)). The `ratio_*` benchmarks time the
// candidate and a baseline alternately inside one benchmark and report `ratio` = candidate
// time / baseline time (below 1 = candidate faster). Also: projection and unprojection of the
// radtan and equidistant models, float and double. Stereo matching of 1000 ORB features per
// image of the first rectified EuRoC pair (vo::stereo_matcher, with sub-pixel refinement and
// triangulation) against a naive matcher that scans every right keypoint with the same gates
// but does no refinement, and against cv::BFMatcher (all pairs, cross-checked).
#include <benchmark/benchmark.h>

#include "bench_support.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <ctime>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/features/orb.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/image/remap.hpp"
#include "quadnav/vo/stereo_match.hpp"

namespace qc = quadnav::camera;
namespace qi = quadnav::image;
namespace qs = quadnav::simd;

namespace {

const std::string k_mav0 = std::string(QUADNAV_TEST_DATA_DIR) + "/euroc/V1_01_easy_mini/mav0";

struct fixture {
  cv::Mat frame;              // raw cam0 frame
  qi::remap_table table;      // quadnav table
  std::vector<float> mx, my;  // float maps (naive baseline)
  cv::Mat cv_map1, cv_map2;   // OpenCV fixed-point maps
  cv::Mat out;
};

const fixture& get() {
  static fixture f = [] {
    fixture x;
    cv::setNumThreads(1);
    x.frame = cv::imread(k_mav0 + "/cam0/data/1403715274312143104.png", cv::IMREAD_GRAYSCALE);
    if (x.frame.empty()) {
      x.frame = cv::Mat(480, 752, CV_8UC1);
      cv::randu(x.frame, 0, 256);
    }
    auto calib = qc::read_euroc_stereo(k_mav0);
    auto rect = qc::stereo_rectify(*calib);
    x.table = std::move(*qc::make_rectify_table(*rect, calib->cam0, 0));
    const int w = rect->width, h = rect->height;
    x.mx.assign(static_cast<std::size_t>(w * h), -1.0f);
    x.my.assign(x.mx.size(), -1.0f);
    const Eigen::Matrix3d cam_R_rect = rect->rect0_R_cam0.transpose();
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        const Eigen::Vector3d ray((u - rect->cx) / rect->f, (v - rect->cy) / rect->f, 1.0);
        Eigen::Vector2d uv = Eigen::Vector2d::Zero();
        if (calib->cam0.model.project(cam_R_rect * ray, uv).ok()) {
          x.mx[static_cast<std::size_t>(v * w + u)] = static_cast<float>(uv.x());
          x.my[static_cast<std::size_t>(v * w + u)] = static_cast<float>(uv.y());
        }
      }
    cv::Mat fx(h, w, CV_32FC1, x.mx.data()), fy(h, w, CV_32FC1, x.my.data());
    cv::convertMaps(fx, fy, x.cv_map1, x.cv_map2, CV_16SC2);
    x.out = cv::Mat(h, w, CV_8UC1);
    return x;
  }();
  return f;
}

/// The naive baseline: per pixel, float bilinear interpolation straight from float maps.
void naive_remap(const cv::Mat& src, const std::vector<float>& mx, const std::vector<float>& my,
                 cv::Mat& dst) {
  const int sw = src.cols, sh = src.rows;
  for (int v = 0; v < dst.rows; ++v) {
    std::uint8_t* o = dst.ptr<std::uint8_t>(v);
    for (int u = 0; u < dst.cols; ++u) {
      const std::size_t k = static_cast<std::size_t>(v * dst.cols + u);
      const float x = mx[k], y = my[k];
      if (!(x >= 0.0f && y >= 0.0f && x <= static_cast<float>(sw - 1) &&
            y <= static_cast<float>(sh - 1))) {
        o[u] = 0;
        continue;
      }
      const int x0 = std::min(static_cast<int>(x), sw - 2),
                y0 = std::min(static_cast<int>(y), sh - 2);
      const float ax = x - static_cast<float>(x0), ay = y - static_cast<float>(y0);
      const std::uint8_t* p = src.ptr<std::uint8_t>(y0) + x0;
      const std::uint8_t* q = p + src.step;
      const float top = static_cast<float>(p[0]) + ax * static_cast<float>(p[1] - p[0]);
      const float bot = static_cast<float>(q[0]) + ax * static_cast<float>(q[1] - q[0]);
      o[u] = static_cast<std::uint8_t>(top + ay * (bot - top) + 0.5f);
    }
  }
}

void cv_remap(const fixture& f, cv::Mat& out) {
  cv::remap(f.frame, out, f.cv_map1, f.cv_map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
}

template <class B>
void bm_remap(benchmark::State& st) {
  const fixture& f = get();
  cv::Mat out = f.out.clone();
  for (auto _ : st) {
    auto s = qi::remap<B>(f.table, quadnav::view_of(f.frame), quadnav::view_of(out));
    benchmark::DoNotOptimize(s);
    benchmark::ClobberMemory();
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations()) * out.cols * out.rows);
  st.SetLabel(B::name);
}

void bm_remap_naive_float(benchmark::State& st) {
  const fixture& f = get();
  cv::Mat out = f.out.clone();
  for (auto _ : st) {
    naive_remap(f.frame, f.mx, f.my, out);
    benchmark::ClobberMemory();
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations()) * out.cols * out.rows);
}

void bm_remap_opencv(benchmark::State& st) {
  const fixture& f = get();
  cv::Mat out = f.out.clone();
  for (auto _ : st) {
    cv_remap(f, out);
    benchmark::ClobberMemory();
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations()) * out.cols * out.rows);
}

template <class B>
void bm_ratio_remap_vs_naive(benchmark::State& st) {
  const fixture& f = get();
  cv::Mat a = f.out.clone(), b = f.out.clone();
  quadnav_bench::paired(
      st, [&] { (void)qi::remap<B>(f.table, quadnav::view_of(f.frame), quadnav::view_of(a)); },
      [&] { naive_remap(f.frame, f.mx, f.my, b); });
  st.SetLabel(B::name);
}

template <class B>
void bm_ratio_remap_vs_opencv(benchmark::State& st) {
  const fixture& f = get();
  cv::Mat a = f.out.clone(), b = f.out.clone();
  quadnav_bench::paired(
      st, [&] { (void)qi::remap<B>(f.table, quadnav::view_of(f.frame), quadnav::view_of(a)); },
      [&] { cv_remap(f, b); });
  st.SetLabel(B::name);
}

template <class Cam>
std::vector<typename Cam::vec3> bench_points() {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> U(-0.7, 0.7);
  std::vector<typename Cam::vec3> p(1024);
  for (auto& x : p)
    x = typename Cam::vec3(static_cast<typename Cam::scalar>(U(rng)),
                           static_cast<typename Cam::scalar>(U(rng)), typename Cam::scalar(1));
  return p;
}

template <class Cam>
Cam bench_camera() {
  Cam c;
  c.fx = typename Cam::scalar(458.654), c.fy = typename Cam::scalar(457.296);
  c.cx = typename Cam::scalar(367.215), c.cy = typename Cam::scalar(248.375);
  c.k1 = typename Cam::scalar(-0.28340811), c.k2 = typename Cam::scalar(0.07395907);
  return c;
}

template <class Cam>
void bm_project(benchmark::State& st) {
  const Cam cam = bench_camera<Cam>();
  const auto pts = bench_points<Cam>();
  typename Cam::jac_point_t J;
  for (auto _ : st) {
    for (const auto& p : pts) {
      typename Cam::vec2 uv;
      auto s = cam.project(p, uv, st.range(0) != 0 ? &J : nullptr);
      benchmark::DoNotOptimize(s);
      benchmark::DoNotOptimize(uv);
    }
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations()) * 1024);
}

template <class Cam>
void bm_unproject(benchmark::State& st) {
  const Cam cam = bench_camera<Cam>();
  const auto pts = bench_points<Cam>();
  std::vector<typename Cam::vec2> uvs;
  for (const auto& p : pts) {
    typename Cam::vec2 uv;
    (void)cam.project(p, uv);
    uvs.push_back(uv);
  }
  for (auto _ : st) {
    for (const auto& uv : uvs) {
      typename Cam::vec3 b;
      auto s = cam.unproject(uv, b);
      benchmark::DoNotOptimize(s);
      benchmark::DoNotOptimize(b);
    }
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations()) * 1024);
}

struct stereo_fixture {
  cv::Mat left, right;
  quadnav::features::orb_extractor<> orb_l, orb_r;
  std::vector<quadnav::features::orb_keypoint> kl, kr;
  std::vector<quadnav::features::orb_descriptor> dl, dr;
  std::size_t nl = 0, nr = 0;
  quadnav::vo::stereo_rig rig;
  cv::Mat cv_dl, cv_dr;
};

stereo_fixture& get_stereo() {
  static stereo_fixture* f = [] {
    auto* x = new stereo_fixture();
    auto calib = qc::read_euroc_stereo(k_mav0);
    auto rect = qc::stereo_rectify(*calib);
    auto t0 = qc::make_rectify_table(*rect, calib->cam0, 0);
    auto t1 = qc::make_rectify_table(*rect, calib->cam1, 1);
    const cv::Mat l =
        cv::imread(k_mav0 + "/cam0/data/1403715274312143104.png", cv::IMREAD_GRAYSCALE);
    const cv::Mat r =
        cv::imread(k_mav0 + "/cam1/data/1403715274312143104.png", cv::IMREAD_GRAYSCALE);
    x->left = cv::Mat(rect->height, rect->width, CV_8UC1);
    x->right = cv::Mat(rect->height, rect->width, CV_8UC1);
    (void)qi::remap(*t0, quadnav::view_of(l), quadnav::view_of(x->left));
    (void)qi::remap(*t1, quadnav::view_of(r), quadnav::view_of(x->right));
    const std::size_t cap = quadnav::features::orb_extractor<>::max_keypoints_for({});
    x->kl.resize(cap);
    x->kr.resize(cap);
    x->dl.resize(cap);
    x->dr.resize(cap);
    x->nl = x->orb_l.extract(quadnav::view_of(x->left), x->kl, x->dl).value_or(0);
    x->nr = x->orb_r.extract(quadnav::view_of(x->right), x->kr, x->dr).value_or(0);
    x->rig =
        quadnav::vo::stereo_rig{static_cast<float>(rect->f), static_cast<float>(rect->cx),
                                static_cast<float>(rect->cy), static_cast<float>(rect->baseline)};
    x->cv_dl = cv::Mat(static_cast<int>(x->nl), 32, CV_8UC1, x->dl.data());
    x->cv_dr = cv::Mat(static_cast<int>(x->nr), 32, CV_8UC1, x->dr.data());
    return x;
  }();
  return *f;
}

void run_matcher(stereo_fixture& f, quadnav::vo::stereo_matcher& m,
                 std::vector<quadnav::vo::stereo_match>& out) {
  using quadnav::span;
  auto n = m.match(f.rig, span<const quadnav::features::orb_keypoint>(f.kl.data(), f.nl),
                   span<const quadnav::features::orb_descriptor>(f.dl.data(), f.nl),
                   span<const quadnav::features::orb_keypoint>(f.kr.data(), f.nr),
                   span<const quadnav::features::orb_descriptor>(f.dr.data(), f.nr),
                   quadnav::vo::pyramid_ref::of(f.orb_l), quadnav::vo::pyramid_ref::of(f.orb_r),
                   span<quadnav::vo::stereo_match>(out.data(), out.size()));
  benchmark::DoNotOptimize(n);
}

/// The naive baseline: every right keypoint for every left one, same gates, no refinement.
int naive_stereo(const stereo_fixture& f) {
  int found = 0;
  for (std::size_t i = 0; i < f.nl; ++i) {
    int best = 76;
    for (std::size_t j = 0; j < f.nr; ++j) {
      const auto& a = f.kl[i];
      const auto& b = f.kr[j];
      if (b.octave < a.octave - 1 || b.octave > a.octave + 1) continue;
      if (std::abs(b.y - a.y) > 2.0f * f.orb_r.scale(b.octave)) continue;
      const float d = a.x - b.x;
      if (d < 0.0f || d > f.rig.f) continue;
      best = std::min(best, quadnav::vo::hamming(f.dl[i], f.dr[j]));
    }
    found += best <= 75 ? 1 : 0;
  }
  return found;
}

void bm_stereo_match(benchmark::State& st) {
  stereo_fixture& f = get_stereo();
  quadnav::vo::stereo_matcher m(f.kl.size());
  std::vector<quadnav::vo::stereo_match> out(f.kl.size());
  for (auto _ : st) run_matcher(f, m, out);
  std::size_t valid = 0;
  for (std::size_t i = 0; i < f.nl; ++i) valid += out[i].valid() ? 1u : 0u;
  st.counters["left"] = static_cast<double>(f.nl);
  st.counters["matched"] = static_cast<double>(valid);
}

void bm_ratio_stereo_vs_naive(benchmark::State& st) {
  stereo_fixture& f = get_stereo();
  quadnav::vo::stereo_matcher m(f.kl.size());
  std::vector<quadnav::vo::stereo_match> out(f.kl.size());
  quadnav_bench::paired(
      st, [&] { run_matcher(f, m, out); }, [&] { benchmark::DoNotOptimize(naive_stereo(f)); });
}

void bm_ratio_stereo_vs_bfmatcher(benchmark::State& st) {
  stereo_fixture& f = get_stereo();
  quadnav::vo::stereo_matcher m(f.kl.size());
  std::vector<quadnav::vo::stereo_match> out(f.kl.size());
  cv::BFMatcher bf(cv::NORM_HAMMING, true);
  std::vector<cv::DMatch> dm;
  quadnav_bench::paired(
      st, [&] { run_matcher(f, m, out); }, [&] { bf.match(f.cv_dl, f.cv_dr, dm); });
}

}  // namespace

BENCHMARK(bm_stereo_match)->Unit(benchmark::kMicrosecond);
BENCHMARK(bm_ratio_stereo_vs_naive)->Unit(benchmark::kMicrosecond);
BENCHMARK(bm_ratio_stereo_vs_bfmatcher)->Unit(benchmark::kMicrosecond);
BENCHMARK(bm_remap_naive_float)->Unit(benchmark::kMicrosecond);
BENCHMARK(bm_remap_opencv)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_remap, qs::scalar_t)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_ratio_remap_vs_naive, qs::scalar_t)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_ratio_remap_vs_opencv, qs::scalar_t)->Unit(benchmark::kMicrosecond);
#if QUADNAV_HAS_SSE
BENCHMARK_TEMPLATE(bm_remap, qs::sse_t)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_ratio_remap_vs_naive, qs::sse_t)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_ratio_remap_vs_opencv, qs::sse_t)->Unit(benchmark::kMicrosecond);
#endif
#if QUADNAV_HAS_AVX2
BENCHMARK_TEMPLATE(bm_remap, qs::avx2_t)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_ratio_remap_vs_naive, qs::avx2_t)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_ratio_remap_vs_opencv, qs::avx2_t)->Unit(benchmark::kMicrosecond);
#endif
#if QUADNAV_HAS_NEON
BENCHMARK_TEMPLATE(bm_remap, qs::neon_t)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_ratio_remap_vs_naive, qs::neon_t)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(bm_ratio_remap_vs_opencv, qs::neon_t)->Unit(benchmark::kMicrosecond);
#endif
BENCHMARK_TEMPLATE(bm_project, qc::pinhole_radtan<float>)->Arg(0)->Arg(1);
BENCHMARK_TEMPLATE(bm_project, qc::pinhole_radtan<double>)->Arg(0)->Arg(1);
BENCHMARK_TEMPLATE(bm_project, qc::equidistant<float>)->Arg(0)->Arg(1);
BENCHMARK_TEMPLATE(bm_unproject, qc::pinhole_radtan<float>);
BENCHMARK_TEMPLATE(bm_unproject, qc::pinhole_radtan<double>);
BENCHMARK_TEMPLATE(bm_unproject, qc::equidistant<float>);

BENCHMARK_MAIN();
