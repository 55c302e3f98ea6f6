/// @file
/// Timestamp association of an estimated trajectory with its ground truth.
///
/// Two semantics, matching the tools people compare against:
/// - `association_method::greedy_unique` (TUM `associate.py`, rpg_trajectory_evaluation
///   `associate_timestamps.py`): every candidate pair with |t_est + offset - t_gt| < max_dt
///   (strict) is sorted by |dt| (ties by estimate index, then ground-truth index) and taken
///   greedily when neither pose is used yet; the pairs are returned in estimate order.
/// - `association_method::nearest` (evo `sync.associate_trajectories`): for each pose of the
///   SHORTER trajectory, the nearest pose of the longer one (first index on a tie) when
///   |dt| <= max_dt; a pose of the longer trajectory may be used more than once.
/// The optional `time_offset` is added to the estimate's timestamps (evo's `--t_offset`;
/// rpg adds its offset to the ground truth, i.e. the opposite sign).
/// `associate_by_index` pairs pose i with pose i (KITTI files have no time).
///
/// All of these allocate the result (they run once per evaluation, not per frame).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/metrics/trajectory_io.hpp"

namespace quadnav::metrics {

enum class association_method : std::uint8_t { greedy_unique, nearest, by_index };

struct association_options {
  association_method method = association_method::greedy_unique;
  double max_dt = 0.02;      ///< s (rpg's default; evo's is 0.01)
  double time_offset = 0.0;  ///< s, added to the estimate's times
};

/// Index pairs into the estimate and the ground truth; `est[k]` matches `gt[k]`.
struct matches {
  std::vector<std::size_t> est;
  std::vector<std::size_t> gt;
  std::size_t size() const noexcept { return est.size(); }
};

/// Pairs pose i with pose i for i < min(sizes).
inline expected<matches> associate_by_index(const trajectory& est, const trajectory& gt) {
  if (est.empty() || gt.empty())
    return status(errc::empty_input, "associate: a trajectory is empty");
  matches m;
  const std::size_t n = std::min(est.size(), gt.size());
  m.est.resize(n);
  m.gt.resize(n);
  for (std::size_t i = 0; i < n; ++i) m.est[i] = m.gt[i] = i;
  return m;
}

/// Associates by time (see the file comment for the semantics). Preconditions: both
/// trajectories in non-decreasing time (the readers guarantee it). Errors: an empty input,
/// max_dt not positive or not finite, or no pair within max_dt (`empty_input`).
inline expected<matches> associate(const trajectory& est, const trajectory& gt,
                                   const association_options& options = {}) {
  if (options.method == association_method::by_index) return associate_by_index(est, gt);
  if (est.empty() || gt.empty())
    return status(errc::empty_input, "associate: a trajectory is empty");
  if (!(options.max_dt > 0.0) || !std::isfinite(options.max_dt) ||
      !std::isfinite(options.time_offset)) {
    return status(errc::invalid_argument, "associate: max_dt must be positive and finite");
  }
  const double off = options.time_offset;
  const auto& e = est.poses;
  const auto& g = gt.poses;
  matches m;

  if (options.method == association_method::greedy_unique) {
    struct candidate {
      double diff;
      std::size_t ie, ig;
    };
    std::vector<candidate> cands;
    std::size_t lo = 0;
    for (std::size_t ie = 0; ie < e.size(); ++ie) {
      const double te = e[ie].t + off;
      // first ground-truth pose that can be within the window
      while (lo < g.size() && g[lo].t < te - options.max_dt) ++lo;
      // step back over equal-time neighbours the monotone scan may have passed
      std::size_t ig = lo;
      while (ig > 0 && std::abs(te - g[ig - 1].t) < options.max_dt) --ig;
      for (; ig < g.size() && g[ig].t <= te + options.max_dt; ++ig) {
        const double d = std::abs(te - g[ig].t);
        if (d < options.max_dt) cands.push_back({d, ie, ig});
      }
    }
    std::sort(cands.begin(), cands.end(), [](const candidate& a, const candidate& b) {
      if (a.diff != b.diff) return a.diff < b.diff;
      if (a.ie != b.ie) return a.ie < b.ie;
      return a.ig < b.ig;
    });
    std::vector<char> used_e(e.size(), 0), used_g(g.size(), 0);
    std::vector<std::pair<std::size_t, std::size_t>> pairs;
    for (const auto& c : cands) {
      if (used_e[c.ie] != 0 || used_g[c.ig] != 0) continue;
      used_e[c.ie] = used_g[c.ig] = 1;
      pairs.emplace_back(c.ie, c.ig);
    }
    std::sort(pairs.begin(), pairs.end());
    m.est.reserve(pairs.size());
    m.gt.reserve(pairs.size());
    for (const auto& p : pairs) {
      m.est.push_back(p.first);
      m.gt.push_back(p.second);
    }
  } else {
    // evo: iterate the shorter trajectory (the estimate when sizes are equal), nearest in the
    // longer one.
    const bool est_is_short = e.size() <= g.size();
    const auto& shrt = est_is_short ? e : g;
    const auto& lng = est_is_short ? g : e;
    const double off_long = est_is_short ? 0.0 : off;
    const double off_short = est_is_short ? off : 0.0;
    std::size_t j = 0;
    for (std::size_t i = 0; i < shrt.size(); ++i) {
      const double ts = shrt[i].t + off_short;
      // times are sorted: the nearest index is non-decreasing in ts
      while (j + 1 < lng.size() &&
             std::abs((lng[j + 1].t + off_long) - ts) <= std::abs((lng[j].t + off_long) - ts))
        ++j;
      // the first index with the minimum |dt| (np.argmin semantics): step back over ties
      std::size_t best = j;
      while (best > 0 &&
             std::abs((lng[best - 1].t + off_long) - ts) == std::abs((lng[best].t + off_long) - ts))
        --best;
      if (std::abs((lng[best].t + off_long) - ts) <= options.max_dt) {
        m.est.push_back(est_is_short ? i : best);
        m.gt.push_back(est_is_short ? best : i);
      }
    }
  }
  if (m.size() == 0) {
    return status(errc::empty_input,
                  "associate: no pose pairs within max_dt (check the time units and --max-dt)");
  }
  return m;
}

}  // namespace quadnav::metrics
