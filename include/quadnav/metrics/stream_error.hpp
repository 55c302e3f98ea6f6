/// @file
/// Scoring a pose or position stream against a ground truth sampled at the same times: pose
/// interpolation on a trajectory, and the aligned RMSE and jitter of a position stream.
///
/// - `interpolate`: the pose at a time t between two samples of a trajectory, position linear
///   and rotation by slerp (shortest arc); exact at the samples.
/// - `aligned_error`: the estimate is aligned to the truth by an SE(3) Umeyama fit (`align`,
///   `alignment_method::se3`); with e_i = R est_i + t - truth_i the aligned error,
///   rmse = sqrt(1/n sum |e_i|^2) and
///   jitter = sqrt(1/m sum |e_i - 2 e_{i-1} + e_{i-2}|^2) over the m triples of consecutive
///   samples whose two spacings t_i - t_{i-1} and t_{i-1} - t_{i-2} are each at most `max_step`
///   (a triple that spans a dark stretch is not a second difference of the error and is left
///   out). The second difference removes any error that is constant or linear in time over three
///   samples (offset, slow drift), so jitter measures the frame-to-frame scatter a controller
///   would feel; rmse measures the total error after the rigid fit.
///
/// These functions allocate nothing beyond their result (`aligned_error` keeps no copy of the
/// input); they are evaluation code, not a per-frame path.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/status.hpp"
#include "quadnav/metrics/alignment.hpp"
#include "quadnav/metrics/trajectory_io.hpp"

