/// @file
/// A fixed-interval smoother over a recorded run of `fusion::eskf`: the Rauch-Tung-Striebel
/// backward pass (Rauch, Tung and Striebel, AIAA J. 3(8), 1965) in the filter's error state,
/// for offline tools that have the whole recording (`fusion::run_offline`'s `smoothed` output,
/// `quadnav replay`). A smoothed state at time t uses every measurement of the recording, those
/// after t too, so it is not what a running robot can have; it is the best estimate of the
/// trajectory the recording supports.
///
/// Input: the filter's states x_k|k (after every event up to t_k, e.g. one per IMU sample),
/// in time order. With the filter's own prediction x_k+1|k of each next state (its held input
/// over the interval, `eskf::predict_state`) and the step's error-state transition F_k
/// (`eskf::transition`), each state from the newest back becomes
///
///   G_k   = P_k|k F_k^T P_k+1|k^-1
///   dx_k  = G_k (x_k+1|N [-] x_k+1|k)
///   x_k|N = x_k|k [+] dx_k,       P_k|N = P_k|k + G_k (P_k+1|N - P_k+1|k) G_k^T
///
/// where [-] is the difference of two nominal states in the error state's order and frames
/// (dp, dv, dtheta with R_b = R_a Exp(dtheta), dba, dbg) and [+] the filter's injection. A
/// measurement applied between t_k and t_k+1 is treated as applied at t_k+1 (the step is one
/// IMU period). The pass restarts (the state is kept as filtered) where the run does not carry
/// one estimate on to the next state: a different anchor (world_T_map), a re-anchor, a
/// divergence reset, a re-initialisation (fewer IMU samples counted), a non-increasing time or
/// a prediction covariance that is not positive definite. The anchor of each state is kept.
///
/// Allocates nothing itself (the states are the caller's); O(N) 15x15 products.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/fusion/detail/anchoring.hpp"
#include "quadnav/fusion/detail/eskf_kernels.hpp"
#include "quadnav/fusion/eskf_state.hpp"
#include "quadnav/fusion/so3.hpp"

namespace quadnav::fusion {

/// What the backward pass did.
struct smoother_stats {
  std::size_t smoothed = 0;  ///< states replaced by their smoothed value
  std::size_t restarts = 0;  ///< steps where the pass restarted (see the file comment)
};

namespace detail {

/// b [-] a: the error state that takes nominal state `a` to `b` (b = a [+] d).
template <class S>
inline Eigen::Matrix<S, 15, 1> nominal_difference(const nominal_state<S>& b,
                                                  const nominal_state<S>& a) noexcept {
  Eigen::Matrix<S, 15, 1> d;
  d.template segment<3>(0) = b.p - a.p;
  d.template segment<3>(3) = b.v - a.v;
  d.template segment<3>(6) = so3_log<S>(a.q.conjugate() * b.q);
  d.template segment<3>(9) = b.ba - a.ba;
  d.template segment<3>(12) = b.bg - a.bg;
  return d;
}

/// True when the filter carried one estimate from `a` on to `b` (no anchor change, reset or
/// restart between them).
template <class S>
inline bool same_run(const eskf_state<S>& a, const eskf_state<S>& b) noexcept {
  return b.t_ns > a.t_ns && a.anchored && b.anchored && a.world_T_map.p == b.world_T_map.p &&
         a.world_T_map.q.coeffs() == b.world_T_map.q.coeffs() &&
         a.stats.reanchors == b.stats.reanchors &&
         a.stats.divergence_resets == b.stats.divergence_resets &&
         b.stats.imu_samples >= a.stats.imu_samples;
}

}  // namespace detail

/// Smooths `states` (filtered, in time order) in place with the RTS backward pass of the file
/// comment, using the prediction and transition of `filter` (the filter that produced them, or
/// one with the same parameters). Fails only with `invalid_argument` when the states are not
/// in time order (then `states` is unchanged).
template <class Filter>
status rts_smooth(const Filter& filter, std::vector<typename Filter::filter_state>& states,
                  smoother_stats* stats = nullptr) {
  using state_t = typename Filter::filter_state;
  using cov_t = typename Filter::cov_t;
  using vec15 = typename Filter::vec15;
  using S = typename cov_t::Scalar;
  smoother_stats st;
  for (std::size_t k = 1; k < states.size(); ++k)
    if (states[k].t_ns < states[k - 1].t_ns)
      return status(errc::invalid_argument, "rts_smooth: states not in time order");
  for (std::size_t k = states.size(); k-- > 1;) {
    const state_t& next = states[k];  // already smoothed (or the newest, filtered)
    state_t& cur = states[k - 1];     // still filtered
    if (!detail::same_run<S>(cur, next)) {
      ++st.restarts;
      continue;
    }
    state_t pred;
    if (!filter.predict_state(cur, next.t_ns, pred).ok()) {
      ++st.restarts;
      continue;
    }
    cov_t F, Q;
    filter.transition(cur, detail::seconds_between<S>(cur.t_ns, next.t_ns), F, Q);
    const Eigen::LLT<cov_t> llt(S(0.5) * (pred.P + pred.P.transpose()));
    if (llt.info() != Eigen::Success) {
      ++st.restarts;
      continue;
    }
    // G = P F^T Pm^-1, from Pm G^T = F P (P and Pm symmetric).
    const cov_t G = llt.solve(F * cur.P).transpose();
    const vec15 dx = G * detail::nominal_difference<S>(next.x, pred.x);
    cov_t P = cur.P + G * (next.P - pred.P) * G.transpose();
    P = S(0.5) * (P + P.transpose());
    if (!detail::finite<S>(dx) || !detail::finite<S>(P)) {
      ++st.restarts;
      continue;
    }
    detail::inject<S>(cur.x, dx);
    cur.P = P;
    ++st.smoothed;
  }
  if (stats != nullptr) *stats = st;
  return status::success();
}

}  // namespace quadnav::fusion
