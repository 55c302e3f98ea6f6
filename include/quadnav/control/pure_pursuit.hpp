/// @file
/// Regulated pure pursuit for a legged robot: follows a `route` on a planar pose estimate and
/// produces body velocity commands (vx, vy, yaw_rate) inside a quadruped's velocity and
/// acceleration limits.
///
/// The geometry is pure pursuit (Coulter, CMU-RI-TR-92-01, 1992): a carrot on the route one
/// look-ahead distance L from the robot, reached along the circular arc of curvature
/// kappa = 2 y_c / L^2 (carrot (x_c, y_c) in the body frame). The regulation follows Macenski et
/// al., "Regulated Pure Pursuit for Robot Path Tracking" (Autonomous Robots 47, 2023): the
/// look-ahead grows with speed (L = v t_L, clamped), the speed drops in tight turns
/// (v <- v R / R_min when the arc radius R = 1/|kappa| < R_min) and when approaching the goal,
/// and the robot turns in place when the carrot is far off its heading. A quadruped can also
/// side-step: an optional lateral term (off by default) commands vy against the cross-track
/// error.
///
/// `pure_pursuit` is fixed-size (it holds a copy of its route), never allocates and never throws;
/// `step` costs O(segments within a few look-ahead lengths), independent of the route's length.
#pragma once

#include <cmath>
#include <cstddef>
#include <limits>

#include "quadnav/control/route.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav::control {

/// A body-frame velocity command: forward (m/s), left (m/s), yaw rate (rad/s, CCW).
struct body_command {
  double vx = 0.0;
  double vy = 0.0;
  double yaw_rate = 0.0;
};

/// Velocity and acceleration limits of the robot. Defaults: a Unitree Go1-class trotting
/// quadruped (about 1 m/s forward, 0.5 m/s sideways, 1.5 rad/s yaw).
struct motion_limits {
  double vx_max = 1.0;        ///< forward speed (m/s)
  double vx_min = -0.3;       ///< backward speed (m/s, <= 0)
  double vy_max = 0.5;        ///< |lateral speed| (m/s)
  double yaw_rate_max = 1.5;  ///< |yaw rate| (rad/s)
  double ax_max = 1.0;        ///< |d vx / dt| (m/s^2)
  double ay_max = 1.0;        ///< |d vy / dt| (m/s^2)
  double yaw_acc_max = 4.0;   ///< |d yaw_rate / dt| (rad/s^2)
};

/// Tuning of the tracker. All lengths in m, times in s, angles in rad.
struct pure_pursuit_params {
  motion_limits limits{};
  double lookahead_time = 1.2;  ///< L = |v| * lookahead_time before clamping
  double lookahead_min = 0.35;
  double lookahead_max = 1.2;
  /// Below this arc radius the speed is scaled by R / R_min (Macenski et al. 2023, sec. 3.2).
  double regulate_min_radius = 0.9;
  /// The regulated speed never drops below this while tracking (m/s, >= 0).
  double min_speed = 0.08;
  /// Distance to the goal below which the speed is scaled down linearly (open routes and
  /// closed routes with `laps` > 0).
  double approach_distance = 0.6;
  double approach_min_speed = 0.05;
  double goal_tolerance = 0.05;  ///< stop once the remaining progress is below this
  /// Turn in place when the carrot is more than this off the heading (<= 0 disables).
  double rotate_in_place_angle = 1.2;
  /// Corners that turn by more than this (rad) are walked to and turned on the spot: the
  /// carrot stops at the vertex, the speed ramps down as for a goal, and once the robot is
  /// within `goal_tolerance` of the vertex it turns in place onto the next side. This is how a
  /// legged patrol takes the 90-degree corners of the paper's square without cutting them.
  /// 0 disables it: pure pursuit then rounds every corner (cutting it by up to about
  /// L (1 - 1/sqrt 2) for a look-ahead L).
  double corner_stop_angle = 1.0;
  /// Within this distance (m) of a stop corner the robot turns on the spot ...
  double corner_tolerance = 0.02;
  /// ... until the carrot on the next side is this close (rad) to its heading.
  double corner_align_angle = 0.08;
  /// Proportional gain (1/s) of that turn (the yaw-rate limit still applies).
  double corner_turn_gain = 3.0;
  /// Gain (1/s) of the lateral side-step against the cross-track error; 0 = no side-step.
  double lateral_gain = 0.0;
  /// Laps of a closed route before stopping at its start; 0 = patrol for ever.
  int laps = 0;
  /// Progress window searched each step behind the current progress (m); the window ahead is
  /// lookahead_max + this.
  double search_behind = 0.5;
  double max_dt = 0.5;  ///< longer steps are refused (errc::time_gap)

