/// @file
/// A curvature-continuous planar path through a polyline route (open, or closed like the paper's
/// 3 x 3 m square), parametrised by arc length.
///
/// Each corner of the polyline is replaced by a symmetric turn whose heading follows the quintic
/// smoothstep S(x) = 6x^5 - 15x^4 + 10x^3 over the turn length L: theta(u) = theta_0 + D S(u/L).
/// The curvature kappa = D S'(u/L) / L and its derivative are then continuous (zero at both ends
/// of each turn, as on the straights), so the position is C3 in arc length and a body moving
/// along it with a C2 speed has continuous acceleration and jerk: the simulated IMU has no steps.
/// L = 1.875 |D| R makes the peak curvature 1/R (S' peaks at 1.875). By symmetry the turn leaves
/// and rejoins the polyline at the same distance d = D_y / sin(D) from the corner, where D_y is
/// the turn's lateral displacement.
///
/// Positions inside a turn are integrals of (cos theta, sin theta), evaluated by 2 x 8-point
/// Gauss-Legendre quadrature (error far below 1e-12 m for the turn lengths here). Construction
/// allocates the piece list; evaluation does not.
#pragma once

#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "quadnav/core/status.hpp"

namespace quadnav::sim {

/// The planar state of the path at one arc length.
struct path_point {
  Eigen::Vector2d p = Eigen::Vector2d::Zero();  ///< m
  double heading = 0.0;                         ///< rad (unwrapped: it keeps turning lap after lap)
  double curvature = 0.0;                       ///< 1/m, positive to the left
  double dcurvature = 0.0;                      ///< 1/m^2, d kappa / ds
};

class smooth_route {
 public:
  /// Builds the path. `closed`: the polyline returns from the last point to the first and the
  /// path repeats lap after lap (it starts on the first segment, just after the corner at point
  /// 0). Errors: fewer than 2 (open) or 3 (closed) points, a non-finite point, a zero-length
  /// segment, a turn sharper than 170 degrees, or segments too short for the turns at their ends
  /// (`invalid_argument`).
  static expected<smooth_route> make(const std::vector<Eigen::Vector2d>& points, bool closed,
                                     double turn_radius) {
    const std::size_t n = points.size();
    if (n < (closed ? 3u : 2u)) return status(errc::invalid_argument, "route: too few points");
    if (!(turn_radius > 0.0) || !std::isfinite(turn_radius))
      return status(errc::invalid_argument, "route: turn radius must be positive");
    for (const auto& p : points)
      if (!p.allFinite()) return status(errc::not_finite, "route: a point is not finite");
    const std::size_t nseg = closed ? n : n - 1;
    std::vector<double> seg_len(nseg), seg_dir(nseg);
    for (std::size_t i = 0; i < nseg; ++i) {
      const Eigen::Vector2d d = points[(i + 1) % n] - points[i];
      seg_len[i] = d.norm();
      if (!(seg_len[i] > 1e-9))
        return status(errc::invalid_argument, "route: a segment has zero length");
      seg_dir[i] = std::atan2(d.y(), d.x());
    }
    // turn at the start of segment i (between segment i-1 and i): angle, length, cut distance
    std::vector<double> turn(nseg, 0.0), turn_len(nseg, 0.0), cut(nseg, 0.0);
    for (std::size_t i = 0; i < nseg; ++i) {
      if (!closed && i == 0) continue;
      const double a = std::remainder(seg_dir[i] - seg_dir[(i + nseg - 1) % nseg], 2.0 * k_pi);
      if (std::abs(a) > 170.0 * k_pi / 180.0)
        return status(errc::invalid_argument, "route: a turn is sharper than 170 degrees");
      if (std::abs(a) < 1e-9) continue;
      turn[i] = a;
      turn_len[i] = 1.875 * std::abs(a) * turn_radius;
      const Eigen::Vector2d disp = turn_displacement(a, turn_len[i], turn_len[i]);
      cut[i] = disp.y() / std::sin(a);
    }
    smooth_route r;
    r.closed_ = closed;
    // pieces: straight(i) shortened by the cuts at both ends, then the turn at its end
    double heading = seg_dir[0];
    Eigen::Vector2d pos =
        points[0] + cut[0] * Eigen::Vector2d(std::cos(seg_dir[0]), std::sin(seg_dir[0]));
    double s = 0.0;
    for (std::size_t i = 0; i < nseg; ++i) {
      const std::size_t next = (i + 1) % nseg;
      const bool has_next_turn = closed || i + 1 < nseg;
      const double end_cut = has_next_turn ? cut[next] : 0.0;
      const double straight = seg_len[i] - cut[i] - end_cut;
      if (straight < -1e-9)
        return status(
            errc::invalid_argument,
            "route: a segment is too short for the turns at its ends (lower the turn radius)");
      piece st;
      st.s0 = s;
      st.length = std::max(0.0, straight);
      st.p0 = pos;
      st.heading0 = heading;
      r.pieces_.push_back(st);
      s += st.length;
      pos += st.length * Eigen::Vector2d(std::cos(heading), std::sin(heading));
      if (has_next_turn && turn[next] != 0.0) {
        piece tp;
        tp.s0 = s;
        tp.length = turn_len[next];
        tp.p0 = pos;
        tp.heading0 = heading;
        tp.turn = turn[next];
        r.pieces_.push_back(tp);
        const Eigen::Vector2d disp = turn_displacement(tp.turn, tp.length, tp.length);
        pos += rot(heading) * disp;
        heading += tp.turn;
        s += tp.length;
      }
    }
    r.length_ = s;
    r.lap_heading_change_ = heading - seg_dir[0];
    return r;
  }

