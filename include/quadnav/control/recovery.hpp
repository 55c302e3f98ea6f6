/// @file
/// Recovery after a loss of the visual pose: the robot's side of regaining a view
/// the visual odometry can use.
///
/// The hold rule of sim/loop/image_loop.hpp makes the robot stand when its pose is stale (no new
/// visual pose for `max_pose_age` / `max_coast_age`). Standing gives the VO no new view: a robot
/// lost with its camera close to a wall stays lost. `recovery_controller` is a small state
/// machine run after the tracker each control tick:
///
///     following --(pose stale)--> holding --(stale for hold_seconds)--> backing
///     backing --(backed back_distance, or timeout)--> turning --(turned, or timeout)--> holding
///     holding / backing / turning --(fresh pose)--> following
///
/// - following: the tracker's command passes through.
/// - holding: stand (the command is zero).
/// - backing: walk slowly (`back_speed`) without turning towards a point of the robot's own
///   recent path, `back_distance` behind it (the trusted poses it recorded while following;
///   straight backwards when it has none), until the guide pose has moved `back_distance` or
///   `back_timeout` has passed. The robot is omnidirectional (vx, vy), so it keeps its
///   heading and the camera backs away from what it was looking at.
/// - turning: turn in place at `turn_rate` towards the route ahead (the tracker's carrot seen
///   from the guide pose), by at most `max_turn`, then hold again.
/// At most `max_attempts` recoveries per loss; after them the robot holds (as without
/// recovery) until a pose arrives. A fresh pose ends the episode at once, counted `recovered`
/// when at least one recovery ran in it.
///
/// The guide pose is what the caller trusts over a few seconds without vision: the fused
/// estimate (IMU-propagated) when the localiser has one, else `command_odometry` (dead
/// reckoning on the commanded velocity from the last trusted pose). Motion in backing and
/// turning is measured on it. A guide the caller no longer trusts (image_loop_config::
/// max_guide_sigma: the fused pose's own horizontal sigma past a bound) is passed as
/// `have_guide == false`: the robot then only holds.
///
/// Everything is fixed-size: no allocation, nothing throws, deterministic.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "quadnav/control/pure_pursuit.hpp"
#include "quadnav/control/route.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav::control {

/// The body pose after walking `dt` under the constant body twist `u` from `p`: the exact
/// SE(2) exponential (an arc). No allocation.
inline pose2d integrate_twist(const pose2d& p, const body_command& u, double dt) noexcept {
  const double th = u.yaw_rate * dt;
  double a = 1.0, b = 0.5 * th;  // sin(th)/th and (1 - cos th)/th, to second order
  if (std::fabs(th) > 1e-9) {
    a = std::sin(th) / th;
    b = (1.0 - std::cos(th)) / th;
  }
  const double lx = (a * u.vx - b * u.vy) * dt;
  const double ly = (b * u.vx + a * u.vy) * dt;
  const double c = std::cos(p.yaw), s = std::sin(p.yaw);
  pose2d q;
  q.x = p.x + c * lx - s * ly;
  q.y = p.y + s * lx + c * ly;
  q.yaw = wrap_angle(p.yaw + th);
  return q;
}

/// Dead reckoning on the commanded velocity: the last trusted pose (at its own time, e.g. a
/// visual pose's exposure time) moved by the commands issued since. Commands are recorded as
/// piecewise constant from their tick time; the ring keeps the newest `Capacity` of them, and
/// a command that drops out is first folded into the anchor. No allocation.
template <std::size_t Capacity = 64>
class command_odometry {
 public:
  static_assert(Capacity >= 2, "command_odometry needs room for two commands");

  /// Forgets the anchor and the commands.
  void reset() noexcept {
    size_ = head_ = 0;
    have_ = false;
  }
  bool has_anchor() const noexcept { return have_; }