  /// Checks ranges; returns the first problem.
  status validate() const noexcept {
    const motion_limits& l = limits;
    const double all[] = {l.vx_max,
                          l.vx_min,
                          l.vy_max,
                          l.yaw_rate_max,
                          l.ax_max,
                          l.ay_max,
                          l.yaw_acc_max,
                          lookahead_time,
                          lookahead_min,
                          lookahead_max,
                          regulate_min_radius,
                          min_speed,
                          approach_distance,
                          approach_min_speed,
                          goal_tolerance,
                          rotate_in_place_angle,
                          corner_stop_angle,
                          corner_tolerance,
                          corner_align_angle,
                          corner_turn_gain,
                          lateral_gain,
                          search_behind,
                          max_dt};
    for (double v : all) {
      if (!std::isfinite(v)) return status(errc::not_finite, "a tracker parameter is not finite");
    }
    if (!(l.vx_max > 0.0) || l.vx_min > 0.0 || l.vy_max < 0.0 || !(l.yaw_rate_max > 0.0) ||
        !(l.ax_max > 0.0) || !(l.ay_max > 0.0) || !(l.yaw_acc_max > 0.0)) {
      return status(errc::invalid_argument, "motion limits must be positive (vx_min <= 0)");
    }
    if (!(lookahead_min > 0.0) || lookahead_max < lookahead_min || lookahead_time < 0.0) {
      return status(errc::invalid_argument, "look-ahead needs 0 < min <= max and time >= 0");
    }
    if (regulate_min_radius < 0.0 || min_speed < 0.0 || approach_distance < 0.0 ||
        approach_min_speed < 0.0 || goal_tolerance < 0.0 || lateral_gain < 0.0 ||
        corner_stop_angle < 0.0 || corner_tolerance < 0.0 || corner_align_angle < 0.0 ||
        !(corner_turn_gain > 0.0) || search_behind < 0.0 || !(max_dt > 0.0) || laps < 0) {
      return status(errc::invalid_argument, "a tracker parameter is negative");
    }
    return status::success();
  }
};

/// What the tracker saw and decided on its last successful step.
struct tracking_report {
  double progress = 0.0;                  ///< unwrapped progress (m); grows by length() per lap
  double cross_track = 0.0;               ///< signed, > 0 left of the route (m)
  double heading_error = 0.0;             ///< yaw minus route heading (rad)
  double lookahead = 0.0;                 ///< L used (m)
  double curvature = 0.0;                 ///< commanded arc curvature (1/m)
  double carrot_x = 0.0, carrot_y = 0.0;  ///< carrot in the world frame
  double speed_target = 0.0;              ///< regulated speed before the acceleration limits (m/s)
  double remaining = std::numeric_limits<double>::infinity();  ///< progress left to the goal
  /// Progress left to the next corner the robot stops at (infinity: none within reach).
  double to_corner = std::numeric_limits<double>::infinity();
  bool rotating_in_place = false;
  bool goal_reached = false;
};

/// Regulated pure-pursuit tracker (see the file comment). Usage:
///
///     pure_pursuit pp;
///     QUADNAV_TRY(pp.set_route(*square_route()));
///     body_command cmd;
///     QUADNAV_TRY(pp.step(world_T_body, 0.05, cmd));   // every control period
class pure_pursuit {
 public:
  pure_pursuit() noexcept = default;

  /// Sets the tuning (validated; on failure nothing changes). Keeps route and progress.
  status set_params(const pure_pursuit_params& p) noexcept {
    QUADNAV_TRY(p.validate());
    params_ = p;
    cos_rotate_ = std::cos(p.rotate_in_place_angle);
    return status::success();
  }
  const pure_pursuit_params& params() const noexcept { return params_; }

  /// Copies `r` and restarts tracking (the next step locates the robot on the whole route).
  /// An empty route is refused (errc::empty_input) and changes nothing.
  status set_route(const route& r) noexcept {
    if (r.empty()) return status(errc::empty_input, "the route is empty");
    route_ = r;
    reset();
    return status::success();
  }
  const route& current_route() const noexcept { return route_; }

  /// Forgets progress and the previous command (the robot is taken to be standing).
  void reset() noexcept {
    located_ = false;
    progress_ = 0.0;
    released_corner_ = -std::numeric_limits<double>::infinity();
    turning_ = false;
    last_ = body_command{};
    report_ = tracking_report{};
  }

