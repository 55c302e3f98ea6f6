/// @file
/// A patrol route for path tracking: a polyline or a closed loop of at most
/// `route::k_max_points` vertices with a speed per segment, and the projection of a planar pose
/// onto it (progress along the route, signed cross-track error, heading error).
///
/// The paper's experiment walks the perimeter of a 3 x 3 m square (section 4); `square_route()`
/// builds that loop. Everything here is fixed-size: a route is a value of about 6 KiB that never
/// allocates, and every query is `noexcept` and allocation-free.
#pragma once

#include <cmath>
#include <cstddef>
#include <limits>

#include "quadnav/core/span.hpp"
#include "quadnav/core/static_vector.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav::control {

inline constexpr double k_pi = 3.14159265358979323846;

/// `a` wrapped to [-pi, pi].
inline double wrap_angle(double a) noexcept { return std::remainder(a, 2.0 * k_pi); }

/// A planar pose world_T_body: position (m) and yaw (rad, counter-clockwise from world x).
struct pose2d {
  double x = 0.0;
  double y = 0.0;
  double yaw = 0.0;
};

/// True when every field is finite.
inline bool is_finite(const pose2d& p) noexcept {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.yaw);
}

/// A vertex of a route and the speed (m/s, > 0) of the segment that starts at it.
struct route_point {
  double x = 0.0;
  double y = 0.0;
  double speed = 0.5;
};

/// One straight segment, precomputed when the route is built.
struct route_segment {
  double x0 = 0.0, y0 = 0.0;  ///< start point (m)
  double ux = 1.0, uy = 0.0;  ///< unit direction
  double length = 0.0;        ///< m, > 0
  double s0 = 0.0;            ///< progress at the start point (m)
  double speed = 0.0;         ///< m/s
  double heading = 0.0;       ///< atan2(uy, ux)
  /// Turn (rad, CCW positive) from this segment to the next at the segment's end; 0 at the
  /// end of an open route.
  double turn_at_end = 0.0;
};

/// A point of the route at a given progress.
struct route_sample {
  double x = 0.0, y = 0.0;
  double heading = 0.0;  ///< tangent direction (rad)
  double speed = 0.0;    ///< speed of the segment holding the point (m/s)
  std::size_t segment = 0;
};

/// The closest point of a route to a pose.
struct route_projection {
  double s = 0.0;              ///< progress of the closest point, in [0, length()]
  std::size_t segment = 0;     ///< segment holding it
  double x = 0.0, y = 0.0;     ///< the closest point (m)
  double distance = 0.0;       ///< Euclidean distance from the pose to it (m, >= 0)
  double cross_track = 0.0;    ///< signed distance: > 0 when the pose is left of the route (m)
  double heading_error = 0.0;  ///< pose yaw minus route heading, wrapped to [-pi, pi] (rad)
};

/// A polyline (open) or a closed loop with per-segment speeds. Build it with `route::make`.
class route {
 public:
  static constexpr std::size_t k_max_points = 128;
  /// Segments shorter than this are rejected as duplicate points.
  static constexpr double k_min_segment = 1e-6;

  /// An empty route (length 0); `make` builds a usable one.
  route() noexcept = default;

