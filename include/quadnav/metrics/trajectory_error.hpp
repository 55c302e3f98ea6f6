/// @file
/// Absolute and relative trajectory error (ATE, RPE) with the statistics evo and
/// rpg_trajectory_evaluation report.
///
/// ATE (Sturm et al., IROS 2012; Zhang and Scaramuzza, IROS 2018): associate, align the estimate
/// (alignment.hpp), then per pair the translation error |p_gt - p_est'| [m] and the rotation
/// error angle(R_est' R_gt^T) [deg].
/// RPE (evo's definition): for index pairs (i, j) chosen by a delta in frames, metres travelled
/// or seconds, E = (G_i^-1 G_j)^-1 (P_i^-1 P_j); the error is |trans(E)| [m] and angle(E) [deg].
/// As in evo (`metrics.RPE`, `filters.filter_pairs_by_path`), the metres travelled are measured
/// along the (aligned) ESTIMATE unless `rpe_options::pairs_from` says `reference` (evo's
/// `pairs_from_reference`, rpg_trajectory_evaluation's rule).
/// Statistics: rmse = sqrt(sse / n), mean, median (the mean of the two middle values for even
/// n, as numpy), population std (numpy's default, ddof = 0), min, max, sse = sum of squares.
///
/// These functions allocate their results; they run once per evaluation.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/status.hpp"
#include "quadnav/metrics/alignment.hpp"
#include "quadnav/metrics/association.hpp"
#include "quadnav/metrics/trajectory_io.hpp"

namespace quadnav::metrics {

/// The summary of a list of errors.
struct error_statistics {
  std::size_t n = 0;
  double rmse = 0.0, mean = 0.0, median = 0.0, std = 0.0, min = 0.0, max = 0.0, sse = 0.0;
};

/// Statistics of `values` (all zero when empty). Allocates a copy for the median.
inline error_statistics compute_statistics(const std::vector<double>& values) {
  error_statistics s;
  s.n = values.size();
  if (values.empty()) return s;
  const double n = static_cast<double>(values.size());
  double sum = 0.0, sse = 0.0;
  s.min = values.front();
  s.max = values.front();
  for (double v : values) {
    sum += v;
    sse += v * v;
    s.min = std::min(s.min, v);
    s.max = std::max(s.max, v);
  }
  s.mean = sum / n;
  s.sse = sse;
  s.rmse = std::sqrt(sse / n);
  double var = 0.0;
  for (double v : values) var += (v - s.mean) * (v - s.mean);
  s.std = std::sqrt(var / n);
  std::vector<double> sorted(values);
  std::sort(sorted.begin(), sorted.end());
  const std::size_t h = sorted.size() / 2;
  s.median = sorted.size() % 2 == 1 ? sorted[h] : 0.5 * (sorted[h - 1] + sorted[h]);
  return s;
}

/// The rotation angle of R in degrees (via the quaternion: accurate for small angles too).
inline double rotation_angle_deg(const Eigen::Matrix3d& r) noexcept {
  const Eigen::Quaterniond q(r);
  const double v = q.vec().norm();
  return 2.0 * std::atan2(v, std::abs(q.w())) * (180.0 / detail::k_pi);
}

/// The length of the polyline through a trajectory's positions [m] (rpg's and evo's "path
/// length" of a whole file).
inline double path_length(const trajectory& traj) noexcept {
  double len = 0.0;
  for (std::size_t i = 1; i < traj.poses.size(); ++i)
    len += (traj.poses[i].p - traj.poses[i - 1].p).norm();
  return len;
}

/// Matched, aligned data of an evaluation (for plots and further analysis).
struct matched_trajectories {
  matches pairs;
  std::vector<double> t;               ///< ground-truth time of each pair
  std::vector<Eigen::Vector3d> est_p;  ///< estimate after alignment
  std::vector<Eigen::Quaterniond> est_q;
  std::vector<Eigen::Vector3d> gt_p;
  std::vector<Eigen::Quaterniond> gt_q;
};

struct ate_options {
  association_options association{};
  alignment_method alignment = alignment_method::se3;
  long align_frames = -1;  ///< use only the first N pairs for the alignment when > 0
};

struct ate_result {
  similarity transform;           ///< est -> gt alignment applied
  error_statistics translation;   ///< m
  error_statistics rotation_deg;  ///< deg
  std::vector<double> translation_errors;
  std::vector<double> rotation_errors_deg;
  double gt_path_length = 0.0;  ///< m, along the matched ground-truth positions
  matched_trajectories data;
};

/// Associates, aligns and measures (see the file comment). Errors come from association or
/// alignment (empty input, no pairs, too few pairs for the alignment).
inline expected<ate_result> compute_ate(const trajectory& est, const trajectory& gt,
                                        const ate_options& options = {}) {
  auto m = associate(est, gt, options.association);
  if (!m) return m.error();
  ate_result r;
  matched_trajectories& d = r.data;
  d.pairs = std::move(*m);
  const std::size_t n = d.pairs.size();
  d.t.resize(n);
  d.est_p.resize(n);
  d.est_q.resize(n);
  d.gt_p.resize(n);
  d.gt_q.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const auto& e = est.poses[d.pairs.est[k]];
    const auto& g = gt.poses[d.pairs.gt[k]];
    d.t[k] = g.t;
    d.est_p[k] = e.p;
    d.est_q[k] = e.q;
    d.gt_p[k] = g.p;
    d.gt_q[k] = g.q;
  }
  auto tf = align(d.est_p, d.gt_p, d.est_q, d.gt_q, options.alignment, options.align_frames);
  if (!tf) return tf.error();
  r.transform = *tf;
  r.translation_errors.resize(n);
  r.rotation_errors_deg.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    d.est_p[k] = r.transform.apply(d.est_p[k]);
    d.est_q[k] = r.transform.apply(d.est_q[k]);
    r.translation_errors[k] = (d.gt_p[k] - d.est_p[k]).norm();
    const Eigen::Matrix3d e_r =
        d.est_q[k].toRotationMatrix() * d.gt_q[k].toRotationMatrix().transpose();
    r.rotation_errors_deg[k] = rotation_angle_deg(e_r);
    if (k > 0) r.gt_path_length += (d.gt_p[k] - d.gt_p[k - 1]).norm();
  }
  r.translation = compute_statistics(r.translation_errors);
  r.rotation_deg = compute_statistics(r.rotation_errors_deg);
  return r;
}