  /// The previous command (the acceleration limits start from it).
  const body_command& last_command() const noexcept { return last_; }
  const tracking_report& report() const noexcept { return report_; }

  /// One control step: the pose estimate `world_T_body` and the time `dt` (s) since the last
  /// step give the command `out`. Fails, changing neither `out` nor the tracker, on a non-finite
  /// pose (errc::not_finite), a dt that is not in (0, max_dt] (errc::invalid_argument /
  /// errc::time_gap) or a tracker without a route (errc::not_initialized). Allocation-free.
  status step(const pose2d& world_T_body, double dt, body_command& out) noexcept {
    if (route_.empty()) return status(errc::not_initialized, "the tracker has no route");
    if (!is_finite(world_T_body)) return status(errc::not_finite, "the pose is not finite");
    if (!std::isfinite(dt) || !(dt > 0.0)) {
      return status(errc::invalid_argument, "the control period must be > 0");
    }
    if (dt > params_.max_dt) return status(errc::time_gap, "the control period is too long");

    const pure_pursuit_params& p = params_;
    const motion_limits& lim = p.limits;
    const pose2d& pose = world_T_body;

    // 1. Where are we on the route?
    double progress = progress_;
    route_projection proj;
    if (!located_) {
      proj = route_.project(pose);
      progress = proj.s;
      // On a closed loop a robot standing at the seam (the start) may project onto the end of
      // the last side; count it as at the start, not a lap ahead.
      if (route_.closed() && progress > route_.length() - p.search_behind) {
        progress -= route_.length();
      }
    } else {
      proj =
          route_.project_near(pose, progress_, p.search_behind, p.lookahead_max + p.search_behind);
      if (route_.closed()) {
        const double lap = route_.length();
        double delta = proj.s - route_.wrap_progress(progress_);
        delta -= lap * std::round(delta / lap);
        progress = progress_ + delta;
      } else {
        progress = proj.s;
      }
    }
    const double goal = goal_progress();
    const double remaining = goal - progress;

    tracking_report rep;
    rep.progress = progress;
    rep.cross_track = proj.cross_track;
    rep.heading_error = proj.heading_error;
    rep.remaining = remaining;

    // 2. Goal reached: brake to a stop.
    body_command target;
    if (remaining <= p.goal_tolerance) {
      rep.goal_reached = true;
      out = limit_acceleration(target, 0.0, dt);
      rep.speed_target = 0.0;
      commit(progress, out, rep);
      return status::success();
    }

    // 3. Adaptive look-ahead; a sharp corner ahead acts as an intermediate goal.
    double look = std::fabs(last_.vx) * p.lookahead_time;
    look = std::fmin(std::fmax(look, p.lookahead_min), p.lookahead_max);
    rep.lookahead = look;
    double released = released_corner_;
    bool turning = turning_;
    double target_goal = goal;
    if (p.corner_stop_angle > 0.0) {
      // A stop corner just behind the projection that was never turned at: the robot came in
      // off the route (inside the corner) and the closest point moved to the next side before
      // it got within corner_tolerance. It is there: turn now rather than round the corner.
      const std::size_t n_seg = route_.segment_count();
      if (route_.closed() || proj.segment > 0) {
        const route_segment& cur = route_.segment(proj.segment);
        const route_segment& before =
            route_.segment(proj.segment == 0 ? n_seg - 1 : proj.segment - 1);
        const double since = proj.s - cur.s0;
        if (std::fabs(before.turn_at_end) > p.corner_stop_angle && since < 0.3 &&
            std::fabs(progress - since - released) > 0.1 && progress - since > 0.1) {
          released = progress - since;
          turning = true;
        }
      }
      const double d_corner =
          next_sharp_corner(proj, progress, look + p.approach_distance, released);
      if (d_corner <= p.corner_tolerance) {
        released = progress + d_corner;  // at the vertex: turn onto the next side
        turning = true;
      } else if (progress + d_corner < target_goal) {
        target_goal = progress + d_corner;
        rep.to_corner = d_corner;
      }
    }
    double carrot_x = 0.0, carrot_y = 0.0, carrot_speed = 0.0;
    find_carrot(pose, proj, progress, target_goal, look, carrot_x, carrot_y, carrot_speed);
    rep.carrot_x = carrot_x;
    rep.carrot_y = carrot_y;

    // Carrot in the body frame.
    const double c = std::cos(pose.yaw);
    const double s = std::sin(pose.yaw);
    const double dx = carrot_x - pose.x;
    const double dy = carrot_y - pose.y;
    const double bx = c * dx + s * dy;
    const double by = -s * dx + c * dy;
    const double d2 = bx * bx + by * by;
    const double kappa = d2 > 1e-12 ? 2.0 * by / d2 : 0.0;
    rep.curvature = kappa;

    // 4. Regulated speed.
    double v = std::fmin(std::fmin(route_.segment(proj.segment).speed, carrot_speed), lim.vx_max);
    if (p.regulate_min_radius > 0.0 && std::fabs(kappa) * p.regulate_min_radius > 1.0) {
      v *= 1.0 / (std::fabs(kappa) * p.regulate_min_radius);  // R / R_min
    }
    v = std::fmax(v, std::fmin(p.min_speed, lim.vx_max));
    const double to_target = target_goal - progress;
    if (p.approach_distance > 0.0 && to_target < p.approach_distance) {
      v = std::fmin(v, std::fmax(v * to_target / p.approach_distance, p.approach_min_speed));
    }

    // 5. Turn on the spot at a stop corner, turn in place when the carrot is far off the
    //    heading, or follow the arc.
    if (turning) {
      const double alpha = std::atan2(by, bx);
      if (std::fabs(alpha) <= p.corner_align_angle) turning = false;
    }
    if (turning) {
      rep.rotating_in_place = true;
      const double alpha = std::atan2(by, bx);
      target.vx = 0.0;
      target.yaw_rate = p.corner_turn_gain * alpha;
      v = 0.0;
    } else if (p.rotate_in_place_angle > 0.0 && d2 > 1e-12 && bx < cos_rotate_ * std::sqrt(d2)) {
      // |angle to the carrot| > threshold  <=>  cos(angle) = bx / |b| < cos(threshold).
      rep.rotating_in_place = true;
      target.vx = 0.0;
      target.yaw_rate = by >= 0.0 ? lim.yaw_rate_max : -lim.yaw_rate_max;
      v = 0.0;
    } else {
      target.vx = v;
      target.yaw_rate = v * kappa;
      if (std::fabs(target.yaw_rate) > lim.yaw_rate_max) {  // keep the arc, slow down
        target.vx = lim.yaw_rate_max / std::fabs(kappa);
        target.yaw_rate = kappa > 0.0 ? lim.yaw_rate_max : -lim.yaw_rate_max;
      }
    }
    // Optional side-step against the cross-track error, in the body frame.
    if (p.lateral_gain > 0.0) {
      const route_segment& g = route_.segment(proj.segment);
      // World correction -gain * ct * n (n = the route's left normal) rotated into the body.
      const double wx = p.lateral_gain * proj.cross_track * g.uy;
      const double wy = -p.lateral_gain * proj.cross_track * g.ux;
      target.vy = -s * wx + c * wy;
    }
    rep.speed_target = target.vx;
    out = limit_acceleration(target, kappa, dt);
    commit(progress, out, rep);
    released_corner_ = released;
    turning_ = turning;
    return status::success();
  }