  /// Builds a route through `points` (in order). A closed route also has the segment from the
  /// last point back to the first; a last point equal to the first is dropped (the loop closes
  /// itself). Needs 2 or more distinct points (3 for a closed loop), at most `k_max_points`,
  /// finite coordinates, speeds > 0 and no zero-length segment. Allocation-free.
  static expected<route> make(span<const route_point> points, bool closed) noexcept {
    std::size_t n = points.size();
    if (n == 0) return status(errc::empty_input, "a route needs points");
    for (const route_point& p : points) {
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.speed)) {
        return status(errc::not_finite, "a route point or speed is not finite");
      }
      if (!(p.speed > 0.0)) return status(errc::invalid_argument, "route speeds must be > 0");
    }
    if (closed && n >= 2 &&
        std::hypot(points[n - 1].x - points[0].x, points[n - 1].y - points[0].y) < k_min_segment) {
      --n;  // the loop closes itself
    }
    if (n > k_max_points)
      return status(errc::capacity_exceeded, "a route holds at most 128 points");
    if (n < (closed ? 3u : 2u)) {
      return status(errc::bad_size, closed ? "a closed route needs 3 or more distinct points"
                                           : "a route needs 2 or more points");
    }
    route r;
    r.closed_ = closed;
    const std::size_t segments = closed ? n : n - 1;
    double s = 0.0;
    for (std::size_t i = 0; i < segments; ++i) {
      const route_point& a = points[i];
      const route_point& b = points[(i + 1) % n];
      route_segment seg;
      const double dx = b.x - a.x;
      const double dy = b.y - a.y;
      seg.length = std::hypot(dx, dy);
      if (!(seg.length >= k_min_segment)) {
        return status(errc::invalid_argument, "a route has two equal consecutive points");
      }
      seg.x0 = a.x;
      seg.y0 = a.y;
      seg.ux = dx / seg.length;
      seg.uy = dy / seg.length;
      seg.s0 = s;
      seg.speed = a.speed;
      seg.heading = std::atan2(dy, dx);
      s += seg.length;
      static_cast<void>(r.segments_.push_back(seg));  // cannot fail: segments <= k_max_points
    }
    for (std::size_t i = 0; i < segments; ++i) {
      if (!closed && i + 1 == segments) break;
      route_segment& g = r.segments_[i];
      g.turn_at_end = wrap_angle(r.segments_[(i + 1) % segments].heading - g.heading);
    }
    r.length_ = s;
    r.end_x_ = closed ? points[0].x : points[n - 1].x;
    r.end_y_ = closed ? points[0].y : points[n - 1].y;
    return r;
  }

  bool empty() const noexcept { return segments_.empty(); }
  bool closed() const noexcept { return closed_; }
  /// Total length (m); one lap for a closed route.
  double length() const noexcept { return length_; }
  std::size_t segment_count() const noexcept { return segments_.size(); }
  /// Segment `i` (i < segment_count()).
  const route_segment& segment(std::size_t i) const noexcept { return segments_[i]; }

  /// Progress `s` brought into [0, length()]: modulo the lap for a closed route, clamped for
  /// an open one.
  double wrap_progress(double s) const noexcept {
    if (empty()) return 0.0;
    if (closed_) {
      double w = std::fmod(s, length_);
      if (w < 0.0) w += length_;
      return w;
    }
    return s < 0.0 ? 0.0 : (s > length_ ? length_ : s);
  }

  /// The index of the segment that holds progress `s` (wrapped first). O(log n).
  std::size_t segment_at(double s) const noexcept {
    if (empty()) return 0;
    const double w = wrap_progress(s);
    std::size_t lo = 0;
    std::size_t hi = segments_.size() - 1;
    while (lo < hi) {  // last segment whose s0 <= w
      const std::size_t mid = (lo + hi + 1) / 2;
      if (segments_[mid].s0 <= w)
        lo = mid;
      else
        hi = mid - 1;
    }
    return lo;
  }

  /// The point at progress `s` (wrapped first). Precondition: !empty().
  route_sample sample(double s) const noexcept {
    QUADNAV_ASSERT(!empty(), "sample on an empty route");
    const double w = wrap_progress(s);
    const std::size_t i = segment_at(w);
    const route_segment& g = segments_[i];
    double t = w - g.s0;
    if (t > g.length) t = g.length;
    route_sample out;
    out.x = g.x0 + g.ux * t;
    out.y = g.y0 + g.uy * t;
    out.heading = g.heading;
    out.speed = g.speed;
    out.segment = i;
    return out;
  }

  /// The closest point of the whole route to `p` (scans every segment; O(n)). The first
  /// segment wins a tie. Precondition: !empty() and a finite pose.
  route_projection project(const pose2d& p) const noexcept {
    QUADNAV_ASSERT(!empty(), "project on an empty route");
    route_projection best;
    best.distance = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < segments_.size(); ++i) consider(i, p, best);
    finish(p, best);
    return best;
  }

  /// The closest point among the segments that overlap the progress window
  /// [s_hint - behind, s_hint + ahead] (wrapping on a closed route); O(segments in the window).
  /// Used by the tracker to follow its progress without jumping to a distant part of the route
  /// that happens to pass nearby. Preconditions: !empty(), a finite pose, behind, ahead >= 0.
  route_projection project_near(const pose2d& p, double s_hint, double behind,
                                double ahead) const noexcept {
    QUADNAV_ASSERT(!empty(), "project_near on an empty route");
    const std::size_t n = segments_.size();
    if (ahead + behind >= length_) return project(p);
    route_projection best;
    best.distance = std::numeric_limits<double>::infinity();
    const double from = closed_ ? s_hint - behind : std::fmax(0.0, s_hint - behind);
    std::size_t i = segment_at(from);
    // Progress covered from `from` to the end of segment i, walking forward.
    double covered = segments_[i].s0 + segments_[i].length - wrap_progress(from);
    const double span_len = behind + ahead;
    for (std::size_t k = 0; k < n; ++k) {
      consider(i, p, best);
      if (covered >= span_len) break;
      if (i + 1 == n) {
        if (!closed_) break;
        i = 0;
      } else {
        ++i;
      }
      covered += segments_[i].length;
    }
    finish(p, best);
    return best;
  }

  /// Unsigned distance from (x, y) to the route (O(n)); for evaluation, not the control loop.
  double distance_to(double x, double y) const noexcept {
    if (empty()) return std::numeric_limits<double>::infinity();
    pose2d p;
    p.x = x;
    p.y = y;
    return project(p).distance;
  }

  /// The end point (the first point for a closed route).
  double end_x() const noexcept { return end_x_; }
  double end_y() const noexcept { return end_y_; }

 private:
  void consider(std::size_t i, const pose2d& p, route_projection& best) const noexcept {
    const route_segment& g = segments_[i];
    double t = (p.x - g.x0) * g.ux + (p.y - g.y0) * g.uy;
    t = t < 0.0 ? 0.0 : (t > g.length ? g.length : t);
    const double cx = g.x0 + g.ux * t;
    const double cy = g.y0 + g.uy * t;
    const double ex = p.x - cx, ey = p.y - cy;
    const double d = std::sqrt(ex * ex + ey * ey);  // not hypot: no overflow risk here, 3x faster
    if (d < best.distance) {
      best.distance = d;
      best.segment = i;
      best.s = g.s0 + t;
      best.x = cx;
      best.y = cy;
    }
  }
  void finish(const pose2d& p, route_projection& best) const noexcept {
    const route_segment& g = segments_[best.segment];
    // Sign from the side of the segment's line (left is positive), magnitude the true
    // distance (at a vertex the closest point is the vertex itself).
    const double side = g.ux * (p.y - g.y0) - g.uy * (p.x - g.x0);
    best.cross_track = side >= 0.0 ? best.distance : -best.distance;
    best.heading_error = wrap_angle(p.yaw - g.heading);
    if (closed_ && best.s >= length_) best.s -= length_;
  }

  static_vector<route_segment, k_max_points> segments_;
  double length_ = 0.0;
  double end_x_ = 0.0, end_y_ = 0.0;
  bool closed_ = false;
};