/// How the RPE's delta is measured.
enum class delta_unit : std::uint8_t { frames, meters, seconds };

/// Which trajectory the RPE's metre deltas are measured on: the aligned estimate (evo's default)
/// or the ground truth (evo's `--pairs_from_reference`, rpg_trajectory_evaluation).
enum class rpe_pair_source : std::uint8_t { estimate, reference };

struct rpe_options {
  association_options association{};
  alignment_method alignment = alignment_method::none;  ///< applied before (matters for sim3)
  double delta = 1.0;
  delta_unit unit = delta_unit::frames;
  bool all_pairs = false;  ///< every start index (overlapping) instead of consecutive segments
  /// metres mode with all_pairs: a pair is kept when |path - delta| <= rel_delta_tol * delta
  /// (evo's `rel_delta_tol`, default 0.1)
  double rel_delta_tol = 0.1;
  rpe_pair_source pairs_from = rpe_pair_source::estimate;  ///< metres: path of which trajectory
};

struct rpe_result {
  error_statistics translation;                                  ///< m
  error_statistics rotation_deg;                                 ///< deg
  std::vector<std::pair<std::size_t, std::size_t>> index_pairs;  ///< into the matched lists
  std::vector<double> translation_errors;
  std::vector<double> rotation_errors_deg;
};

