/// @file
/// The image-driven closed loop, end to end: the path tracker steers the simulated
/// Go1 on poses that quadnav's own visual odometry measures from rendered stereo images.
///
/// At each camera tick t_k (20 Hz):
///  1. the renderer (render/stereo_camera.hpp) draws the stereo pair the robot's cameras see
///     from its TRUE pose: the exposure ends at t_k and lasts t_exp (auto-exposure at the light
///     level of the true position; longer at night, with the night sensor model), motion blur
///     averaging sub-frames over it, so the trot's vibration is in the images;
///  2. the front end (vo/frontend.hpp: enhancement policy -> ORB x2 -> sub-pixel stereo) and the
///     tracker (vo/tracker.hpp) estimate the camera pose at the exposure midpoint
///     t_mid = t_k - t_exp / 2, given the localiser's own prediction when it has one (the fused
///     IMU pose, `predict`), else the tracker's motion model;
///  3. a tracked pose, converted to the body frame with its covariance, is queued to arrive at
///     t_mid + `latency` (a configured delay, default 50 ms; the measured compute time is
///     reported beside it, see image_loop_config::latency_from_compute); a lost frame gives no
///     pose: the vision-only localiser then holds its last pose, the fused one coasts on the IMU;
///  4. arrived poses go to the localiser, its estimate to the tracker (pure_pursuit), and the
///     plant walks one period under the command, its IMU samples going to the localiser.
/// The VO's map is anchored at the robot's start pose (the robot is put down at a surveyed
/// spot, the route's start): `image_pose_source::set_start` makes the tracker's first keyframe
/// that camera pose, so VO, fused and route frames coincide and no alignment is needed.
/// Cross-track and heading errors are measured on the TRUE pose, as in sim/loop/closed_loop.hpp.
///
/// Localiser concept: that of closed_loop.hpp, plus optionally
///     void on_visual(const sim::visual_pose_measurement&, const Eigen::Matrix<double,6,6>& cov);
///         // the pose with its covariance (position in the route frame, local body rotation)
///     bool predict(Eigen::Isometry3d& world_T_body) const;   // the VO's prediction
/// (sim::loop::eskf_localiser has both; sim::loop::vision_localiser neither).
///
/// Memory: `image_pose_source` allocates at construction (renderers, front end, tracker,
/// images); `run_image_loop` keeps its queue and pose history on the stack and, after the
/// warm-up frames of the front end, does not allocate (tested). Nothing throws.
///
/// Length: about 730 lines, in one file because the loop, its pose source and the tick record
/// share the camera-tick timing above (exposure midpoint, latency queue, pose history); the
/// controller and the plant it drives live elsewhere (control/, sim/robot.hpp).
#pragma once

#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/camera/rectify.hpp"
#include "quadnav/sim/loop/closed_loop.hpp"
#include "quadnav/control/pure_pursuit.hpp"
#include "quadnav/control/recovery.hpp"
#include "quadnav/control/route.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/image/enhance.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/render/scene.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/visual_pose_model.hpp"
#include "quadnav/vo/frontend.hpp"
#include "quadnav/vo/tracker.hpp"
#include "quadnav/vo/types.hpp"

namespace quadnav::sim::loop {

/// The most recent true body poses of the plant (one per IMU sample), for the exposure's
/// motion blur: a fixed ring; `at(t)` interpolates (position linearly, attitude by slerp) and
/// clamps to the oldest / newest pose outside the span. No allocation.
template <std::size_t Capacity = 64>
class pose_history {
 public:
  static_assert(Capacity >= 2, "pose_history needs room for two poses");
  bool empty() const noexcept { return size_ == 0; }
  std::size_t size() const noexcept { return size_; }
  void clear() noexcept { size_ = head_ = 0; }
  /// Appends a pose; one not after the newest replaces nothing and is ignored.
  void push(const metrics::stamped_pose& p) noexcept {
    if (size_ > 0 && !(p.t > item(size_ - 1).t)) return;
    if (size_ == Capacity) {
      head_ = (head_ + 1) % Capacity;
      --size_;
    }
    items_[(head_ + size_) % Capacity] = p;
    ++size_;
  }
  /// world_T_body at time t (identity when empty).
  Eigen::Isometry3d at(double t) const noexcept {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    if (size_ == 0) return T;
    const metrics::stamped_pose* a = &item(0);
    const metrics::stamped_pose* b = a;
    if (!(t > a->t)) {
      b = a;
    } else if (!(t < item(size_ - 1).t)) {
      a = b = &item(size_ - 1);
    } else {
      std::size_t i = size_ - 1;
      while (i > 0 && item(i - 1).t > t) --i;
      a = &item(i - 1);
      b = &item(i);
    }
    if (a == b) {
      T.linear() = a->q.normalized().toRotationMatrix();
      T.translation() = a->p;
      return T;
    }
    const double f = (t - a->t) / (b->t - a->t);
    T.linear() = a->q.normalized().slerp(f, b->q.normalized()).toRotationMatrix();
    T.translation() = a->p + f * (b->p - a->p);
    return T;
  }

