// Stereo VO benchmarks: the full per-frame stereo pipeline at 752x480 (enhance + ORB x2 + stereo
// match + track) on the 20 real EuRoC V1_01 pairs shipped in tests/data, with a per-stage
// breakdown (counters, ms per frame), in both front-end methods: `subpixel` (the default: the
// distorted EuRoC images are remapped into the rectified geometry, then ORB and the sub-pixel
// matcher of vo/stereo_match.hpp) and `rows` (keypoint rectification + descriptor-only row
// matching). Baselines in the same binary: OpenCV's cv::ORB detectAndCompute on both images plus
// a brute-force cv::BFMatcher (Hamming, cross-check) between them, the OpenCV way to get the same
// stereo features without rows; the sub-pixel pipeline against the rows pipeline; and, per
// stage, the row matcher against a naive all-pairs matcher.
//
// Single core: cv::setNumThreads(1). The `ratio_*` benchmarks alternate candidate and baseline
// inside one benchmark on thread CPU time (so other load on a shared machine biases neither) and
// report `ratio` = candidate / baseline.
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdint>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <time.h>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/render/scene.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/vo/frontend.hpp"
#include "quadnav/vo/tracker.hpp"

#include "../examples/desktop/hall_textures.hpp"
#include "bench_support.hpp"

namespace {

using namespace quadnav;

struct pair_frame {
  double t;
  cv::Mat left, right;
};

struct dataset {
  std::vector<pair_frame> pairs;
  camera::stereo_calibration calib;
  camera::stereo_rectification rect;
  bool ok = false;
};

const dataset& data() {
  static dataset d = [] {
    dataset out;
    const std::string dir = std::string(QUADNAV_TEST_DATA_DIR) + "/euroc/V1_01_easy_mini/mav0";
    auto c = camera::read_euroc_stereo(dir);
    if (!c) return out;
    auto r = camera::stereo_rectify(*c);
    if (!r) return out;
    out.calib = *c;
    out.rect = *r;
    std::ifstream csv(dir + "/cam0/data.csv");
    std::string line;
    while (std::getline(csv, line)) {
      if (line.empty() || line[0] == '#') continue;
      const std::string stamp = line.substr(0, line.find(','));
      pair_frame f;
      f.t = std::stod(stamp) * 1e-9;
      f.left = cv::imread(dir + "/cam0/data/" + stamp + ".png", cv::IMREAD_GRAYSCALE);
      f.right = cv::imread(dir + "/cam1/data/" + stamp + ".png", cv::IMREAD_GRAYSCALE);
      if (!f.left.empty() && !f.right.empty()) out.pairs.push_back(f);
    }
    out.ok = !out.pairs.empty();
    return out;
  }();
  return d;
}

double thread_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

/// The quadnav pipeline, kept across iterations (the sequence loops; timestamps keep rising).
template <class Enhancement>
struct pipeline {
  static vo::frontend_params params_of(vo::stereo_method m) {
    vo::frontend_params p;
    p.method = m;
    return p;
  }
  vo::stereo_frontend<Enhancement> fe;
  std::unique_ptr<vo::stereo_tracker> tr;
  std::size_t k = 0;
  double t = 0;
  vo::frontend_times ft{};
  vo::track_times tt{};
  std::size_t tracked = 0, frames = 0;