  /// Length of one lap (closed) or of the whole path (open) [m].
  double length() const noexcept { return length_; }
  bool closed() const noexcept { return closed_; }

  /// The path at arc length s >= 0. Closed paths repeat (the heading keeps accumulating); open
  /// paths continue straight past their end. No allocation.
  path_point at(double s) const noexcept {
    double lap_heading = 0.0;
    Eigen::Vector2d lap_offset = Eigen::Vector2d::Zero();
    if (closed_ && length_ > 0.0 && s >= length_) {
      const double laps = std::floor(s / length_);
      s -= laps * length_;
      lap_heading = laps * lap_heading_change_;
      // a closed route ends where it starts, so positions do not shift between laps
    }
    if (s < 0.0) s = 0.0;
    // find the piece (binary search)
    std::size_t lo = 0, hi = pieces_.size();
    while (hi - lo > 1) {
      const std::size_t mid = (lo + hi) / 2;
      if (pieces_[mid].s0 <= s)
        lo = mid;
      else
        hi = mid;
    }
    const piece& pc = pieces_[lo];
    double u = s - pc.s0;
    path_point out;
    if (pc.turn == 0.0 || u >= pc.length) {
      // straight (or past the end of an open path's last turn piece: continue straight)
      double h = pc.heading0;
      Eigen::Vector2d p0 = pc.p0;
      if (pc.turn != 0.0) {
        p0 = pc.p0 + rot(pc.heading0) * turn_displacement(pc.turn, pc.length, pc.length);
        h = pc.heading0 + pc.turn;
        u -= pc.length;
      }
      out.p = p0 + u * Eigen::Vector2d(std::cos(h), std::sin(h));
      out.heading = h + lap_heading;
    } else {
      const double x = u / pc.length;
      out.p = pc.p0 + rot(pc.heading0) * turn_displacement(pc.turn, pc.length, u);
      out.heading = pc.heading0 + pc.turn * smoothstep(x) + lap_heading;
      out.curvature = pc.turn * smoothstep_d(x) / pc.length;
      out.dcurvature = pc.turn * smoothstep_dd(x) / (pc.length * pc.length);
    }
    out.p += lap_offset;
    return out;
  }

 private:
  static constexpr double k_pi = 3.14159265358979323846;
  struct piece {
    double s0 = 0.0, length = 0.0;
    Eigen::Vector2d p0 = Eigen::Vector2d::Zero();
    double heading0 = 0.0;
    double turn = 0.0;  ///< 0 for a straight
  };

  static double smoothstep(double x) noexcept { return x * x * x * (10.0 + x * (-15.0 + 6.0 * x)); }
  static double smoothstep_d(double x) noexcept { return 30.0 * x * x * (1.0 - x) * (1.0 - x); }
  static double smoothstep_dd(double x) noexcept { return 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x); }
  static Eigen::Matrix2d rot(double a) noexcept {
    Eigen::Matrix2d r;
    r << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
    return r;
  }

  /// Integral over [0, u] of (cos, sin)(turn * S(v / length)), by 2 x 8-point Gauss-Legendre.
  static Eigen::Vector2d turn_displacement(double turn, double length, double u) noexcept {
    static constexpr double x8[8] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                                     -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                                     0.7966664774136267,  0.9602898564975363};
    static constexpr double w8[8] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                                     0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                                     0.2223810344533745, 0.1012285362903763};
    Eigen::Vector2d acc = Eigen::Vector2d::Zero();
    const double half = 0.5 * u;  // two sub-intervals [0, u/2], [u/2, u]
    for (int part = 0; part < 2; ++part) {
      const double a = part * half;
      for (int i = 0; i < 8; ++i) {
        const double v = a + 0.5 * half * (x8[i] + 1.0);
        const double th = turn * smoothstep(v / length);
        acc += (0.5 * half * w8[i]) * Eigen::Vector2d(std::cos(th), std::sin(th));
      }
    }
    return acc;
  }

  std::vector<piece> pieces_;
  double length_ = 0.0;
  double lap_heading_change_ = 0.0;
  bool closed_ = false;
};

/// The paper's route: a square of side `side` [m] walked counter-clockwise from (0, 0).
inline std::vector<Eigen::Vector2d> square_route(double side = 3.0) {
  return {Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(side, 0.0), Eigen::Vector2d(side, side),
          Eigen::Vector2d(0.0, side)};
}

}  // namespace quadnav::sim