/// The paper's patrol: the perimeter of a `side` x `side` square (3 m in section 4) walked
/// counter-clockwise from (x0, y0), first along +x, at `speed` m/s. A closed route.
inline expected<route> square_route(double side = 3.0, double speed = 0.5, double x0 = 0.0,
                                    double y0 = 0.0) noexcept {
  if (!std::isfinite(side) || !(side > 0.0)) {
    return status(errc::invalid_argument, "the square's side must be > 0");
  }
  const route_point pts[4] = {{x0, y0, speed},
                              {x0 + side, y0, speed},
                              {x0 + side, y0 + side, speed},
                              {x0, y0 + side, speed}};
  return route::make(span<const route_point>(pts, 4), true);
}

/// Routes known by name, for tools: "square3m" (the paper's 3 x 3 m loop at 0.5 m/s).
inline expected<route> named_route(const char* name, double speed = 0.5) noexcept {
  if (name == nullptr) return status(errc::null_pointer, "no route name");
  const char* want = "square3m";
  std::size_t i = 0;
  while (want[i] != '\0' && name[i] == want[i]) ++i;
  if (want[i] == '\0' && name[i] == '\0') return square_route(3.0, speed);
  return status(errc::invalid_argument, "unknown route name (known: square3m)");
}

}  // namespace quadnav::control