namespace detail {

/// evo's `filter_pairs_by_index`, `filter_pairs_by_path` (on the positions `path_p`: the aligned
/// estimate or the ground truth, see rpe_pair_source), plus the same rule on time `t`.
inline std::vector<std::pair<std::size_t, std::size_t>> rpe_pairs(
    const std::vector<Eigen::Vector3d>& path_p, const std::vector<double>& t,
    const rpe_options& o) {
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  const std::size_t n = path_p.size();
  if (n < 2) return pairs;
  if (o.unit == delta_unit::frames) {
    const auto step = static_cast<std::size_t>(std::max(1.0, std::round(o.delta)));
    if (o.all_pairs) {
      for (std::size_t i = 0; i + step < n; ++i) pairs.emplace_back(i, i + step);
    } else {
      for (std::size_t i = 0; i + step < n; i += step) pairs.emplace_back(i, i + step);
    }
    return pairs;
  }
  // accumulated distance along the reference (metres) or time (seconds)
  std::vector<double> acc(n, 0.0);
  for (std::size_t i = 1; i < n; ++i) {
    acc[i] = o.unit == delta_unit::meters ? acc[i - 1] + (path_p[i] - path_p[i - 1]).norm()
                                          : t[i] - t[0];
  }
  if (o.all_pairs) {
    for (std::size_t i = 0; i + 1 < n; ++i) {
      // the later index whose distance from i is nearest delta (first on a tie)
      std::size_t best = i + 1;
      double best_err = std::abs((acc[i + 1] - acc[i]) - o.delta);
      for (std::size_t j = i + 2; j < n; ++j) {
        const double err = std::abs((acc[j] - acc[i]) - o.delta);
        if (err < best_err) {
          best_err = err;
          best = j;
        }
        if (acc[j] - acc[i] > o.delta && err > best_err) break;  // monotone from here on
      }
      const double tol = o.unit == delta_unit::meters
                             ? o.rel_delta_tol * o.delta
                             : 0.5 * (t[n - 1] - t[0]) / static_cast<double>(n - 1);
      if (best_err > tol) continue;
      pairs.emplace_back(i, best);
    }
    return pairs;
  }
  // consecutive segments: an index each time the accumulated amount since the last reaches delta
  // (evo's path rule; time segments start at the first pose and compare elapsed time, with a
  // relative slack of 1e-9 so that 20 Hz stamps reach a 2 s delta on the 40th frame)
  std::vector<std::size_t> ids;
  if (o.unit == delta_unit::seconds) {
    ids.push_back(0);
    for (std::size_t i = 1; i < n; ++i)
      if (t[i] - t[ids.back()] >= o.delta * (1.0 - 1e-9)) ids.push_back(i);
  } else {
    // evo sums the step lengths themselves (not differences of the running total), and resets
    // the sum to zero at each chosen index
    double since = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      if (i > 0) since += (path_p[i] - path_p[i - 1]).norm();
      if (since >= o.delta) {
        ids.push_back(i);
        since = 0.0;
      }
    }
  }
  for (std::size_t k = 1; k < ids.size(); ++k) pairs.emplace_back(ids[k - 1], ids[k]);
  return pairs;
}

}  // namespace detail

/// Relative pose error (see the file comment). Errors: association or alignment failures,
/// a delta or rel_delta_tol that is not positive / finite (`invalid_argument`), no pair for this
/// delta (`empty_input`).
inline expected<rpe_result> compute_rpe(const trajectory& est, const trajectory& gt,
                                        const rpe_options& options) {
  if (!(options.delta > 0.0) || !std::isfinite(options.delta)) {
    return status(errc::invalid_argument, "rpe: delta must be positive");
  }
  if (!(options.rel_delta_tol >= 0.0) || !std::isfinite(options.rel_delta_tol)) {
    return status(errc::invalid_argument, "rpe: rel_delta_tol must be >= 0 and finite");
  }
  ate_options ao;
  ao.association = options.association;
  ao.alignment = options.alignment;
  auto a = compute_ate(est, gt, ao);
  if (!a) return a.error();
  const matched_trajectories& d = a->data;
  rpe_result r;
  r.index_pairs = detail::rpe_pairs(
      options.pairs_from == rpe_pair_source::reference ? d.gt_p : d.est_p, d.t, options);
  if (r.index_pairs.empty()) return status(errc::empty_input, "rpe: no pose pair for this delta");
  r.translation_errors.reserve(r.index_pairs.size());
  r.rotation_errors_deg.reserve(r.index_pairs.size());
  for (const auto& [i, j] : r.index_pairs) {
    const Eigen::Matrix3d gi = d.gt_q[i].toRotationMatrix(), gj = d.gt_q[j].toRotationMatrix();
    const Eigen::Matrix3d ei = d.est_q[i].toRotationMatrix(), ej = d.est_q[j].toRotationMatrix();
    // relative motions G_i^-1 G_j and P_i^-1 P_j
    const Eigen::Matrix3d rg = gi.transpose() * gj;
    const Eigen::Vector3d tg = gi.transpose() * (d.gt_p[j] - d.gt_p[i]);
    const Eigen::Matrix3d re = ei.transpose() * ej;
    const Eigen::Vector3d te = ei.transpose() * (d.est_p[j] - d.est_p[i]);
    // E = (rel_g)^-1 rel_e
    const Eigen::Matrix3d r_err = rg.transpose() * re;
    const Eigen::Vector3d t_err = rg.transpose() * (te - tg);
    r.translation_errors.push_back(t_err.norm());
    r.rotation_errors_deg.push_back(rotation_angle_deg(r_err));
  }
  r.translation = compute_statistics(r.translation_errors);
  r.rotation_deg = compute_statistics(r.rotation_errors_deg);
  return r;
}

}  // namespace quadnav::metrics