  explicit pipeline(vo::stereo_method m = vo::stereo_method::subpixel)
      : fe(data().calib, data().rect, params_of(m)) {
    (void)fe.prepare(data().calib.cam0.width, data().calib.cam0.height);
    tr = std::make_unique<vo::stereo_tracker>(fe.camera());
  }
  void step() {
    const auto& p = data().pairs[k % data().pairs.size()];
    ++k;
    t += 0.05;
    auto feats = fe.process(quadnav::view_of(p.left), quadnav::view_of(p.right));
    if (!feats) return;
    auto r = tr->track(t, *feats);
    if (!r) return;
    const auto& f = fe.last_times();
    ft.extract_left += f.extract_left;
    ft.extract_right += f.extract_right;
    ft.enhance += f.enhance;
    ft.remap += f.remap;
    ft.rectify += f.rectify;
    ft.stereo += f.stereo;
    tt.total += r->times.total;
    tt.ransac += r->times.ransac;
    tt.refine += r->times.refine;
    tt.match += r->times.match;
    ++frames;
    tracked += r->state == vo::tracking_state::tracking ? 1u : 0u;
  }
  void report(benchmark::State& s) const {
    const double n = frames ? static_cast<double>(frames) : 1.0;
    s.counters["extract_left_ms"] = ft.extract_left / n;
    s.counters["extract_right_ms"] = ft.extract_right / n;
    s.counters["enhance_ms"] = ft.enhance / n;
    s.counters["remap_ms"] = ft.remap / n;
    s.counters["rectify_ms"] = ft.rectify / n;
    s.counters["stereo_ms"] = ft.stereo / n;
    s.counters["track_ms"] = tt.total / n;
    s.counters["track_match_ms"] = tt.match / n;
    s.counters["track_ransac_ms"] = tt.ransac / n;
    s.counters["track_refine_ms"] = tt.refine / n;
    s.counters["tracked_fraction"] = static_cast<double>(tracked) / n;
  }
};

/// OpenCV baseline: cv::ORB on both images + brute-force cross-checked Hamming matching.
struct opencv_baseline {
  cv::Ptr<cv::ORB> orb = cv::ORB::create(1000, 1.2f, 8, 31, 0, 2, cv::ORB::HARRIS_SCORE, 31, 20);
  cv::BFMatcher bf{cv::NORM_HAMMING, true};
  std::size_t k = 0;
  std::size_t matches = 0;
  void step() {
    const auto& p = data().pairs[k++ % data().pairs.size()];
    std::vector<cv::KeyPoint> kl, kr;
    cv::Mat dl, dr;
    orb->detectAndCompute(p.left, cv::noArray(), kl, dl);
    orb->detectAndCompute(p.right, cv::noArray(), kr, dr);
    std::vector<cv::DMatch> m;
    if (!dl.empty() && !dr.empty()) bf.match(dl, dr, m);
    matches += m.size();
    benchmark::DoNotOptimize(m.data());
  }
};

void pipeline_none(benchmark::State& s) {
  cv::setNumThreads(1);
  if (!data().ok) {
    s.SkipWithError("tests/data/euroc/V1_01_easy_mini not found");
    return;
  }
  pipeline<image::no_enhancement> p;
  for (int i = 0; i < 3; ++i) p.step();  // warm-up: first keyframe
  p = pipeline<image::no_enhancement>();
  for (auto _ : s) p.step();
  p.report(s);
}

void pipeline_truncated_agc(benchmark::State& s) {
  cv::setNumThreads(1);
  if (!data().ok) {
    s.SkipWithError("tests/data/euroc/V1_01_easy_mini not found");
    return;
  }
  pipeline<image::truncated_agc> p;
  for (auto _ : s) p.step();
  p.report(s);
}

void pipeline_rows_truncated_agc(benchmark::State& s) {
  cv::setNumThreads(1);
  if (!data().ok) {
    s.SkipWithError("tests/data/euroc/V1_01_easy_mini not found");
    return;
  }
  pipeline<image::truncated_agc> p(vo::stereo_method::rows);
  for (auto _ : s) p.step();
  p.report(s);
}

/// The sub-pixel pipeline (image remap + ORB + sub-pixel matcher + track) against the rows
/// pipeline (ORB + keypoint rectification + row matcher + track), alternating on thread CPU.
void ratio_subpixel_vs_rows(benchmark::State& s) {
  cv::setNumThreads(1);
  if (!data().ok) {
    s.SkipWithError("tests/data/euroc/V1_01_easy_mini not found");
    return;
  }
  pipeline<image::truncated_agc> a(vo::stereo_method::subpixel), b(vo::stereo_method::rows);
  double ta = 0, tb = 0;
  for (auto _ : s) {
    const double t0 = thread_ms();
    a.step();
    const double t1 = thread_ms();
    b.step();
    tb += thread_ms() - t1;
    ta += t1 - t0;
  }
  s.counters["subpixel_ms"] = ta / static_cast<double>(s.iterations());
  s.counters["rows_ms"] = tb / static_cast<double>(s.iterations());
  s.counters["ratio"] = ta / tb;
}

void baseline_opencv_orb_bf(benchmark::State& s) {
  cv::setNumThreads(1);
  if (!data().ok) {
    s.SkipWithError("tests/data/euroc/V1_01_easy_mini not found");
    return;
  }
  opencv_baseline b;
  for (auto _ : s) b.step();
  s.counters["matches"] = static_cast<double>(b.matches) / static_cast<double>(s.iterations());
}

/// Whole quadnav pipeline (with tracking) vs OpenCV's feature extraction + matching only.
void ratio_pipeline_vs_opencv(benchmark::State& s) {
  cv::setNumThreads(1);
  if (!data().ok) {
    s.SkipWithError("tests/data/euroc/V1_01_easy_mini not found");
    return;
  }
  pipeline<image::truncated_agc> p;
  opencv_baseline b;
  double tq = 0, tb = 0;
  for (auto _ : s) {
    const double t0 = thread_ms();
    p.step();
    const double t1 = thread_ms();
    b.step();
    tb += thread_ms() - t1;
    tq += t1 - t0;
  }
  s.counters["quadnav_ms"] = tq / static_cast<double>(s.iterations());
  s.counters["opencv_ms"] = tb / static_cast<double>(s.iterations());
  s.counters["ratio"] = tq / tb;
}

/// Stage: row matching vs a naive all-pairs matcher (same acceptance rules, no row index).
void ratio_stereo_rows_vs_all_pairs(benchmark::State& s) {
  if (!data().ok) {
    s.SkipWithError("tests/data/euroc/V1_01_easy_mini not found");
    return;
  }
  // Features of the first pair from the front end.
  static std::vector<vo::stereo_feature> left, right;
  if (left.empty()) {
    vo::frontend_params fp;
    fp.method = vo::stereo_method::rows;
    vo::stereo_frontend<> fe(data().calib, data().rect, fp);
    (void)fe.prepare(data().calib.cam0.width, data().calib.cam0.height);
    auto f =
        fe.process(quadnav::view_of(data().pairs[0].left), quadnav::view_of(data().pairs[0].right));
    if (f) left.assign(f->begin(), f->end());
    auto g = fe.process(quadnav::view_of(data().pairs[0].right),
                        quadnav::view_of(data().pairs[0].right));
    if (g) right.assign(g->begin(), g->end());
  }
  vo::detail::stereo_row_matcher m;
  m.prepare(right.size());
  std::vector<vo::stereo_feature> work = left;
  double tq = 0, tb = 0;
  std::size_t naive_matched = 0;
  for (auto _ : s) {
    const double t0 = thread_ms();
    auto n = m.match(span<vo::stereo_feature>(work.data(), work.size()),
                     span<const vo::stereo_feature>(right.data(), right.size()), 1.2);
    benchmark::DoNotOptimize(n);
    const double t1 = thread_ms();
    for (auto& l : work) {  // naive: every right feature for every left one
      int best = 256;
      float bu = -1;
      for (const auto& r : right) {
        if (std::abs(r.v - l.v) > 2.0f * 3.6f || l.u - r.u < 1.0f || l.u - r.u > 160.0f) continue;
        const int h = vo::hamming256(l.desc, r.desc);
        if (h < best) {
          best = h;
          bu = r.u;
        }
      }
      naive_matched += best <= 75 ? 1u : 0u;
      benchmark::DoNotOptimize(bu);
    }
    tb += thread_ms() - t1;
    tq += t1 - t0;
  }
  s.counters["rows_ms"] = tq / static_cast<double>(s.iterations());
  s.counters["all_pairs_ms"] = tb / static_cast<double>(s.iterations());
  s.counters["ratio"] = tq / tb;
}

/// A stereo sequence as the tracker sees it: the sub-pixel front end's features (truncated AGC)
/// of every frame, computed once, so that a benchmark can time the tracker alone.
struct feature_sequence {
  std::vector<std::vector<vo::stereo_feature>> frames;
  vo::stereo_camera cam{};
  double dt = 0.05;  ///< seconds between frames
};

template <class Frontend>
void add_frame(Frontend& fe, feature_sequence& out, const_gray8_view l, const_gray8_view r) {
  auto feats = fe.process(l, r);
  out.frames.emplace_back();
  if (feats) out.frames.back().assign(feats->begin(), feats->end());
}

/// The 20 shipped EuRoC pairs (the sequence of the pipeline_* benchmarks).
const feature_sequence& euroc_features() {
  static const feature_sequence f = [] {
    feature_sequence out;
    if (!data().ok) return out;
    vo::stereo_frontend<image::truncated_agc> fe(data().calib, data().rect, vo::frontend_params{});
    (void)fe.prepare(data().calib.cam0.width, data().calib.cam0.height);
    out.cam = fe.camera();
    for (const auto& p : data().pairs) add_frame(fe, out, view_of(p.left), view_of(p.right));
    return out;
  }();
  return f;
}

/// What `quadnav render --size 512x512 --seconds 15 --seed 34` renders (the hall dressed with
/// seed 34, day, 4 sub-frames, 299 frames at 20 Hz), every 3rd frame kept (100 frames at 6.7 Hz):
/// the 512x512 seed-34 6.7 Hz row of docs/vo.md's table of rendered sequences, where the
/// re-search matters most (ATE 0.68 % of the path with it, 5.59 % without). Rendered once,
/// about 10 s of CPU.
const feature_sequence& trot_x3_features() {
  static const feature_sequence f = [] {
    feature_sequence out;
    constexpr int w = 512, h = 512;
    constexpr std::uint64_t seed = 34;
    render::scene sc;
    render::dressing d;
    std::string err;
    if (!quadnav_cli::load_hall_textures(std::string(QUADNAV_TEST_DATA_DIR) + "/render", sc, d,
                                         err) ||
        !render::build_patrol_hall(sc, d, render::hall_params{}, seed).ok())
      return out;
    sim::patrol_config pc;
    pc.duration = 15.0;
    pc.imu_rate = 200.0;
    pc.camera_rate = 20.0;
    auto motion = sim::patrol_motion::make(pc);
    const camera::stereo_calibration rig = render::go1_stereo_rig(w, h, 0.11, pc.body_p_camera);
    render::exposure_params ex;
    ex.subframes = 4;
    auto cams = render::stereo_camera::make(sc, rig, ex, seed);
    auto rect = camera::stereo_rectify(rig);
    if (!motion || !cams || !rect) return out;
    vo::stereo_frontend<image::truncated_agc> fe(rig, *rect, vo::frontend_params{});
    if (!fe.prepare(w, h).ok()) return out;
    out.cam = fe.camera();
    out.dt = 0.15;
    const sim::patrol_motion& m = *motion;
    auto world_T_body = [&m](double t) {
      const sim::body_state b = m.state_at(t);
      return Eigen::Isometry3d(Eigen::Translation3d(b.p) * b.q);
    };
    const long frames = static_cast<long>(std::floor((pc.duration - 0.5 * ex.max_exposure) / 0.05));
    gray8_image l(w, h), r(w, h);
    for (long k = 0; k < frames; k += 3) {
      const double t =
          static_cast<double>(std::llround(static_cast<double>(k + 1) * 0.05 * 1e9)) * 1e-9;
      const auto frame = static_cast<std::uint64_t>(k);
      if (!cams->capture(world_T_body, t, 1.0, frame, 0, l.view()).ok() ||
          !cams->capture(world_T_body, t, 1.0, frame, 1, r.view()).ok())
        return feature_sequence{};
      add_frame(fe, out, l.cview(), r.cview());
    }
    return out;
  }();
  return f;
}

/// The tracker's re-search (tracker_params::retry_match_ratio) on (0.5, the default) against
/// off (0.0): two trackers fed the same features, frame
/// by frame, the sequence looped (`reset_each_pass`: both trackers reset() at its first frame,
/// else the loop jumps back as in the pipeline_* benchmarks). Each track() call alone is timed
/// on thread CPU, the two trackers' order alternating per frame (which of them runs first on a
/// frame costs measurably: 3.8 % with paired()'s fixed order when the retry never ran).
/// Counters (bench_support.hpp's names): `ratio` = on / off, `candidate_us` on, `baseline_us`
/// off (mean per frame); `retry_share` the share of the frames on which the re-search ran
/// (track_result::ratio_retry), `retry_kept_share` those on which its wide solution was kept;
/// `inliers_on` / `inliers_off` mean inliers and `tracked_on` / `tracked_off` the tracked
/// share of the frames.
void track_retry_on_vs_off(benchmark::State& s, const feature_sequence& seq, bool reset_each_pass) {
  if (seq.frames.empty()) {
    s.SkipWithError("tests/data (euroc/V1_01_easy_mini, render/) not found");
    return;
  }
  struct side {
    vo::stereo_tracker tr;
    double cpu = 0, inliers = 0;
    std::size_t tracked = 0, retries = 0, kept = 0;
  };
  vo::tracker_params on_p, off_p;
  on_p.retry_match_ratio = 0.5;
  off_p.retry_match_ratio = 0.0;
  side on{vo::stereo_tracker(seq.cam, on_p)}, off{vo::stereo_tracker(seq.cam, off_p)};
  const std::size_t n = seq.frames.size();
  std::size_t k = 0;
  double t = 0;
  auto step = [&](side& x) {
    const auto& f = seq.frames[k % n];
    if (reset_each_pass && k % n == 0) x.tr.reset();
    const double t0 = quadnav_bench::thread_cpu_seconds();
    auto r = x.tr.track(t, span<const vo::stereo_feature>(f.data(), f.size()));
    benchmark::ClobberMemory();
    x.cpu += quadnav_bench::thread_cpu_seconds() - t0;
    if (!r || r->state != vo::tracking_state::tracking) return;
    ++x.tracked;
    x.inliers += static_cast<double>(r->inliers);
    x.retries += r->ratio_retry ? 1u : 0u;
    x.kept += r->ratio_retry_kept ? 1u : 0u;
  };
  for (auto _ : s) {
    t += seq.dt;
    if (k % 2 == 0) {
      step(on);
      step(off);
    } else {
      step(off);
      step(on);
    }
    ++k;
  }
  const double frames = k ? static_cast<double>(k) : 1.0;
  s.counters["ratio"] = off.cpu > 0.0 ? on.cpu / off.cpu : 0.0;
  s.counters["candidate_us"] = 1e6 * on.cpu / frames;
  s.counters["baseline_us"] = 1e6 * off.cpu / frames;
  s.counters["retry_share"] = static_cast<double>(on.retries) / frames;
  s.counters["retry_kept_share"] = static_cast<double>(on.kept) / frames;
  s.counters["inliers_on"] = on.tracked ? on.inliers / static_cast<double>(on.tracked) : 0.0;
  s.counters["inliers_off"] = off.tracked ? off.inliers / static_cast<double>(off.tracked) : 0.0;
  s.counters["tracked_on"] = static_cast<double>(on.tracked) / frames;
  s.counters["tracked_off"] = static_cast<double>(off.tracked) / frames;
}

/// On the 20 EuRoC pairs, looped like pipeline_truncated_agc.
void ratio_track_retry_euroc(benchmark::State& s) {
  track_retry_on_vs_off(s, euroc_features(), false);
}

/// On the rendered trot, 512x512 at 6.7 Hz, each pass from a new map.
void ratio_track_retry_trot_x3(benchmark::State& s) {
  track_retry_on_vs_off(s, trot_x3_features(), true);
}

}  // namespace

BENCHMARK(pipeline_none)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(pipeline_truncated_agc)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(pipeline_rows_truncated_agc)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(ratio_subpixel_vs_rows)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(baseline_opencv_orb_bf)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(ratio_pipeline_vs_opencv)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(ratio_stereo_rows_vs_all_pairs)->Unit(benchmark::kMicrosecond);
BENCHMARK(ratio_track_retry_euroc)->Unit(benchmark::kMicrosecond)->MinTime(2.0);
BENCHMARK(ratio_track_retry_trot_x3)->Unit(benchmark::kMicrosecond)->MinTime(2.0);
BENCHMARK_MAIN();
