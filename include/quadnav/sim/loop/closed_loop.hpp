/// @file
/// Closed-loop path tracking in simulation: a robot (the plant) walks a route under the
/// regulated pure-pursuit tracker, which sees only a pose estimate built from the simulated
/// sensors: the stereo-SLAM-like visual pose stream (sim/visual_pose_model.hpp) and, for a
/// fused estimate, the robot's inertial or odometric samples.
///
/// The loop runs at the camera's 20 Hz (section 2.2 of the paper: the camera must sustain
/// more than 20 Hz). At each tick t_k:
///  1. the camera exposes a frame of the true pose; the visual model turns it into a
///     measurement that arrives at t_k + latency (or none during a dark stretch);
///  2. measurements whose arrival time has come are handed to the localiser;
///  3. the localiser's estimate at t_k goes to the tracker, which returns a body command;
///  4. the plant walks for one period under that command, handing its sensor samples to the
///     localiser as they occur.
/// Cross-track and heading errors are measured on the TRUE pose against the route.
///
/// Plant concept (e.g. the adapters in sim/loop/loop_models.hpp):
///
///     double time() const noexcept;                          // s
///     metrics::stamped_pose truth() const noexcept;          // world_T_body at time()
///     double gait_phase() const noexcept;                    // rad, NaN without a gait
///     template <class Sink> status advance(const body_command& u, double dt, Sink& sink) noexcept;
///         // walks dt seconds; calls sink.on_sample(s) for each sensor sample s it produces
///
/// Localiser concept:
///
///     template <class Sample> void on_sample(const Sample& s) noexcept;   // plant samples
///     void on_visual(const sim::visual_pose_measurement& m) noexcept;     // arrived poses
///     bool estimate(double t, pose2d& out) noexcept;                      // false: none yet
///
/// Everything after construction is allocation-free (the arrival queue is fixed-size).
#pragma once

#include <cmath>
#include <cstddef>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/control/pure_pursuit.hpp"
#include "quadnav/control/recovery.hpp"
#include "quadnav/control/route.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/visual_pose_model.hpp"

namespace quadnav::sim::loop {

// The on-robot controller's types (control/) that the harness drives.
using control::body_command;
using control::command_odometry;
using control::k_pi;
using control::pose2d;
using control::pure_pursuit;
using control::pure_pursuit_params;
using control::recovery_controller;
using control::recovery_params;
using control::recovery_state;
using control::recovery_stats;
using control::route;
using control::route_projection;
using control::route_sample;
using control::tracking_report;
using control::wrap_angle;

/// The planar pose of a 3-D pose: position x, y and the heading of the body's x axis
/// projected on the ground plane (well defined while the body is not pitched by 90 degrees).
inline pose2d planar_pose(const Eigen::Vector3d& p, const Eigen::Quaterniond& q) noexcept {
  const Eigen::Vector3d fwd = q * Eigen::Vector3d::UnitX();
  pose2d out;
  out.x = p.x();
  out.y = p.y();
  out.yaw = std::atan2(fwd.y(), fwd.x());
  return out;
}

/// Visual measurements waiting for their arrival time: a fixed ring, in arrival order.
/// `Item` is the measurement type (sim::visual_pose_measurement, or sim/loop/image_loop.hpp's
/// image_measurement, which carries the VO's covariance as well).
template <std::size_t Capacity = 32, class Item = sim::visual_pose_measurement>
class arrival_queue {
 public:
  bool empty() const noexcept { return size_ == 0; }
  std::size_t size() const noexcept { return size_; }
  /// Appends (arrivals are non-decreasing); false when full.
  bool push(const Item& m) noexcept {
    if (size_ == Capacity) return false;
    items_[(head_ + size_) % Capacity] = m;
    ++size_;
    return true;
  }
  const Item& front() const noexcept { return items_[head_]; }
  void pop() noexcept {
    head_ = (head_ + 1) % Capacity;
    --size_;
  }

 private:
  Item items_[Capacity];
  std::size_t head_ = 0;
  std::size_t size_ = 0;
};

/// The vision-only localiser: the latest visual pose that has arrived, held until the next
/// one (through dark stretches too). Ignores the plant's samples.
class vision_localiser {
 public:
  template <class Sample>
  void on_sample(const Sample&) noexcept {}
  void on_visual(const sim::visual_pose_measurement& m) noexcept {
    if (!m.valid) return;
    last_ = planar_pose(m.p, m.q);
    have_ = true;
  }
  bool estimate(double /*t*/, pose2d& out) const noexcept {
    if (!have_) return false;
    out = last_;
    return true;
  }
  void reset() noexcept { have_ = false; }