 private:
  const metrics::stamped_pose& item(std::size_t i) const noexcept {
    return items_[(head_ + i) % Capacity];
  }
  metrics::stamped_pose items_[Capacity];
  std::size_t head_ = 0, size_ = 0;
};

/// One rendered and tracked frame, as the loop queues it.
struct image_measurement {
  /// world_T_body from the VO at the exposure midpoint; valid only while tracking.
  sim::visual_pose_measurement pose;
  /// Covariance of `pose` from the VO's refinement: rows 0-2 the body position in the route
  /// frame [m^2], rows 3-5 a local (body-frame) rotation error [rad^2] (fusion::eskf's order).
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
  vo::tracking_state state = vo::tracking_state::not_initialized;
  vo::track_event event = vo::track_event::none;
  std::size_t inliers = 0, stereo_features = 0;
  double light = 1.0;       ///< light level the frame was exposed at
  bool night = false;       ///< the night sensor model ran
  double compute_ms = 0.0;  ///< front end + tracker wall time of this frame
};

/// The covariance of the body pose world_T_body = world_T_cam * cam_T_body given the VO's
/// covariance `cam_cov` of world_T_cam (vo/types.hpp's delta: camera-frame translation and
/// rotation, world_T_cam' = world_T_cam Exp(-delta)), in fusion::eskf's convention (world
/// position, local body rotation). To first order the body errors are
///     dp_b = R_wc (-v + [t_cb]x w),   dtheta_b = -R_bc w,
/// with t_cb the body origin in the camera and R_bc = body_R_cam; returns J C J^T. No allocation.
inline Eigen::Matrix<double, 6, 6> body_pose_covariance(
    const Eigen::Isometry3d& world_T_cam, const Eigen::Isometry3d& cam_T_body,
    const Eigen::Matrix<double, 6, 6>& cam_cov) noexcept {
  const Eigen::Matrix3d R_wc = world_T_cam.linear();
  const Eigen::Vector3d t = cam_T_body.translation();
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Zero();
  J.block<3, 3>(0, 0) = -R_wc;
  J.block<3, 3>(0, 3) = R_wc * tx;
  J.block<3, 3>(3, 3) = -cam_T_body.linear().transpose();
  const Eigen::Matrix<double, 6, 6> out = J * cam_cov * J.transpose();
  return 0.5 * (out + out.transpose());
}

/// Settings of an image_pose_source.
struct image_source_params {
  vo::frontend_params frontend{};
  vo::tracker_params tracker{};
  render::exposure_params exposure{};  ///< auto-exposure, motion blur sub-frames, night sensor
  render::render_options render{};
  std::uint64_t seed = 1;  ///< the night sensor's noise
};

/// The robot's eyes in the image loop: renders the stereo pair from the true body poses and
/// runs the quadnav VO on it. @tparam Enhancement the image/enhance.hpp policy (no_enhancement
/// or the paper's truncated_agc). Construction allocates; check `init_status()`. The scene must
/// outlive the source.
template <class Enhancement = image::no_enhancement>
class image_pose_source {
 public:
  image_pose_source(const render::scene& sc, const camera::stereo_calibration& rig,
                    const image_source_params& p)
      : p_(p),
        rig_(rig),
        rect_(rectify(rig, init_)),
        fe_(rig, rect_, p.frontend),
        tr_(fe_.camera(), p.tracker),
        left_(rig.cam0.width, rig.cam0.height),
        right_(rig.cam1.width, rig.cam1.height) {
    if (!init_.ok()) return;
    auto cams = render::stereo_camera::make(sc, rig, p.exposure, p.seed, p.render);
    if (!cams) {
      init_ = cams.error();
      return;
    }
    cams_ = std::move(cams.value());
    init_ = fe_.prepare(rig.cam0.width, rig.cam0.height);
    if (init_.ok()) init_ = tr_.init_status();
    // body_T_rect = body_T_cam0 * cam0_R_rect0
    Eigen::Isometry3d cam0_T_rect = Eigen::Isometry3d::Identity();
    cam0_T_rect.linear() = rect_.rect0_R_cam0.transpose();
    rect_T_body_ = (rig.cam0.body_T_cam * cam0_T_rect).inverse();
  }