  /// Records the command applied from time `t` on (times must increase; an older or equal
  /// one replaces the newest entry's command when equal and is otherwise ignored).
  void push_command(double t, const body_command& u) noexcept {
    if (!std::isfinite(t)) return;
    if (size_ > 0) {
      entry& last = item(size_ - 1);
      if (t == last.t) {
        last.u = u;
        return;
      }
      if (t < last.t) return;
    }
    if (size_ == Capacity) {
      // Fold the oldest command into the anchor before it drops out of the ring.
      const entry& e = item(0);
      const double a = std::fmax(e.t, anchor_t_);
      const double b = item(1).t;
      if (have_ && b > a) {
        anchor_ = integrate_twist(anchor_, e.u, b - a);
        anchor_t_ = b;
      }
      head_ = (head_ + 1) % Capacity;
      --size_;
    }
    items_[(head_ + size_) % Capacity] = entry{t, u};
    ++size_;
  }

  /// Sets the trusted pose `p` at time `t` (non-finite input is ignored).
  void anchor(double t, const pose2d& p) noexcept {
    if (!std::isfinite(t) || !is_finite(p)) return;
    anchor_t_ = t;
    anchor_ = p;
    have_ = true;
  }

  /// The anchor moved by the recorded commands over [anchor time, t]; false without an anchor.
  bool pose_at(double t, pose2d& out) const noexcept {
    if (!have_) return false;
    pose2d p = anchor_;
    for (std::size_t i = 0; i < size_; ++i) {
      const entry& e = item(i);
      const double t1 = i + 1 < size_ ? item(i + 1).t : t;
      const double a = std::fmax(e.t, anchor_t_);
      const double b = std::fmin(t1, t);
      if (b > a) p = integrate_twist(p, e.u, b - a);
    }
    out = p;
    return true;
  }

 private:
  struct entry {
    double t = 0.0;
    body_command u{};
  };
  entry& item(std::size_t i) noexcept { return items_[(head_ + i) % Capacity]; }
  const entry& item(std::size_t i) const noexcept { return items_[(head_ + i) % Capacity]; }
  entry items_[Capacity];
  std::size_t head_ = 0, size_ = 0;
  double anchor_t_ = 0.0;
  pose2d anchor_{};
  bool have_ = false;
};

/// States of the recovery behaviour.
enum class recovery_state : std::uint8_t { following, holding, backing, turning };

constexpr const char* to_string(recovery_state s) noexcept {
  return s == recovery_state::following ? "following"
         : s == recovery_state::holding ? "holding"
         : s == recovery_state::backing ? "backing"
                                        : "turning";
}

/// Settings of `recovery_controller`. Defaults: a Go1 in the patrol hall (corridor 1.2 m).
struct recovery_params {
  bool enabled = true;           ///< false: hold only (the behaviour before recovery existed)
  double hold_seconds = 0.5;     ///< stand this long stale before a recovery (s, >= 0)
  double back_speed = 0.15;      ///< m/s (> 0): slow, the camera sees the scene move
  double back_distance = 0.35;   ///< m (> 0) per attempt, along the recorded path
  double turn_rate = 0.35;       ///< rad/s (> 0): under the night blur limit (0.44 rad/s)
  double max_turn = 0.8;         ///< rad (>= 0): the most one attempt turns
  std::size_t max_attempts = 3;  ///< recoveries per loss
  /// Spacing of the recorded path points (m, > 0); the path keeps the newest 32 of them.
  double path_spacing = 0.05;
  /// Timeouts of backing and turning: this factor times the nominal duration (>= 1).
  double timeout_factor = 2.0;

  status validate() const noexcept {
    if (!(hold_seconds >= 0.0) || !std::isfinite(hold_seconds) || !(back_speed > 0.0) ||
        !std::isfinite(back_speed) || !(back_distance > 0.0) || !std::isfinite(back_distance) ||
        !(turn_rate > 0.0) || !std::isfinite(turn_rate) || !(max_turn >= 0.0) ||
        !(max_turn <= k_pi) || !(path_spacing > 0.0) || !std::isfinite(path_spacing) ||
        !(timeout_factor >= 1.0) || !std::isfinite(timeout_factor))
      return status(errc::invalid_argument, "recovery_params: a value is out of range");
    return status::success();
  }
};

