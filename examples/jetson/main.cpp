// quadnav_jetson: the firmware-style per-frame loop of a Go1's Jetson, at a fixed 20 Hz.
//
//   camera + IMU sources ──> enhance (truncated AGC) ──> stereo ORB ──> caller's SLAM/VO
//                        ──> fuse (IMU + visual pose) ──> track (regulated pure pursuit) ──> command
//
// Everything the loop touches is allocated before it starts: image buffers, the stereo ORB
// extractor (its worker thread too), the fusion history, the route, the latency buffers. The
// program counts heap allocations made by the pipeline stages (enhance .. track) after the first
// frame and prints the count; it must be 0. The replay source's PNG decoder is the one exception
// (a camera driver source does not decode). See docs/jetson.md for cross-compiling and deployment.
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "latency.hpp"
#include "quadnav/sim/loop/closed_loop.hpp"
#include "quadnav/control/pure_pursuit.hpp"
#include "quadnav/features/stereo.hpp"
#include "quadnav/fusion/estimator.hpp"
#include "quadnav/fusion/offline.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "replay_source.hpp"
#include "sources.hpp"
#include "v4l2_source.hpp"

// ---- heap allocation counter (firmware-style guard) ---------------------------------------------
namespace {
std::atomic<long long> g_heap_allocations{0};
void* counted(std::size_t n) {
  g_heap_allocations.fetch_add(1, std::memory_order_relaxed);
  void* p = std::malloc(n == 0 ? 1 : n);
  if (p == nullptr) std::abort();
  return p;
}
}  // namespace
void* operator new(std::size_t n) { return counted(n); }
void* operator new[](std::size_t n) { return counted(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return counted(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return counted(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace quadnav_jetson {

// ---- the caller's SLAM / visual odometry ------------------------------------------------------------

/// What the pipeline hands to the caller's SLAM or VO each frame (views valid for the call).
struct stereo_features {
  std::int64_t t_ns = 0;
  quadnav::const_gray8_view left, right;  ///< the enhanced images
  quadnav::span<const quadnav::features::orb_keypoint> left_keypoints, right_keypoints;
  quadnav::span<const quadnav::features::orb_descriptor> left_descriptors, right_descriptors;
};

/// The pose the SLAM returns: world_T_body in its map frame.
struct vo_pose {
  std::int64_t t_ns = 0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
};

/// The callback: fills `out` and returns true when the SLAM tracked the frame. Must not block
/// for long (it runs inside the 50 ms frame). `user` is the caller's context.
using vo_callback = bool (*)(const stereo_features& in, vo_pose& out, void* user);

/// The example's stand-in for ORB-SLAM: looks up the recorded ground truth (TUM file) at the
/// frame's time, so the rest of the loop runs on a realistic pose stream. Replace it with your
/// SLAM's TrackStereo (docs/jetson.md shows how).
struct ground_truth_vo {
  quadnav::metrics::trajectory truth;
  std::size_t cursor = 0;
  long long features_seen = 0;
  static bool call(const stereo_features& in, vo_pose& out, void* user) {
    auto* self = static_cast<ground_truth_vo*>(user);
    self->features_seen += static_cast<long long>(in.left_keypoints.size());
    const auto& poses = self->truth.poses;
    if (poses.empty()) return false;
    const double t = static_cast<double>(in.t_ns) * 1e-9;
    while (self->cursor + 1 < poses.size() && poses[self->cursor + 1].t <= t) ++self->cursor;
    const auto& s = poses[self->cursor];
    if (std::fabs(s.t - t) > 0.02) return false;  // no ground truth near this frame
    out.t_ns = in.t_ns;
    out.p = s.p;
    out.q = s.q;
    return true;
  }
};

// ---- fusion ---------------------------------------------------------------------------------------

/// The fusion stage: quadnav's visual-inertial estimator (fusion::estimator, docs/fusion.md), the
/// library's one way to start and run the 15-state error-state EKF. It starts from a
/// visual-inertial alignment of the first second of poses with the IMU between them (from any
/// motion: standing, carried, walking), restarts from poses it has refused for a second, and
/// measures the visual noise from the poses. Every IMU sample propagates the filter and every
/// visual pose updates it at the pose's own time. The estimator and its buffers are made once,
/// before the loop; nothing here allocates per sample or per pose.
class eskf_fuser {
 public:
  using estimator_t = quadnav::fusion::estimator<double, 256>;

  eskf_fuser() : est_(std::make_unique<estimator_t>(default_params())) {}

  void on_imu(const quadnav::imu::imu_sample<double>& s) noexcept {
    ++imu_samples_;
    if (!est_->push_imu(s).ok()) ++rejected_;
  }
  /// `z` is the pose of the IMU frame in the SLAM's map (the stand-in SLAM reports it so, hence
  /// an identity imu_T_cam; with a real SLAM set imu_T_cam from the Kalibr calibration).
  void on_visual(const vo_pose& z) noexcept {
    const quadnav::status st = est_->push_pose(z.t_ns, z.q.normalized(), z.p);
    if (!st.ok() && st != quadnav::errc::rejected_by_gate) ++rejected_;
  }
  /// The fused planar pose, in the world frame of the estimator (gravity-aligned, the map's
  /// origin and yaw at the start).
  bool pose(quadnav::control::pose2d& out) const noexcept {
    if (!est_->started()) return false;
    out = quadnav::sim::loop::planar_pose(est_->state().p, est_->state().q);
    return true;
  }
  long long imu_samples() const noexcept { return imu_samples_; }
  long long rejected() const noexcept { return rejected_; }
  quadnav::fusion::eskf_stats stats() const noexcept { return est_->filter_stats(); }
  const quadnav::fusion::estimator_stats& start_stats() const noexcept { return est_->stats(); }

 private:
  static quadnav::fusion::estimator_params<double> default_params() noexcept {
    quadnav::fusion::estimator_params<double> p;
    // EuRoC datasheet densities inflated as docs/fusion.md measured (x12 white, x4 bias walk).
    p.filter.imu = quadnav::fusion::euroc_effective_noise();
    return p;
  }

  std::unique_ptr<estimator_t> est_;
  long long imu_samples_ = 0, rejected_ = 0;
};

// ---- the loop ------------------------------------------------------------------------------------

struct options {
  std::string replay;
  std::string v4l2;
  int v4l2_width = 1280, v4l2_height = 480;
  long frames = 0;  // 0: all (replay) / until stopped (camera)
  double rate = 20.0;
  int nfeatures = 1000;
  bool compare_opencv = false;  // also time cv::ORB on each pair (outside the pipeline)
};

const char* const k_usage =
    "usage: quadnav_jetson (--replay EUROC_FOLDER | --v4l2 /dev/videoN [--size WxH])\n"
    "                      [--frames N] [--rate HZ] [--nfeatures N] [--compare-opencv]\n\n"
    "The per-frame loop of quadnav on a Jetson at a fixed rate (default 20 Hz): enhance "
    "(truncated\n"
    "AGC) -> stereo ORB -> the caller's SLAM/VO -> fuse with the IMU -> track the 3 x 3 m square\n"
    "patrol (regulated pure pursuit) -> body velocity command. Prints per-stage latency (median,\n"
    "p99, max), deadline overruns and the heap allocations made after warm-up (must be 0).\n"
    "--compare-opencv also times cv::ORB (same features, single thread) on each pair, outside\n"
    "the pipeline and its allocation count, and prints the ratio.\n";

int run(const options& opt) {
  using namespace quadnav;
  // --- set-up: everything allocated here ---
  std::unique_ptr<camera_source> camera;
  euroc_replay* replay = nullptr;
  imu_source* imu = nullptr;
  ground_truth_vo vo;
  if (!opt.replay.empty()) {
    auto r = std::make_unique<euroc_replay>();
    const status st = r->open(opt.replay);
    if (!st.ok()) {
      if (!r->diagnostic().empty())
        std::fprintf(stderr, "error: %s\n", r->diagnostic().c_str());
      else
        std::fprintf(stderr, "error: %s: %s\n", opt.replay.c_str(), st.message());
      return 1;
    }
    if (r->pairing().left_out() > 0)
      std::fprintf(
          stderr,
          "note: %zu stereo frames left out (listed by one camera only, or a file absent)\n",
          r->pairing().left_out());
    replay = r.get();
    imu = r.get();
    camera = std::move(r);
    auto gt = metrics::read_tum(opt.replay + "/groundtruth_tum.txt");
    if (gt) vo.truth = std::move(*gt);
  } else {
#if defined(QUADNAV_JETSON_HAS_V4L2)
    auto v = std::make_unique<v4l2_stereo_source>();
    const status st =
        v->open(opt.v4l2, opt.v4l2_width, opt.v4l2_height, static_cast<int>(opt.rate));
    if (!st.ok()) {
      std::fprintf(stderr, "error: %s: %s\n", opt.v4l2.c_str(), st.message());
      return 1;
    }
    camera = std::move(v);
#else
    std::fprintf(stderr, "error: this build has no V4L2 support\n");
    return 1;
#endif
  }
  const int w = camera->width(), h = camera->height();
  std::vector<std::uint8_t> enh_left(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  std::vector<std::uint8_t> enh_right(enh_left.size());
  image::truncated_agc agc_left, agc_right;
  features::orb_params orb;
  orb.nfeatures = opt.nfeatures;
  features::stereo_orb_extractor<> extractor(orb);
  if (const status st = extractor.prepare(w, h); !st.ok()) {
    std::fprintf(stderr, "error: ORB set-up for %dx%d: %s\n", w, h, st.message());
    return 1;
  }
  eskf_fuser fuser;
  control::pure_pursuit tracker;
  bool route_set = false;
  const std::size_t cap = opt.frames > 0 ? static_cast<std::size_t>(opt.frames) + 1 : 100000;
  stage_stats s_capture("capture", cap), s_enhance("enhance", cap), s_extract("extract", cap),
      s_vo("slam/vo", cap), s_fuse("fuse", cap), s_track("track", cap), s_total("total", cap),
      s_cv_orb("cv::ORB x2", cap);
  cv::Ptr<cv::ORB> cv_orb;
  std::vector<cv::KeyPoint> cv_kp;
  cv::Mat cv_desc;
  if (opt.compare_opencv) {
    cv::setNumThreads(1);
    cv_orb = cv::ORB::create(opt.nfeatures, 1.2f, 8, 31, 0, 2, cv::ORB::FAST_SCORE, 31, 20);
  }
  const vo_callback slam = &ground_truth_vo::call;

  std::printf("quadnav_jetson: %s %dx%d stereo, %.0f Hz loop, %d ORB features per image\n",
              camera->name(), w, h, opt.rate, opt.nfeatures);
  if (replay != nullptr) {
    std::printf("  replay: %zu stereo pairs, %zu IMU samples, ground truth %s\n",
                replay->frame_count(), replay->imu_count(),
                vo.truth.empty() ? "absent (no poses)" : "as the stand-in SLAM");
  }

  // --- the fixed-rate loop ---
  using clock = std::chrono::steady_clock;
  const auto period =
      std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(1.0 / opt.rate));
  auto deadline = clock::now();
  long frames = 0, overruns = 0, tracked = 0, agc_applied = 0, errors = 0;
  long long pipeline_allocs = 0;
  long long keypoints_left = 0, keypoints_right = 0;
  control::body_command cmd;
  for (;;) {
    if (opt.frames > 0 && frames >= opt.frames) break;
    const auto t_start = clock::now();
    stereo_frame frame;
    {
      stage_timer t(s_capture);
      const status st = camera->next(frame);
      if (st == errc::empty_input) break;  // end of the recording
      if (!st.ok()) {
        std::fprintf(stderr, "capture: %s\n", st.message());
        ++errors;
        break;
      }
    }
    const long long allocs_before = g_heap_allocations.load();
    {
      stage_timer t(s_enhance);
      const gray8_view l(enh_left.data(), w, h), r(enh_right.data(), w, h);
      if (!agc_left.apply(frame.left, l).ok() || !agc_right.apply(frame.right, r).ok()) ++errors;
      if (agc_left.report().applied) ++agc_applied;
    }
    {
      stage_timer t(s_extract);
      if (!extractor
               .extract(const_gray8_view(enh_left.data(), w, h),
                        const_gray8_view(enh_right.data(), w, h))
               .ok()) {
        ++errors;
      }
    }
    const auto& out = extractor.outputs();
    keypoints_left += static_cast<long long>(out.left_count);
    keypoints_right += static_cast<long long>(out.right_count);
    vo_pose pose;
    bool have_pose = false;
    {
      stage_timer t(s_vo);
      stereo_features f;
      f.t_ns = frame.t_ns;
      f.left = const_gray8_view(enh_left.data(), w, h);
      f.right = const_gray8_view(enh_right.data(), w, h);
      f.left_keypoints =
          span<const features::orb_keypoint>(out.left_keypoints.data(), out.left_count);
      f.right_keypoints =
          span<const features::orb_keypoint>(out.right_keypoints.data(), out.right_count);
      f.left_descriptors =
          span<const features::orb_descriptor>(out.left_descriptors.data(), out.left_count);
      f.right_descriptors =
          span<const features::orb_descriptor>(out.right_descriptors.data(), out.right_count);
      have_pose = slam(f, pose, &vo);
    }
    control::pose2d fused;
    bool have_fused = false;
    {
      stage_timer t(s_fuse);
      if (imu != nullptr) {
        imu::imu_sample<double> s;
        while (imu->next(frame.t_ns, s).ok()) fuser.on_imu(s);
      }
      if (have_pose) {
        fuser.on_visual(pose);
        ++tracked;
      }
      have_fused = fuser.pose(fused);
    }
    {
      stage_timer t(s_track);
      if (have_fused && !route_set) {
        // The patrol square starts where the robot stands, along its heading.
        const double c = std::cos(fused.yaw), s = std::sin(fused.yaw);
        const control::route_point pts[4] = {
            {fused.x, fused.y, 0.5},
            {fused.x + 3 * c, fused.y + 3 * s, 0.5},
            {fused.x + 3 * c - 3 * s, fused.y + 3 * s + 3 * c, 0.5},
            {fused.x - 3 * s, fused.y + 3 * c, 0.5}};
        auto r = control::route::make(span<const control::route_point>(pts, 4), true);
        route_set = r.has_value() && tracker.set_route(*r).ok();
      }
      if (have_fused && route_set) {
        if (!tracker.step(fused, 1.0 / opt.rate, cmd).ok()) ++errors;
        // Here a robot would send `cmd` to its locomotion controller (Unitree legged_sdk's
        // HighCmd velocity fields on a Go1).
      }
    }
    if (frames > 0) pipeline_allocs += g_heap_allocations.load() - allocs_before;
    s_total.add(std::chrono::duration<double, std::milli>(clock::now() - t_start).count());
    if (opt.compare_opencv) {  // the baseline, after the pipeline's allocation count
      stage_timer t(s_cv_orb);
      for (const std::vector<std::uint8_t>* img : {&enh_left, &enh_right}) {
        const cv::Mat m(h, w, CV_8UC1, const_cast<std::uint8_t*>(img->data()));
        cv_orb->detectAndCompute(m, cv::noArray(), cv_kp, cv_desc);
      }
    }
    ++frames;
    deadline += period;
    const auto now = clock::now();
    if (now > deadline) {
      ++overruns;
      deadline = now;  // drop the missed slots, keep the phase from here
    } else {
      std::this_thread::sleep_until(deadline);
    }
  }

  // --- report ---
  std::printf("  frames %ld, SLAM poses %ld, AGC applied on %ld left frames, IMU samples %lld\n",
              frames, tracked, agc_applied, fuser.imu_samples());
  const fusion::eskf_stats fs = fuser.stats();
  std::printf(
      "  fusion (error-state EKF): starts %u, poses aligned %u, accepted %u, gated out %u, "
      "re-anchors %u, returns vetoed %u; inputs refused %lld\n",
      static_cast<unsigned>(fuser.start_stats().starts),
      static_cast<unsigned>(fuser.start_stats().poses_aligned),
      static_cast<unsigned>(fs.poses_accepted), static_cast<unsigned>(fs.poses_rejected),
      static_cast<unsigned>(fs.reanchors), static_cast<unsigned>(fs.return_vetoes),
      fuser.rejected());
  if (frames > 0) {
    std::printf("  ORB keypoints per frame: left %.0f, right %.0f\n",
                static_cast<double>(keypoints_left) / static_cast<double>(frames),
                static_cast<double>(keypoints_right) / static_cast<double>(frames));
  }
  std::printf("  last command: vx %.3f m/s, vy %.3f m/s, yaw rate %.3f rad/s\n", cmd.vx, cmd.vy,
              cmd.yaw_rate);
  std::printf("\n  stage        median ms     p99 ms     max ms   (budget %.1f ms a frame)\n",
              1000.0 / opt.rate);
  for (const stage_stats* s :
       {&s_capture, &s_enhance, &s_extract, &s_vo, &s_fuse, &s_track, &s_total}) {
    const auto m = s->summarise();
    std::printf("  %-10s %10.3f %10.3f %10.3f\n", s->name(), m.median, m.p99, m.max);
  }
  if (opt.compare_opencv) {
    const auto m = s_cv_orb.summarise();
    const auto e = s_extract.summarise();
    std::printf(
        "  %-10s %10.3f %10.3f %10.3f   (baseline, not in total: one thread, both images in "
        "turn)\n",
        s_cv_orb.name(), m.median, m.p99, m.max);
    std::printf(
        "  extract latency / cv::ORB x2 latency (medians): %.2f (extract runs the pair on 2 "
        "threads)\n",
        m.median > 0 ? e.median / m.median : 0.0);
  }
  std::printf("\n  deadline overruns: %ld of %ld frames\n", overruns, frames);
  std::printf("  heap allocations in the pipeline after the first frame: %lld\n", pipeline_allocs);
  std::printf("  pipeline errors: %ld\n", errors);
  return errors == 0 && pipeline_allocs == 0 && frames > 0 ? 0 : 1;
}

}  // namespace quadnav_jetson

int main(int argc, char** argv) {
  quadnav_jetson::options opt;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* what) -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "error: %s needs a value\n\n%s", what, quadnav_jetson::k_usage);
        std::exit(2);
      }
      return argv[++i];
    };
    auto number = [&](const char* what, double lo, double hi) {
      const char* s = value(what);
      char* end = nullptr;
      const double v = std::strtod(s, &end);
      if (end == s || *end != '\0' || !(v >= lo && v <= hi)) {
        std::fprintf(stderr, "error: %s expects a number in [%g, %g], got '%s'\n", what, lo, hi, s);
        std::exit(2);
      }
      return v;
    };
    if (a == "--help" || a == "-h") {
      std::fputs(quadnav_jetson::k_usage, stdout);
      return 0;
    } else if (a == "--replay") {
      opt.replay = value("--replay");
    } else if (a == "--v4l2") {
      opt.v4l2 = value("--v4l2");
    } else if (a == "--size") {
      const char* s = value("--size");
      if (std::sscanf(s, "%dx%d", &opt.v4l2_width, &opt.v4l2_height) != 2) {
        std::fprintf(stderr, "error: --size expects WxH, got '%s'\n", s);
        return 2;
      }
    } else if (a == "--compare-opencv") {
      opt.compare_opencv = true;
    } else if (a == "--frames") {
      opt.frames = static_cast<long>(number("--frames", 1, 1e7));
    } else if (a == "--rate") {
      opt.rate = number("--rate", 1, 200);
    } else if (a == "--nfeatures") {
      opt.nfeatures = static_cast<int>(number("--nfeatures", 50, 5000));
    } else {
      std::fprintf(stderr, "error: unknown argument '%s'\n\n%s", a.c_str(),
                   quadnav_jetson::k_usage);
      return 2;
    }
  }
  if (opt.replay.empty() == opt.v4l2.empty()) {
    std::fprintf(stderr, "error: give one of --replay or --v4l2\n\n%s", quadnav_jetson::k_usage);
    return 2;
  }
  return quadnav_jetson::run(opt);
}