  /// ok() when the rig, scene and settings were usable.
  status init_status() const noexcept { return init_; }
  const camera::stereo_calibration& rig() const noexcept { return rig_; }
  const image_source_params& params() const noexcept { return p_; }
  /// The rectified left camera in the body frame's inverse: cam_T_body.
  const Eigen::Isometry3d& cam_T_body() const noexcept { return rect_T_body_; }
  const vo::stereo_tracker& tracker() const noexcept { return tr_; }
  const gray8_image& last_left() const noexcept { return left_; }
  const gray8_image& last_right() const noexcept { return right_; }

  /// The auto-exposure time at light level `light` (s).
  double exposure_time(double light) const noexcept { return p_.exposure.exposure_time(light); }
  /// The left camera's focal length (pixels, x).
  double focal_px() const noexcept { return rig_.cam0.model.params[0]; }

  /// Anchors the VO's map at the robot's start: the first keyframe gets the camera pose of
  /// `world_T_body`, and the tracker forgets any map. No allocation.
  void set_start(const Eigen::Isometry3d& world_T_body) noexcept {
    tr_.reset();
    tr_.set_initial_pose(world_T_body * rect_T_body_.inverse());
  }

  /// Renders and tracks frame `frame` (its index, for the sensor noise) exposed up to
  /// `t_end` at light level `light` in (0, 1]; `world_T_body(t)` gives the true body pose
  /// (e.g. pose_history::at). `predicted_world_T_body` (may be null): the caller's prediction
  /// of the body pose for the tracker. `out` gets the pose (valid while tracking) with
  /// t_meas = the exposure midpoint and t_arrival = t_meas + `latency`. Errors (nothing
  /// tracked, `out` untouched): an unusable source, a light level outside (0, 1], a
  /// non-finite time, the renderer's, front end's and tracker's errors. No allocation after
  /// the front end's warm-up.
  template <class PoseFn>
  status measure(const PoseFn& world_T_body, double t_end, double light, std::uint64_t frame,
                 double latency, const Eigen::Isometry3d* predicted_world_T_body,
                 image_measurement& out) noexcept {
    QUADNAV_TRY(init_);
    if (!std::isfinite(t_end) || !std::isfinite(latency) || latency < 0.0)
      return status(errc::not_finite, "image_pose_source: bad time or latency");
    if (!(light > 0.0 && light <= 1.0))
      return status(errc::invalid_argument, "image_pose_source: light must be in (0, 1]");
    const double t_exp = p_.exposure.exposure_time(light);
    const double t_mid = t_end - 0.5 * t_exp;
    render::capture_info info{};
    QUADNAV_TRY(cams_.capture(world_T_body, t_mid, light, frame, 0, left_.view(), &info));
    QUADNAV_TRY(cams_.capture(world_T_body, t_mid, light, frame, 1, right_.view(), nullptr));
    using clock = std::chrono::steady_clock;
    const auto c0 = clock::now();
    auto feats = fe_.process(left_.cview(), right_.cview());
    if (!feats) return feats.error();
    Eigen::Isometry3d pred_cam;
    const Eigen::Isometry3d* pred = nullptr;
    if (predicted_world_T_body != nullptr && predicted_world_T_body->matrix().allFinite()) {
      pred_cam = *predicted_world_T_body * rect_T_body_.inverse();
      pred = &pred_cam;
    }
    auto tk = tr_.track(t_mid, *feats, pred);
    if (!tk) return tk.error();
    const double compute_ms = std::chrono::duration<double, std::milli>(clock::now() - c0).count();
    image_measurement m;
    m.state = tk->state;
    m.event = tk->event;
    m.inliers = tk->inliers;
    m.stereo_features = tk->stereo_features;
    m.light = light;
    m.night = info.night;
    m.compute_ms = compute_ms;
    m.pose.t_meas = t_mid;
    m.pose.t_arrival = t_mid + latency;
    m.pose.valid = tk->state == vo::tracking_state::tracking;
    if (m.pose.valid) {
      const Eigen::Isometry3d wb = tk->world_T_cam * rect_T_body_;
      m.pose.p = wb.translation();
      m.pose.q = Eigen::Quaterniond(wb.linear()).normalized();
      m.covariance = body_pose_covariance(tk->world_T_cam, rect_T_body_, tk->covariance);
    }
    out = m;
    return status::success();
  }