 private:
  double goal_progress() const noexcept {
    if (!route_.closed()) return route_.length();
    if (params_.laps > 0) return route_.length() * static_cast<double>(params_.laps);
    return std::numeric_limits<double>::infinity();
  }

  /// Progress from the projection to the end of the first segment ahead whose corner turns
  /// by more than corner_stop_angle, searching `reach` metres; infinity when there is none.
  /// A corner at unwrapped progress within 0.1 m of `released` (already turned) is skipped.
  double next_sharp_corner(const route_projection& proj, double progress, double reach,
                           double released) const noexcept {
    const std::size_t n = route_.segment_count();
    std::size_t i = proj.segment;
    const route_segment& first = route_.segment(i);
    double d = first.s0 + first.length - proj.s;
    for (std::size_t k = 0; k < n && d <= reach; ++k) {
      const route_segment& g = route_.segment(i);
      if (std::fabs(g.turn_at_end) > params_.corner_stop_angle &&
          std::fabs(progress + d - released) > 0.1) {
        return d;
      }
      if (i + 1 == n) {
        if (!route_.closed()) break;
        i = 0;
      } else {
        ++i;
      }
      d += route_.segment(i).length;
    }
    return std::numeric_limits<double>::infinity();
  }

  /// The carrot: the first point ahead of the projection (along the route, and not beyond the
  /// goal) that is `look` away from the robot. When the robot is `look` or more off the route,
  /// the point `look` ahead of the projection along the route is used instead, so that it
  /// merges onto the route rather than heading straight at it.
  void find_carrot(const pose2d& pose, const route_projection& proj, double progress, double goal,
                   double look, double& cx, double& cy, double& speed) const noexcept {
    const double to_goal = goal - progress;
    if (to_goal <= look) {  // the goal itself (sample wraps a closed route, clamps an open one)
      const route_sample g = route_.sample(goal);
      cx = g.x;
      cy = g.y;
      speed = g.speed;
      return;
    }
    if (proj.distance >= look) {
      const route_sample g = route_.sample(proj.s + look);
      cx = g.x;
      cy = g.y;
      speed = g.speed;
      return;
    }
    // Walk the segments from the projection; solve |a + t (b - a) - r| = look for the
    // smallest t in [0, 1] on the first segment whose end is at least `look` away.
    const std::size_t n = route_.segment_count();
    std::size_t i = proj.segment;
    double ax = proj.x, ay = proj.y;
    double walked = 0.0;
    const double walk_limit = std::fmin(to_goal, 2.0 * look + proj.distance);
    for (std::size_t k = 0; k <= n; ++k) {
      const route_segment& g = route_.segment(i);
      const double ex = g.x0 + g.ux * g.length;
      const double ey = g.y0 + g.uy * g.length;
      const double seg_len = std::sqrt((ex - ax) * (ex - ax) + (ey - ay) * (ey - ay));
      const double fx = ax - pose.x, fy = ay - pose.y;
      const double end_dist =
          std::sqrt((ex - pose.x) * (ex - pose.x) + (ey - pose.y) * (ey - pose.y));
      if (end_dist >= look && seg_len > 0.0) {
        // |f + u t|^2 = look^2 with |u| = 1, t in [0, seg_len]: t = -f.u + sqrt((f.u)^2 - |f|^2 + L^2)
        const double fu = fx * g.ux + fy * g.uy;
        const double disc = fu * fu - (fx * fx + fy * fy) + look * look;
        double t = -fu + std::sqrt(std::fmax(disc, 0.0));
        t = std::fmin(std::fmax(t, 0.0), seg_len);
        cx = ax + g.ux * t;
        cy = ay + g.uy * t;
        speed = g.speed;
        return;
      }
      walked += seg_len;
      if (walked >= walk_limit) break;
      if (i + 1 == n) {
        if (!route_.closed()) break;
        i = 0;
      } else {
        ++i;
      }
      ax = route_.segment(i).x0;
      ay = route_.segment(i).y0;
    }
    // Nothing far enough (the route ends, or folds back): the point `look` ahead.
    const route_sample g = route_.sample(proj.s + std::fmin(look, to_goal));
    cx = g.x;
    cy = g.y;
    speed = g.speed;
  }