/// What the behaviour did over a run.
struct recovery_stats {
  std::size_t losses = 0;        ///< episodes of a stale pose (following -> holding)
  std::size_t recoveries = 0;    ///< backing + turning attempts started
  std::size_t recovered = 0;     ///< episodes ended by a fresh pose after at least one attempt
  double lost_seconds = 0.0;     ///< time outside `following` (s)
  double backed_distance = 0.0;  ///< guide-pose distance walked while backing (m)
  double turned_angle = 0.0;     ///< guide-pose yaw turned while turning (rad)
};

/// The state machine of the file comment. Call `step` once per control tick.
class recovery_controller {
 public:
  static constexpr std::size_t k_path = 32;  ///< recorded path points

  recovery_controller() noexcept = default;
  /// Fails (`invalid_argument`, state unchanged) on bad settings.
  status set_params(const recovery_params& p) noexcept {
    QUADNAV_TRY(p.validate());
    p_ = p;
    return status::success();
  }
  const recovery_params& params() const noexcept { return p_; }
  recovery_state state() const noexcept { return state_; }
  const recovery_stats& stats() const noexcept { return stats_; }
  /// Back to following with no path and no statistics.
  void reset() noexcept {
    state_ = recovery_state::following;
    stats_ = recovery_stats{};
    path_size_ = path_head_ = 0;
    attempts_ = 0;
  }

  /// Records a trusted pose of the robot's path (call when a fresh pose is followed; points
  /// closer than `path_spacing` to the newest are skipped). No allocation.
  void record_path(const pose2d& p) noexcept {
    if (!is_finite(p)) return;
    if (path_size_ > 0) {
      const pose2d& last = path(path_size_ - 1);
      if (std::hypot(p.x - last.x, p.y - last.y) < p_.path_spacing) return;
    }
    if (path_size_ == k_path) {
      path_head_ = (path_head_ + 1) % k_path;
      --path_size_;
    }
    path_[(path_head_ + path_size_) % k_path] = p;
    ++path_size_;
  }
  std::size_t path_points() const noexcept { return path_size_; }

  /// One tick at time `t` (period `dt`). `stale`: the hold rule says the pose is too old;
  /// `guide`: the pose the robot trusts meanwhile (see the file comment; ignored when
  /// `have_guide` is false: then the robot only holds); `carrot_x/y`: the route point the
  /// tracker aims at (the turning target); `tracker_cmd`: the tracker's command. Returns the
  /// command to walk. No allocation.
  body_command step(double t, double dt, bool stale, bool have_guide, const pose2d& guide,
                    double carrot_x, double carrot_y, const body_command& tracker_cmd) noexcept {
    const body_command stand{};
    if (!stale) {
      if (state_ != recovery_state::following && attempts_ > 0) ++stats_.recovered;
      state_ = recovery_state::following;
      attempts_ = 0;
      return tracker_cmd;
    }
    if (state_ == recovery_state::following) {
      ++stats_.losses;
      attempts_ = 0;
      enter(recovery_state::holding, t, guide);
    }
    stats_.lost_seconds += dt;
    const bool guided = have_guide && is_finite(guide);
    switch (state_) {
      case recovery_state::holding:
        if (p_.enabled && guided && attempts_ < p_.max_attempts && t - since_ >= p_.hold_seconds) {
          ++attempts_;
          ++stats_.recoveries;
          enter(recovery_state::backing, t, guide);
          choose_back_target(guide);
          return back_command(guide);
        }
        return stand;
      case recovery_state::backing: {
        if (!guided) {
          enter(recovery_state::holding, t, guide);
          return stand;
        }
        const double moved = std::hypot(guide.x - start_.x, guide.y - start_.y);
        stats_.backed_distance += std::hypot(guide.x - last_guide_.x, guide.y - last_guide_.y);
        last_guide_ = guide;
        const double timeout = p_.timeout_factor * p_.back_distance / p_.back_speed;
        const double to_target = std::hypot(target_x_ - guide.x, target_y_ - guide.y);
        if (moved >= p_.back_distance || to_target < 0.02 || t - since_ >= timeout) {
          enter(recovery_state::turning, t, guide);
          const double want = std::atan2(carrot_y - guide.y, carrot_x - guide.x);
          const double d = wrap_angle(want - guide.yaw);
          turn_goal_ = std::fmax(-p_.max_turn, std::fmin(p_.max_turn, d));
          turned_ = 0.0;
          if (!std::isfinite(turn_goal_) || std::fabs(turn_goal_) < 0.02) {
            enter(recovery_state::holding, t, guide);
            return stand;
          }
          return turn_command();
        }
        return back_command(guide);
      }
      case recovery_state::turning: {
        if (!guided) {
          enter(recovery_state::holding, t, guide);
          return stand;
        }
        const double d = wrap_angle(guide.yaw - last_guide_.yaw);
        turned_ += d;
        stats_.turned_angle += std::fabs(d);
        last_guide_ = guide;
        const double timeout = p_.timeout_factor * std::fabs(turn_goal_) / p_.turn_rate;
        if (std::fabs(turned_) >= std::fabs(turn_goal_) || t - since_ >= timeout) {
          enter(recovery_state::holding, t, guide);
          return stand;
        }
        return turn_command();
      }
      case recovery_state::following:
        break;
    }
    return stand;
  }