 private:
  pose2d last_{};
  bool have_ = false;
};

/// The reference localiser: the plant's TRUE planar pose (what the tracker does with a perfect
/// estimate, its own floor). `Plant` has `truth()` returning a state with `p` and `q`; the plant
/// is read through the pointer, which must outlive the localiser.
template <class Plant>
struct truth_localiser {
  const Plant* plant = nullptr;
  template <class Sample>
  void on_sample(const Sample&) noexcept {}
  void on_visual(const sim::visual_pose_measurement&) noexcept {}
  bool estimate(double /*t*/, pose2d& out) const noexcept {
    if (plant == nullptr) return false;
    const auto s = plant->truth();
    out = planar_pose(s.p, s.q);
    return true;
  }
};

/// Settings of a closed-loop run.
struct closed_loop_config {
  double seconds = 60.0;        ///< duration of the walk (s)
  double rate_hz = 20.0;        ///< camera and control rate
  double settle_seconds = 0.0;  ///< errors before this time are not counted
};

/// Running statistics of one error signal.
struct error_stats {
  double sum_sq = 0.0;
  double max_abs = 0.0;
  std::size_t count = 0;
  void add(double e) noexcept {
    sum_sq += e * e;
    const double a = std::fabs(e);
    if (a > max_abs) max_abs = a;
    ++count;
  }
  double rmse() const noexcept {
    return count == 0 ? 0.0 : std::sqrt(sum_sq / static_cast<double>(count));
  }
};

/// What a closed-loop run measured.
struct closed_loop_result {
  error_stats cross_track;     ///< distance of the TRUE pose to the route (m)
  error_stats heading;         ///< true yaw minus the route heading at the closest point (rad)
  error_stats estimate_error;  ///< planar position error of the estimate the tracker saw (m)
  double progress = 0.0;       ///< route progress made by the tracker during the run (m)
  std::size_t ticks = 0;
  std::size_t ticks_without_estimate = 0;
  std::size_t visual_received = 0;   ///< valid visual poses handed to the localiser
  std::size_t tracker_refusals = 0;  ///< steps the tracker refused (bad estimate)
};

/// One tick, for observers (plots, logs).
struct closed_loop_tick {
  double t = 0.0;
  pose2d truth{};
  pose2d estimate{};
  bool has_estimate = false;
  body_command command{};
  double cross_track = 0.0;  ///< unsigned distance of the truth to the route
  double heading_error = 0.0;
};

/// An observer that does nothing.
struct no_tick_observer {
  void operator()(const closed_loop_tick&) noexcept {}
};

namespace detail {
template <class Localiser>
struct sample_forwarder {
  Localiser* loc;
  template <class Sample>
  void on_sample(const Sample& s) noexcept {
    loc->on_sample(s);
  }
};
}  // namespace detail

/// Runs the loop described in the file comment. `tracker` must hold a route (its parameters are
/// used as they are); `camera` is the visual pose model (seeded by the caller). Stops early
/// with the plant's or the camera model's error. Allocation-free.
template <class Plant, class Localiser, class Observer = no_tick_observer>
status run_closed_loop(Plant& plant, Localiser& localiser, sim::visual_pose_model& camera,
                       pure_pursuit& tracker, const closed_loop_config& cfg,
                       closed_loop_result& result, Observer&& observer = Observer{}) noexcept {
  if (tracker.current_route().empty()) {
    return status(errc::not_initialized, "run_closed_loop: the tracker has no route");
  }
  if (!(cfg.rate_hz > 0.0) || !(cfg.seconds > 0.0) || !std::isfinite(cfg.seconds)) {
    return status(errc::invalid_argument, "run_closed_loop: rate and duration must be > 0");
  }
  const route& r = tracker.current_route();
  const double dt = 1.0 / cfg.rate_hz;
  const std::size_t ticks = static_cast<std::size_t>(std::llround(cfg.seconds * cfg.rate_hz));
  arrival_queue<64> queue;
  detail::sample_forwarder<Localiser> sink{&localiser};
  result = closed_loop_result{};
  body_command u{};
  double first_progress = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t k = 0; k < ticks; ++k) {
    const double t = plant.time();
    const metrics::stamped_pose truth = plant.truth();
    // 1. The camera's frame of this instant.
    sim::visual_pose_measurement m;
    QUADNAV_TRY(camera.measure(truth, plant.gait_phase(), m));
    if (m.valid && !queue.push(m)) {
      return status(errc::capacity_exceeded, "run_closed_loop: visual latency beyond 64 frames");
    }
    // 2. Arrivals up to now.
    while (!queue.empty() && queue.front().t_arrival <= t + 1e-12) {
      localiser.on_visual(queue.front());
      ++result.visual_received;
      queue.pop();
    }
    // 3. Estimate and command.
    closed_loop_tick tick;
    tick.t = t;
    tick.truth = planar_pose(truth.p, truth.q);
    tick.has_estimate = localiser.estimate(t, tick.estimate);
    if (tick.has_estimate) {
      body_command next;
      if (tracker.step(tick.estimate, dt, next).ok()) {
        u = next;
        if (std::isnan(first_progress)) first_progress = tracker.report().progress;
      } else {
        ++result.tracker_refusals;  // keep the previous command for one period
      }
    } else {
      ++result.ticks_without_estimate;
      u = body_command{};  // stand still until the first pose arrives
    }
    tick.command = u;
    const route_projection pr = r.project(tick.truth);
    tick.cross_track = pr.distance;
    tick.heading_error = pr.heading_error;
    if (t >= cfg.settle_seconds) {
      result.cross_track.add(pr.distance);
      result.heading.add(pr.heading_error);
      if (tick.has_estimate) {
        result.estimate_error.add(
            std::hypot(tick.estimate.x - tick.truth.x, tick.estimate.y - tick.truth.y));
      }
    }
    observer(tick);
    ++result.ticks;
    // 4. Walk one period.
    QUADNAV_TRY(plant.advance(u, dt, sink));
  }
  result.progress = std::isnan(first_progress) ? 0.0 : tracker.report().progress - first_progress;
  return status::success();
}

}  // namespace quadnav::sim::loop