  /// Clamps `target` to the velocity limits and moves from the last command no faster than
  /// the acceleration limits. When vx is acceleration-limited the yaw rate follows the arc
  /// (`kappa`) of the limited speed, so the path keeps its shape while speeding up.
  body_command limit_acceleration(const body_command& target, double kappa,
                                  double dt) const noexcept {
    const motion_limits& lim = params_.limits;
    body_command out;
    out.vx = step_toward(last_.vx, clampd(target.vx, lim.vx_min, lim.vx_max), lim.ax_max * dt);
    out.vy = step_toward(last_.vy, clampd(target.vy, -lim.vy_max, lim.vy_max), lim.ay_max * dt);
    double w = clampd(target.yaw_rate, -lim.yaw_rate_max, lim.yaw_rate_max);
    if (target.vx > 0.0 && out.vx < target.vx && kappa != 0.0) {
      w = clampd(out.vx * kappa, -lim.yaw_rate_max, lim.yaw_rate_max);
    }
    out.yaw_rate = step_toward(last_.yaw_rate, w, lim.yaw_acc_max * dt);
    return out;
  }
  static double clampd(double v, double lo, double hi) noexcept {
    return v < lo ? lo : (v > hi ? hi : v);
  }
  static double step_toward(double from, double to, double max_step) noexcept {
    return from + clampd(to - from, -max_step, max_step);
  }
  void commit(double progress, const body_command& out, const tracking_report& rep) noexcept {
    progress_ = progress;
    located_ = true;
    last_ = out;
    report_ = rep;
  }

  route route_{};
  pure_pursuit_params params_{};
  double cos_rotate_ = std::cos(pure_pursuit_params{}.rotate_in_place_angle);
  double progress_ = 0.0;
  double released_corner_ = -std::numeric_limits<double>::infinity();
  bool turning_ = false;
  bool located_ = false;
  body_command last_{};
  tracking_report report_{};
};

}  // namespace quadnav::control