 private:
  static camera::stereo_rectification rectify(const camera::stereo_calibration& rig, status& st) {
    auto r = camera::stereo_rectify(rig);
    if (!r) {
      st = r.error();
      return camera::stereo_rectification{};
    }
    st = status::success();
    return *r;
  }

  image_source_params p_;
  status init_{};
  camera::stereo_calibration rig_;
  camera::stereo_rectification rect_;
  render::stereo_camera cams_;
  vo::stereo_frontend<Enhancement> fe_;
  vo::stereo_tracker tr_;
  gray8_image left_, right_;
  Eigen::Isometry3d rect_T_body_ = Eigen::Isometry3d::Identity();
};

/// Settings of an image-driven run.
struct image_loop_config {
  double seconds = 60.0;        ///< longest walk (s); the run ends earlier at the goal
  double rate_hz = 20.0;        ///< camera and control rate
  double settle_seconds = 0.0;  ///< errors before this time are not counted
  /// Delay from the exposure midpoint to the pose reaching the localiser (s). The Jetson's
  /// per-frame budget is 50 ms (bench/RESULTS.md); this machine's compute time is reported in
  /// the result and is not used unless `latency_from_compute`.
  double latency = 0.05;
  /// Use half the exposure plus the measured front-end + tracker time as the delay instead
  /// (not reproducible from run to run: timing depends on the machine's load).
  bool latency_from_compute = false;
  /// Light level along the route (render/scene.hpp: one level per route segment of the TRUE
  /// position's projection on the tracker's route); empty: day (1) everywhere.
  render::light_schedule lights{};
  /// Without a new valid pose for this long (s) the robot stands still until one arrives:
  /// `max_pose_age` for localisers without a prediction (the vision-only pose is frozen, so a
  /// robot turning on it would over-rotate), `max_coast_age` for those with one (the fused
  /// pose coasts on the IMU meanwhile). Infinity: never.
  double max_pose_age = 0.25;
  double max_coast_age = 1.0;
  /// Exposure-aware turning: the tracker's yaw-rate limit is lowered to
  /// max_blur_px / (f t_exp) so that a turn smears the image by at most this many pixels
  /// during the exposure t_exp at the current light (f: the focal length in pixels). By day
  /// (4 ms) the Go1's 1.5 rad/s is below it; at light 0.01 (20 ms, f = 229 px at 376 x 240)
  /// it allows 0.44 rad/s. 0: off.
  double max_blur_px = 2.0;
  bool use_prediction = true;  ///< hand the localiser's predict() to the VO tracker
  bool use_covariance = true;  ///< hand the VO covariance to localisers that take one
  bool stop_at_goal = true;    ///< end the run when the tracker reaches its goal
  /// End the run when the localiser has had no estimate at all for this long (s) from the
  /// start (a VO that never initialises: the robot only stands). Infinity: never.
  double give_up_after = std::numeric_limits<double>::infinity();
  /// What the robot does while its pose is stale (control/recovery.hpp): hold, then back up
  /// along its recorded path and turn towards the route. `recovery.enabled = false`: hold only.
  recovery_params recovery{};
  /// While the VO is lost, hand localisers without a prediction (vision-only) the dead-reckoned
  /// pose as the VO's prediction: the last delivered visual pose moved by the commands since
  /// (command_odometry). The tracker relocalises around it and re-initialises its new map AT
  /// it, so the new map is in the route frame; without it the new map starts at the last good
  /// pose, however far the robot walked or turned blind since. Off by default: on the slow
  /// night test (light 0.01, seed 2) it made the VO relocalise wrongly after a brief loss
  /// (85 % of frames tracked, route not completed, 9.7 cm cross-track RMSE; off: 97 %, completed,
  /// 0.8 cm), so the benefit seen on other seeds (docs/control.md) is not yet safe to default.
  bool predict_when_lost = false;
  /// A robot that regains its pose within this distance (m, route progress) of a corner it
  /// would stop and turn at rounds that corner instead (pure pursuit with corner_stop_angle 0
  /// until it is 0.5 m past it): walking up to the vertex again would put its camera where
  /// the VO was lost (docs/control.md, the corner loss). 0: never.
  double round_corner_within = 1.0;
  /// Zero-velocity updates: once the command has been "stand" for this long (s; the Go1's
  /// velocity response, 0.15 s critically damped, leaves under 2 % of the speed after 0.75 s),
  /// localisers with `on_stand(t)` are told each tick that the robot stands (eskf_localiser:
  /// fusion::eskf::push_zero_velocity). Infinity: never.
  double zero_velocity_after = 0.75;
  /// Staleness limit of the guide pose (m; default 0.1, infinity: off). For localisers that report their
  /// own position uncertainty (`bool horizontal_sigma(double&) const`: eskf_localiser, the
  /// largest 1-sigma of the filter's horizontal position covariance), the estimate is trusted
  /// for motion only while that sigma is at most this bound. Beyond it the robot neither
  /// follows the route nor backs up or turns on the coasted pose: the tick counts as stale and
  /// the recovery behaviour gets no guide, so the robot holds (and takes zero-velocity updates
  /// while it stands) until a visual pose arrives with which the sigma is back under the bound
  /// (latched: zero-velocity updates alone do not restore trust).
  /// 0.1 m (the default): three sigma is then 0.3 m, half the 0.6 m clearance
  /// between the patrol route and the hall's walls (and under the tracker's 0.35 m minimum
  /// look-ahead). Localisers without a sigma (vision_localiser) are not affected.
  /// docs/control.md has the measurements behind the default.
  double max_guide_sigma = 0.1;
};

/// What an image-driven run measured.
struct image_loop_result {
  closed_loop_result loop;      ///< cross-track, heading, estimate error (planar), progress
  std::size_t frames = 0;       ///< rendered and processed frames
  std::size_t tracked = 0;      ///< frames the VO tracked
  std::size_t lost = 0;         ///< frames lost after the VO had started
  std::size_t not_started = 0;  ///< frames before the VO's first map
  std::size_t initialized = 0, relocalized = 0, reinitialized = 0;  ///< VO events
  std::size_t night_frames = 0;
  std::size_t held_ticks = 0;     ///< ticks standing because the pose was older than max_pose_age
  std::size_t stale_ticks = 0;    ///< ticks with a stale pose (holding, backing or turning)
  std::size_t stand_updates = 0;  ///< ticks the localiser was told the robot stands (on_stand)
  std::size_t lost_predictions = 0;  ///< lost frames given the dead-reckoned prediction
  std::size_t corners_rounded = 0;   ///< stop corners rounded after a recovery near them
  /// Ticks the guide was not trusted (its horizontal sigma above `max_guide_sigma`).
  std::size_t untrusted_ticks = 0;
  /// Largest horizontal 1-sigma the localiser reported (m; NaN: it reports none).
  double guide_sigma_max = std::numeric_limits<double>::quiet_NaN();
  recovery_stats recovery;  ///< what the recovery behaviour did
  error_stats vo_error;     ///< 3-D body position error of each tracked VO pose (route frame, m)
  double compute_ms_sum = 0.0, compute_ms_max = 0.0;
  bool goal_reached = false;  ///< the tracker (on its estimate) reached the goal
  double goal_time = std::numeric_limits<double>::quiet_NaN();  ///< when (s)
  double true_goal_distance =
      std::numeric_limits<double>::quiet_NaN();  ///< truth to goal at the end (m)
  /// Reached the goal with the TRUE pose within `tolerance` of it.
  bool completed(double tolerance = 0.25) const noexcept {
    return goal_reached && true_goal_distance <= tolerance;
  }
  double tracked_share() const noexcept {
    return frames == 0 ? 0.0 : static_cast<double>(tracked) / static_cast<double>(frames);
  }
  double mean_compute_ms() const noexcept {
    return frames == 0 ? 0.0 : compute_ms_sum / static_cast<double>(frames);
  }
};

/// One tick of an image-driven run, for observers.
struct image_loop_tick {
  closed_loop_tick loop;
  vo::tracking_state vo_state = vo::tracking_state::not_initialized;
  double light = 1.0;
  bool held = false;  ///< the pose was stale (recovery state other than following)
  recovery_state recovery = recovery_state::following;
};

/// An observer of image_loop_tick that does nothing.
struct no_image_tick_observer {
  void operator()(const image_loop_tick&) noexcept {}
};

namespace detail {

template <class L, class = void>
struct has_predict : std::false_type {};
template <class L>
struct has_predict<
    L, std::void_t<decltype(std::declval<const L&>().predict(std::declval<Eigen::Isometry3d&>()))>>
    : std::true_type {};

template <class L, class = void>
struct has_cov_visual : std::false_type {};
template <class L>
struct has_cov_visual<L, std::void_t<decltype(std::declval<L&>().on_visual(
                             std::declval<const sim::visual_pose_measurement&>(),
                             std::declval<const Eigen::Matrix<double, 6, 6>&>()))>>
    : std::true_type {};

template <class L, class = void>
struct has_on_stand : std::false_type {};
template <class L>
struct has_on_stand<L, std::void_t<decltype(std::declval<L&>().on_stand(double{}))>>
    : std::true_type {};

template <class L, class = void>
struct has_horizontal_sigma : std::false_type {};
template <class L>
struct has_horizontal_sigma<
    L, std::void_t<decltype(std::declval<const L&>().horizontal_sigma(std::declval<double&>()))>>
    : std::true_type {};

/// The localiser's horizontal 1-sigma (m) when it reports one, else false.
template <class Localiser>
bool horizontal_sigma(const Localiser& loc, double& out) noexcept {
  if constexpr (has_horizontal_sigma<Localiser>::value) {
    return loc.horizontal_sigma(out);
  } else {
    static_cast<void>(loc);
    static_cast<void>(out);
    return false;
  }
}

template <class Localiser>
void deliver(Localiser& loc, const image_measurement& m, bool use_cov) noexcept {
  if constexpr (has_cov_visual<Localiser>::value) {
    if (use_cov) {
      loc.on_visual(m.pose, m.covariance);
      return;
    }
  }
  static_cast<void>(use_cov);
  loc.on_visual(m.pose);
}

template <class Localiser>
bool predict(const Localiser& loc, Eigen::Isometry3d& out) noexcept {
  if constexpr (has_predict<Localiser>::value) {
    return loc.predict(out);
  } else {
    static_cast<void>(loc);
    static_cast<void>(out);
    return false;
  }
}

/// Forwards plant samples to the localiser and records the true pose at each.
template <class Plant, class Localiser, class History>
struct recording_sink {
  Localiser* loc;
  const Plant* plant;
  History* history;
  template <class Sample>
  void on_sample(const Sample& s) noexcept {
    loc->on_sample(s);
    history->push(plant->truth());
  }
};

}  // namespace detail

/// Runs the image-driven loop (file comment). `tracker` must hold a route; `source` is
/// anchored here at the plant's start pose (`set_start`). Stops early at the goal (when
/// `cfg.stop_at_goal`) or with the plant's or the source's error (the result then holds what
/// was measured so far). Allocation-free except for the front end's warm-up frames.
template <class Plant, class Localiser, class Source, class Observer = no_image_tick_observer>
status run_image_loop(Plant& plant, Localiser& localiser, Source& source, pure_pursuit& tracker,
                      const image_loop_config& cfg, image_loop_result& result,
                      Observer&& observer = Observer{}) noexcept {
  if (tracker.current_route().empty())
    return status(errc::not_initialized, "run_image_loop: the tracker has no route");
  if (!(cfg.rate_hz > 0.0) || !(cfg.seconds > 0.0) || !std::isfinite(cfg.seconds) ||
      !std::isfinite(cfg.latency) || cfg.latency < 0.0 || !(cfg.max_pose_age > 0.0) ||
      !(cfg.max_coast_age > 0.0) || !(cfg.max_blur_px >= 0.0) || !std::isfinite(cfg.max_blur_px) ||
      !(cfg.zero_velocity_after >= 0.0) || !(cfg.max_guide_sigma > 0.0))
    return status(errc::invalid_argument,
                  "run_image_loop: bad rate, duration, latency or pose age");
  for (double l : cfg.lights.segment_level)
    if (!(l > 0.0 && l <= 1.0))
      return status(errc::invalid_argument, "run_image_loop: light levels must be in (0, 1]");
  QUADNAV_TRY(source.init_status());
  const route& r = tracker.current_route();
  const double dt = 1.0 / cfg.rate_hz;
  const std::size_t ticks = static_cast<std::size_t>(std::llround(cfg.seconds * cfg.rate_hz));
  arrival_queue<64, image_measurement> queue;
  pose_history<64> history;
  history.push(plant.truth());
  {
    const metrics::stamped_pose s0 = plant.truth();
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = s0.q.normalized().toRotationMatrix();
    T.translation() = s0.p;
    source.set_start(T);
  }
  detail::recording_sink<Plant, Localiser, pose_history<64>> sink{&localiser, &plant, &history};
  auto truth_at = [&history](double t) { return history.at(t); };
  result = image_loop_result{};
  closed_loop_result& lr = result.loop;
  body_command u{};
  double first_progress = std::numeric_limits<double>::quiet_NaN();
  double last_pose_arrival = -std::numeric_limits<double>::infinity();
  bool vo_started = false;
  const double max_age =
      detail::has_predict<Localiser>::value ? cfg.max_coast_age : cfg.max_pose_age;
  recovery_controller recovery;
  QUADNAV_TRY(recovery.set_params(cfg.recovery));
  command_odometry<64> odometry;
  // The last delivered visual pose in 3-D and planar form (the dead-reckoned prediction keeps
  // its height, roll and pitch).
  Eigen::Isometry3d last_visual = Eigen::Isometry3d::Identity();
  pose2d last_visual_2d{};
  bool vo_lost = false;
  double standing_for = 0.0;
  const pure_pursuit_params base = tracker.params();
  double yaw_limit = base.limits.yaw_rate_max;
  double corner_stop = base.corner_stop_angle;
  // After a recovery within `round_corner_within` of a stop corner, that corner is rounded
  // (corner_stop_angle 0) until the progress passes it by 0.5 m.
  bool rounding = false;
  double round_until = 0.0;
  std::size_t recovered_seen = 0;
  bool distrusted = false;  // the guide's sigma passed max_guide_sigma (latched)
  for (std::size_t k = 0; k < ticks; ++k) {
    const double t = plant.time();
    const metrics::stamped_pose truth = plant.truth();
    image_loop_tick tick;
    tick.loop.t = t;
    tick.loop.truth = planar_pose(truth.p, truth.q);
    const route_projection pr = r.project(tick.loop.truth);
    tick.light = cfg.lights.level(pr.segment, pr.s - r.segment(pr.segment).s0);
    {
      double w = base.limits.yaw_rate_max;
      if (cfg.max_blur_px > 0.0)
        w = std::fmin(w, cfg.max_blur_px / (source.focal_px() * source.exposure_time(tick.light)));
      if (rounding && tracker.report().progress > round_until) rounding = false;
      const double corner = rounding ? 0.0 : base.corner_stop_angle;
      if (w != yaw_limit || corner != corner_stop) {
        pure_pursuit_params pp = base;
        pp.limits.yaw_rate_max = w;
        pp.corner_stop_angle = corner;
        if (tracker.set_params(pp).ok()) {
          yaw_limit = w;
          corner_stop = corner;
        }
      }
    }
    // 1.-2. The frame exposed up to now, and the VO on it.
    Eigen::Isometry3d pred;
    bool have_pred = cfg.use_prediction && detail::predict(localiser, pred);
    if (!have_pred && !detail::has_predict<Localiser>::value && cfg.predict_when_lost && vo_lost) {
      pose2d dr;
      if (odometry.pose_at(t, dr)) {
        // last_visual moved by the planar motion since: rotate about z by the yaw change and
        // shift by the planar displacement.
        pred = last_visual;
        pred.linear() =
            Eigen::AngleAxisd(wrap_angle(dr.yaw - last_visual_2d.yaw), Eigen::Vector3d::UnitZ()) *
            last_visual.linear();
        pred.translation().x() = dr.x;
        pred.translation().y() = dr.y;
        have_pred = true;
        ++result.lost_predictions;
      }
    }
    image_measurement m;
    const double latency = cfg.latency;
    QUADNAV_TRY(source.measure(truth_at, t, tick.light, static_cast<std::uint64_t>(k + 1), latency,
                               have_pred ? &pred : nullptr, m));
    if (cfg.latency_from_compute) m.pose.t_arrival = t + 1e-3 * m.compute_ms;
    ++result.frames;
    result.compute_ms_sum += m.compute_ms;
    if (m.compute_ms > result.compute_ms_max) result.compute_ms_max = m.compute_ms;
    if (m.night) ++result.night_frames;
    if (m.event == vo::track_event::initialized) ++result.initialized;
    if (m.event == vo::track_event::relocalized) ++result.relocalized;
    if (m.event == vo::track_event::reinitialized) ++result.reinitialized;
    if (m.state != vo::tracking_state::not_initialized) vo_started = true;
    vo_lost = m.state == vo::tracking_state::lost;
    tick.vo_state = m.state;
    if (m.pose.valid) {
      ++result.tracked;
      const Eigen::Isometry3d T = history.at(m.pose.t_meas);
      result.vo_error.add((m.pose.p - T.translation()).norm());
      if (!queue.push(m))
        return status(errc::capacity_exceeded, "run_image_loop: visual latency beyond 64 frames");
    } else if (vo_started) {
      ++result.lost;
    } else {
      ++result.not_started;
    }
    // 3. Arrivals up to now.
    while (!queue.empty() && queue.front().pose.t_arrival <= t + 1e-12) {
      const image_measurement& a = queue.front();
      detail::deliver(localiser, a, cfg.use_covariance);
      last_visual.linear() = a.pose.q.normalized().toRotationMatrix();
      last_visual.translation() = a.pose.p;
      last_visual_2d = planar_pose(a.pose.p, a.pose.q);
      odometry.anchor(a.pose.t_meas, last_visual_2d);
      last_pose_arrival = t;
      ++lr.visual_received;
      queue.pop();
    }
    // 4. Estimate and command.
    tick.loop.has_estimate = localiser.estimate(t, tick.loop.estimate);
    // The staleness limit: a guide whose own uncertainty exceeds the bound is not walked on.
    // Latched: only a visual pose that brings the sigma back under the bound restores trust
    // (a zero-velocity update while standing shrinks it a little through the position-velocity
    // correlation, which must not start the robot walking blind again).
    double sigma = 0.0;
    if (tick.loop.has_estimate && detail::horizontal_sigma(localiser, sigma)) {
      if (!(sigma <= result.guide_sigma_max)) result.guide_sigma_max = sigma;
      if (!(sigma <= cfg.max_guide_sigma))
        distrusted = true;
      else if (distrusted && last_pose_arrival == t)
        distrusted = false;
    }
    const bool trusted = !distrusted;
    if (!trusted) ++result.untrusted_ticks;
    const bool stale = tick.loop.has_estimate && (t - last_pose_arrival > max_age || !trusted);
    if (tick.loop.has_estimate) {
      body_command next;
      if (tracker.step(tick.loop.estimate, dt, next).ok()) {
        u = next;
        if (std::isnan(first_progress)) first_progress = tracker.report().progress;
      } else {
        ++lr.tracker_refusals;
      }
      // The recovery behaviour's guide: the fused estimate (it coasts on the IMU), else the
      // dead-reckoned pose.
      pose2d guide = tick.loop.estimate;
      bool have_guide = trusted;
      if (!detail::has_predict<Localiser>::value)
        have_guide = trusted && odometry.pose_at(t, guide);
      if (!stale) recovery.record_path(tick.loop.estimate);
      const tracking_report& rep = tracker.report();
      u = recovery.step(t, dt, stale, have_guide, guide, rep.carrot_x, rep.carrot_y, u);
      if (recovery.stats().recovered > recovered_seen) {
        recovered_seen = recovery.stats().recovered;
        if (!rounding && rep.to_corner < cfg.round_corner_within) {
          rounding = true;
          round_until = rep.progress + rep.to_corner + 0.5;
          ++result.corners_rounded;
        }
      }
      tick.recovery = recovery.state();
      tick.held = stale;
      if (stale) ++result.stale_ticks;
      if (recovery.state() == recovery_state::holding) ++result.held_ticks;
    } else {
      ++lr.ticks_without_estimate;
      u = body_command{};
      if (std::isnan(first_progress) && t >= cfg.give_up_after) {
        observer(tick);
        ++lr.ticks;
        break;
      }
    }
    tick.loop.command = u;
    tick.loop.cross_track = pr.distance;
    tick.loop.heading_error = pr.heading_error;
    if (t >= cfg.settle_seconds) {
      lr.cross_track.add(pr.distance);
      lr.heading.add(pr.heading_error);
      if (tick.loop.has_estimate)
        lr.estimate_error.add(std::hypot(tick.loop.estimate.x - tick.loop.truth.x,
                                         tick.loop.estimate.y - tick.loop.truth.y));
    }
    observer(tick);
    ++lr.ticks;
    if (tick.loop.has_estimate && tracker.report().goal_reached && !result.goal_reached) {
      result.goal_reached = true;
      result.goal_time = t;
      if (cfg.stop_at_goal) break;
    }
    // 5. Walk one period; then a zero-velocity update when the robot has been told to stand.
    odometry.push_command(t, u);
    QUADNAV_TRY(plant.advance(u, dt, sink));
    const bool stand = u.vx == 0.0 && u.vy == 0.0 && u.yaw_rate == 0.0;
    standing_for = stand ? standing_for + dt : 0.0;
    if constexpr (detail::has_on_stand<Localiser>::value) {
      if (stand && standing_for >= cfg.zero_velocity_after) {
        localiser.on_stand(plant.time());
        ++result.stand_updates;
      }
    }
  }
  result.recovery = recovery.stats();
  if (yaw_limit != base.limits.yaw_rate_max || corner_stop != base.corner_stop_angle)
    static_cast<void>(tracker.set_params(base));
  lr.progress = std::isnan(first_progress) ? 0.0 : tracker.report().progress - first_progress;
  // The goal: an open route's end, or a closed route's start after its laps.
  const route_sample goal = r.sample(r.closed() ? 0.0 : r.length());
  const metrics::stamped_pose end = plant.truth();
  result.true_goal_distance = std::hypot(end.p.x() - goal.x, end.p.y() - goal.y);
  return status::success();
}

}  // namespace quadnav::sim::loop