 private:
  const pose2d& path(std::size_t i) const noexcept { return path_[(path_head_ + i) % k_path]; }

  void enter(recovery_state s, double t, const pose2d& guide) noexcept {
    state_ = s;
    since_ = t;
    start_ = guide;
    last_guide_ = guide;
  }

  /// The recorded path point `back_distance` behind the robot (walking the path backwards
  /// from its newest point); none recorded: straight back along the heading.
  void choose_back_target(const pose2d& guide) noexcept {
    double ax = guide.x, ay = guide.y, acc = 0.0;
    bool found = false;
    for (std::size_t i = path_size_; i-- > 0;) {
      const pose2d& q = path(i);
      acc += std::hypot(q.x - ax, q.y - ay);
      ax = q.x;
      ay = q.y;
      if (acc >= p_.back_distance) {
        found = true;
        break;
      }
    }
    if (!found || std::hypot(ax - guide.x, ay - guide.y) < 0.5 * p_.back_distance) {
      ax = guide.x - p_.back_distance * std::cos(guide.yaw);
      ay = guide.y - p_.back_distance * std::sin(guide.yaw);
    }
    target_x_ = ax;
    target_y_ = ay;
  }

  body_command back_command(const pose2d& guide) const noexcept {
    const double dx = target_x_ - guide.x, dy = target_y_ - guide.y;
    const double n = std::hypot(dx, dy);
    body_command u{};
    if (!(n > 1e-6)) return u;
    // World direction to the target in the body frame, at back_speed; no yaw.
    const double c = std::cos(guide.yaw), s = std::sin(guide.yaw);
    u.vx = p_.back_speed * (c * dx + s * dy) / n;
    u.vy = p_.back_speed * (-s * dx + c * dy) / n;
    return u;
  }

  body_command turn_command() const noexcept {
    body_command u{};
    u.yaw_rate = turn_goal_ >= 0.0 ? p_.turn_rate : -p_.turn_rate;
    return u;
  }

  recovery_params p_{};
  recovery_state state_ = recovery_state::following;
  recovery_stats stats_{};
  pose2d path_[k_path] = {};
  std::size_t path_head_ = 0, path_size_ = 0;
  std::size_t attempts_ = 0;
  double since_ = 0.0;
  pose2d start_{}, last_guide_{};
  double target_x_ = 0.0, target_y_ = 0.0;
  double turn_goal_ = 0.0, turned_ = 0.0;
};

}  // namespace quadnav::control