namespace quadnav::metrics {

/// The pose at time `t` by linear interpolation of position and slerp of rotation between the
/// bracketing samples of `traj` (sorted by time). At a sample's time that sample is returned
/// unchanged (quaternion normalised). The result's `t` is `t`.
/// Errors: an empty trajectory (`empty_input`); a non-finite `t` (`not_finite`); a `max_gap`
/// that is not finite or not positive (`invalid_argument`); `t` before the first or after the
/// last sample (`invalid_argument`, the message says "outside"); bracketing samples more than
/// `max_gap` apart (`time_gap`).
inline expected<stamped_pose> interpolate(const trajectory& traj, double t, double max_gap = 0.1) {
  if (traj.poses.empty()) {
    return status(errc::empty_input, "interpolate: the trajectory holds no poses");
  }
  if (!std::isfinite(t)) return status(errc::not_finite, "interpolate: the time is not finite");
  if (!std::isfinite(max_gap) || !(max_gap > 0.0)) {
    return status(errc::invalid_argument, "interpolate: max_gap must be finite and > 0");
  }
  const std::vector<stamped_pose>& v = traj.poses;
  if (t < v.front().t || t > v.back().t) {
    return status(errc::invalid_argument,
                  "interpolate: the time is outside the trajectory's time span");
  }
  // First sample strictly after t; the bracket is [it - 1, it].
  const auto it = std::upper_bound(v.begin(), v.end(), t,
                                   [](double x, const stamped_pose& s) { return x < s.t; });
  stamped_pose out;
  out.t = t;
  if (it == v.end()) {  // t == last sample's time
    out.p = v.back().p;
    out.q = v.back().q.normalized();
    return out;
  }
  const stamped_pose& b = *it;
  const stamped_pose& a = *(it - 1);
  const double span = b.t - a.t;
  if (span > max_gap) {
    return status(errc::time_gap,
                  "interpolate: the samples around the time are more than max_gap apart");
  }
  const double f = span > 0.0 ? (t - a.t) / span : 0.0;
  if (f == 0.0) {
    out.p = a.p;
    out.q = a.q.normalized();
    return out;
  }
  out.p = a.p + f * (b.p - a.p);
  out.q = a.q.normalized().slerp(f, b.q.normalized()).normalized();
  return out;
}

/// The jitter of an error series (see the file comment): the RMS norm of e_i - 2 e_{i-1} + e_{i-2}
/// over the triples whose two spacings are each at most `max_step` [s].
struct jitter_figures {
  double jitter = 0;      ///< m (0 when no triple qualifies)
  std::size_t terms = 0;  ///< triples that met the spacing rule
};

/// The jitter of the errors `error_at(i)` (an Eigen 3-vector for i in [0, t.size())) at the
/// sorted times `t`. The one definition every quadnav figure of jitter uses. No allocation.
template <class ErrorAt>
jitter_figures error_jitter(const std::vector<double>& t, const ErrorAt& error_at,
                            double max_step) {
  jitter_figures out;
  double jsse = 0.0;
  Eigen::Vector3d e1 = Eigen::Vector3d::Zero(), e2 = Eigen::Vector3d::Zero();  // e[i-1], e[i-2]
  for (std::size_t i = 0; i < t.size(); ++i) {
    const Eigen::Vector3d e = error_at(i);
    if (i >= 2 && t[i] - t[i - 1] <= max_step && t[i - 1] - t[i - 2] <= max_step) {
      jsse += (e - 2.0 * e1 + e2).squaredNorm();
      ++out.terms;
    }
    e2 = e1;
    e1 = e;
  }
  out.jitter = out.terms > 0 ? std::sqrt(jsse / static_cast<double>(out.terms)) : 0.0;
  return out;
}

/// The same over a stored error series `errors`; lengths that differ give no terms.
inline jitter_figures error_jitter(const std::vector<double>& t,
                                   const std::vector<Eigen::Vector3d>& errors, double max_step) {
  if (errors.size() != t.size()) return jitter_figures{};
  return error_jitter(
      t, [&](std::size_t i) -> Eigen::Vector3d { return errors[i]; }, max_step);
}

/// The figures of one scored stream (`aligned_error`).
struct stream_figures {
  std::size_t samples = 0;       ///< pairs scored
  double rmse = 0;               ///< m, RMS norm of the aligned position error
  double jitter = 0;             ///< m, RMS norm of its second difference (0 when no terms)
  std::size_t jitter_terms = 0;  ///< triples that met the spacing rule
  similarity alignment{};        ///< the SE(3) fit applied to the estimate (s = 1)
  double max_error = 0;          ///< m, largest aligned error norm
};

/// Aligned RMSE and jitter of the positions `est` against `truth`, both at times `t` (sorted,
/// non-decreasing, same length). See the file comment for the definitions; `max_step` (s) is
/// the largest spacing a jitter triple may have (consecutive 20-Hz poses: 0.075).
/// Errors: lengths that differ or fewer than 3 samples (`bad_size`); a non-finite time or
/// coordinate (`not_finite`); times that decrease (`out_of_order`); a `max_step` that is not
/// finite and > 0 (`invalid_argument`); a failed alignment (its status).
inline expected<stream_figures> aligned_error(const std::vector<double>& t,
                                              const std::vector<Eigen::Vector3d>& est,
                                              const std::vector<Eigen::Vector3d>& truth,
                                              double max_step = 0.075) {
  if (t.size() != est.size() || t.size() != truth.size()) {
    return status(errc::bad_size, "aligned_error: t, est and truth differ in length");
  }
  if (t.size() < 3) return status(errc::bad_size, "aligned_error: fewer than 3 samples");
  if (!std::isfinite(max_step) || !(max_step > 0.0)) {
    return status(errc::invalid_argument, "aligned_error: max_step must be finite and > 0");
  }
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i]) || !est[i].allFinite() || !truth[i].allFinite()) {
      return status(errc::not_finite, "aligned_error: a time or a position is not finite");
    }
    if (i > 0 && t[i] < t[i - 1]) {
      return status(errc::out_of_order, "aligned_error: the times decrease");
    }
  }
  static const std::vector<Eigen::Quaterniond> k_no_rotations;
  expected<similarity> fit =
      align(est, truth, k_no_rotations, k_no_rotations, alignment_method::se3);
  if (!fit) return fit.error();

  stream_figures out;
  out.samples = t.size();
  out.alignment = *fit;
  const similarity& a = out.alignment;
  const auto error_at = [&](std::size_t i) -> Eigen::Vector3d {
    return a.apply(est[i]) - truth[i];
  };
  double sse = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double n2 = error_at(i).squaredNorm();
    sse += n2;
    out.max_error = std::max(out.max_error, std::sqrt(n2));
  }
  out.rmse = std::sqrt(sse / static_cast<double>(t.size()));
  const jitter_figures j = error_jitter(t, error_at, max_step);
  out.jitter = j.jitter;
  out.jitter_terms = j.terms;
  return out;
}

}  // namespace quadnav::metrics
