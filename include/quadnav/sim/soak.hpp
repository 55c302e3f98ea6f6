/// @file
/// A long patrol in accelerated time for soaking the visual-inertial filter: a seeded stream of
/// IMU samples and visual poses generated one IMU sample at a time (`soak_stream`), and a
/// runner (`run_soak`) that feeds it through `fusion::estimator` (the filter `fusion::eskf`
/// with its start and restart policy) and scores it in fixed blocks of simulated time.
///
/// Stream (`soak_config`): the Go1 patrol of sim/patrol.hpp (route, trot, eq. 13 IMU with the
/// Go1 densities, turn-on biases and bias random walks) sampled at `imu_rate`; every
/// `imu_rate / camera_rate`-th sample a frame of the stereo-SLAM error model of
/// sim/visual_pose_model.hpp (white noise, gait-locked vibration, Ornstein-Uhlenbeck drift,
/// relocalisation jumps, latency) of the IMU frame. On top of that model, with their own random
/// streams of the seed:
///  - outliers: each published pose with probability `outlier_share` is moved by an offset of
///    norm uniform in [outlier_min, outlier_max] along a uniformly random direction;
///  - dropouts: no pose is exposed in [dropout_first + k dropout_every, ... + dropout_length);
///  - night: in [night_begin, night_begin + night_length) the white noise of the poses is
///    `night_noise` times the day's (an extra independent term of sqrt(k^2 - 1) times the
///    model's white sigmas) and each pose is missing with probability `night_missing`.
/// The stream keeps only the poses in flight (exposed but not yet arrived): nothing grows with
/// the length of the run, and `next` never allocates.
///
/// Scoring (`soak_block`, per `block_seconds` of simulated time): the wall-clock latency of
/// every `push_imu` and `push_pose` call (std::chrono::steady_clock around the call alone) in a
/// log-spaced histogram (2 % bins; percentiles are bin centres); the fused position error at
/// equal latency (the estimate at each scored pose's exposure time, read with `state_at` right
/// after that pose was pushed, in the map frame through the state's own anchor) against the
/// truth, and the vision error of the same non-outlier poses (both also against the true
/// position in the VO's drifting map, which takes the drift common to both out); the causal error (the newest
/// state after each IMU sample) for information; non-finite states; covariance checks (every
/// `check_every` IMU samples: symmetric to a relative 1e-9 (double) / 1e-4 (float) and a
/// successful LLT); heap allocations during the block through a caller-supplied counter; the
/// resident set size at the block's end. The runner allocates its report before the loop.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/fusion/estimator.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/random.hpp"
#include "quadnav/sim/visual_pose_model.hpp"

#if defined(__linux__)
#include <unistd.h>
#endif

namespace quadnav::sim {

/// The stream's settings. Defaults: two hours of the Go1 patrol of the 3 x 3 m square, IMU at
/// 200 Hz, poses at 20 Hz, 0.5 % outliers of 20-50 cm, a 2-s dropout every 5 minutes and a
/// 10-minute night in the middle (3x white noise, 10 % of the poses missing).
struct soak_config {
  patrol_config patrol = default_patrol();
  double seconds = 7200.0;       ///< simulated length [s]
  double outlier_share = 0.005;  ///< per published pose, in [0, 1]
  double outlier_min = 0.20;     ///< m
  double outlier_max = 0.50;     ///< m, >= outlier_min
  double dropout_first = 150.0;  ///< s, start of the first dropout
  double dropout_every = 300.0;  ///< s, > dropout_length
  double dropout_length = 2.0;   ///< s, >= 0 (0: none)
  double night_begin = 3300.0;   ///< s
  double night_length = 600.0;   ///< s, >= 0 (0: none)
  double night_noise = 3.0;      ///< white noise at night over the day's, >= 1
  double night_missing = 0.10;   ///< probability that a night pose is missing, in [0, 1]

  /// The patrol part: 200 Hz IMU, 20 Hz camera, the model's own outliers and random dropouts
  /// off (the soak's are scheduled above).
  static patrol_config default_patrol() {
    patrol_config c;
    c.imu_rate = 200.0;
    c.camera_rate = 20.0;
    c.duration = 1e9;  // closed route: walks for ever
    c.visual.outlier_probability = 0.0;
    c.visual.dropout_rate = 0.0;
    return c;
  }

  /// A config of `minutes` with the night (the same share of the run: a twelfth) in the middle.
  static soak_config of_minutes(double minutes) {
    soak_config c;
    c.seconds = 60.0 * minutes;
    c.night_length = c.seconds / 12.0;
    c.night_begin = 0.5 * (c.seconds - c.night_length);
    return c;
  }

  status validate() const noexcept {
    const auto bad = [](const char* m) { return status(errc::invalid_argument, m); };
    if (!(seconds > 0.0 && std::isfinite(seconds))) return bad("soak_config: seconds must be > 0");
    if (!(outlier_share >= 0.0 && outlier_share <= 1.0))
      return bad("soak_config: outlier_share must be in [0, 1]");
    if (!(outlier_min >= 0.0 && outlier_max >= outlier_min && std::isfinite(outlier_max)))
      return bad("soak_config: need 0 <= outlier_min <= outlier_max");
    if (!(dropout_length >= 0.0 && dropout_every > dropout_length && std::isfinite(dropout_first)))
      return bad("soak_config: need 0 <= dropout_length < dropout_every");
    if (!(night_length >= 0.0 && std::isfinite(night_begin)))
      return bad("soak_config: night_length must be >= 0");
    if (!(night_noise >= 1.0 && std::isfinite(night_noise)))
      return bad("soak_config: night_noise must be >= 1");
    if (!(night_missing >= 0.0 && night_missing <= 1.0))
      return bad("soak_config: night_missing must be in [0, 1]");
    const double r = patrol.imu_rate / patrol.camera_rate;
    if (!(r >= 1.0 && std::abs(r - std::round(r)) < 1e-9))
      return bad("soak_config: imu_rate / camera_rate must be a whole number");
    return status::success();
  }

  bool in_dropout(double t) const noexcept {
    if (!(dropout_length > 0.0) || t < dropout_first) return false;
    const double u = std::fmod(t - dropout_first, dropout_every);
    return u < dropout_length;
  }
  bool at_night(double t) const noexcept {
    return night_length > 0.0 && t >= night_begin && t < night_begin + night_length;
  }
};

/// A pose of the stream as the filter receives it, with what the scoring needs.
struct soak_pose {
  double t_meas = 0, t_arrival = 0;                       ///< s
  Eigen::Vector3d p = Eigen::Vector3d::Zero();            ///< map_p_imu [m] (map = the sim's world)
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  ///< map_q_imu
  Eigen::Vector3d p_true = Eigen::Vector3d::Zero();       ///< the true position at t_meas
  /// The true position in the VO's drifting map (p_true plus the model's position drift, the
  /// relocalisation steps included): what the poses scatter about apart from their white,
  /// vibration and outlier errors.
  Eigen::Vector3d p_map_true = Eigen::Vector3d::Zero();
  bool outlier = false;
  bool night = false;
};

/// The incremental generator. `next` gives the IMU sample k = 0, 1, ... (t = k / imu_rate) and
/// the body's true state; poses become available through `pop_arrived` once their arrival time
/// is reached.
class soak_stream {
 public:
  static expected<soak_stream> make(const soak_config& c, std::uint64_t seed) {
    QUADNAV_TRY(c.validate());
    auto m = patrol_motion::make(c.patrol);
    if (!m) return m.error();
    return soak_stream(c, std::move(*m), seed);
  }

  const soak_config& config() const noexcept { return cfg_; }
  /// Samples in the run (t in [0, seconds]).
  std::int64_t samples() const noexcept { return n_; }
  bool done() const noexcept { return k_ >= n_; }

  /// The next IMU sample and the truth at its time; false when the run is over. No allocation.
  bool next(imu::imu_sample<double>& sample, body_state& truth) noexcept {
    if (k_ >= n_) return false;
    const double t = static_cast<double>(k_) / cfg_.patrol.imu_rate;
    truth = motion_.state_at(t);
    sample = imu_.sample(truth);
    if (k_ % frame_every_ == 0) frame(truth);
    ++k_;
    return true;
  }

  /// Takes the oldest pose in flight that has arrived by `t` [s]; false when none has.
  bool pop_arrived(double t, soak_pose& out) noexcept {
    if (ring_n_ == 0 || ring_[ring_head_].t_arrival > t) return false;
    out = ring_[ring_head_];
    ring_head_ = (ring_head_ + 1) % k_ring;
    --ring_n_;
    return true;
  }

  std::uint64_t poses_exposed() const noexcept { return exposed_; }
  std::uint64_t poses_dropped_in_flight() const noexcept { return overflow_; }

 private:
  static constexpr std::size_t k_ring = 64;

  soak_stream(const soak_config& c, patrol_motion&& m, std::uint64_t seed)
      : cfg_(c),
        motion_(std::move(m)),
        imu_(c.patrol.imu_noise, c.patrol.imu_rate, c.patrol.gyro_bias_initial,
             c.patrol.accel_bias_initial, c.patrol.gravity, seed),
        camera_(c.patrol.visual, seed),
        outlier_rng_(seed, 0x50a1),
        night_rng_(seed, 0x50a2) {
    n_ = static_cast<std::int64_t>(std::floor(c.seconds * c.patrol.imu_rate)) + 1;
    frame_every_ =
        static_cast<std::int64_t>(std::llround(c.patrol.imu_rate / c.patrol.camera_rate));
  }

  void frame(const body_state& s) noexcept {
    metrics::stamped_pose gt;
    gt.t = s.t;
    gt.p = s.p;
    gt.q = s.q;
    visual_pose_measurement vm;
    if (!camera_.measure(gt, s.gait_phase, vm).ok()) return;
    // Fixed draws per frame, whatever is published.
    const double u_out = outlier_rng_.uniform(), u_size = outlier_rng_.uniform();
    const Eigen::Vector3d dir(outlier_rng_.normal(), outlier_rng_.normal(), outlier_rng_.normal());
    const double u_miss = night_rng_.uniform();
    const Eigen::Vector3d np(night_rng_.normal(), night_rng_.normal(), night_rng_.normal());
    const Eigen::Vector3d nr(night_rng_.normal(), night_rng_.normal(), night_rng_.normal());
    if (!vm.valid || cfg_.in_dropout(s.t)) return;
    soak_pose z;
    z.t_meas = vm.t_meas;
    z.t_arrival = vm.t_arrival;
    z.p = vm.p;
    z.q = vm.q;
    z.p_true = s.p;
    z.p_map_true = s.p + camera_.drift_position();
    z.night = cfg_.at_night(s.t);
    if (z.night) {
      if (u_miss < cfg_.night_missing) return;
      const double k = std::sqrt(cfg_.night_noise * cfg_.night_noise - 1.0);
      z.p += (k * cfg_.patrol.visual.position_noise) * np;
      const Eigen::Vector3d w = (k * cfg_.patrol.visual.rotation_noise) * nr;
      const double a = w.norm();
      if (a > 0.0) z.q = (z.q * Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a))).normalized();
    }
    if (u_out < cfg_.outlier_share) {
      const double n = dir.norm();
      const Eigen::Vector3d d = n > 0.0 ? Eigen::Vector3d(dir / n) : Eigen::Vector3d::UnitX();
      z.p += (cfg_.outlier_min + u_size * (cfg_.outlier_max - cfg_.outlier_min)) * d;
      z.outlier = true;
    }
    ++exposed_;
    if (ring_n_ == k_ring) {
      ++overflow_;
      return;
    }
    ring_[(ring_head_ + ring_n_) % k_ring] = z;
    ++ring_n_;
  }

  soak_config cfg_;
  patrol_motion motion_;
  imu_simulator imu_;
  visual_pose_model camera_;
  rng outlier_rng_, night_rng_;
  std::int64_t n_ = 0, k_ = 0, frame_every_ = 10;
  soak_pose ring_[k_ring];
  std::size_t ring_head_ = 0, ring_n_ = 0;
  std::uint64_t exposed_ = 0, overflow_ = 0;
};

/// A latency histogram: log-spaced bins of 2 % from 10 ns to about 40 ms, no allocation.
class latency_histogram {
 public:
  static constexpr int k_bins = 770;
  void add(double ns) noexcept {
    ++count_;
    max_ = std::max(max_, ns);
    int b = 0;
    if (ns > k_min) b = static_cast<int>(std::log(ns / k_min) / std::log(k_ratio)) + 1;
    bins_[std::min(b, k_bins - 1)] += 1;
  }
  /// The q-quantile (q in [0, 1]) as a bin's geometric centre [ns]; 0 when empty.
  double quantile(double q) const noexcept {
    if (count_ == 0) return 0.0;
    const auto want = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(count_)));
    std::uint64_t acc = 0;
    for (int b = 0; b < k_bins; ++b) {
      acc += bins_[b];
      if (acc >= std::max<std::uint64_t>(want, 1)) {
        if (b == 0) return k_min;
        return std::min(max_, k_min * std::pow(k_ratio, static_cast<double>(b) - 0.5));
      }
    }
    return max_;
  }
  double max() const noexcept { return max_; }
  std::uint64_t count() const noexcept { return count_; }

 private:
  static constexpr double k_min = 10.0, k_ratio = 1.02;
  std::uint64_t bins_[k_bins] = {};
  std::uint64_t count_ = 0;
  double max_ = 0.0;
};

/// The figures of one block of simulated time.
struct soak_block {
  double t_begin = 0, t_end = 0;  ///< s
  latency_histogram imu_latency, pose_latency;
  double fused_sq = 0, vision_sq = 0, causal_sq = 0;  ///< sums of squared position errors [m^2]
  /// The same poses' squared errors against the true position in the drifting map [m^2].
  double fused_map_sq = 0, vision_map_sq = 0;
  std::uint64_t scored = 0, causal_n = 0;                ///< poses scored, causal samples
  double fused_max = 0, vision_max = 0, causal_max = 0;  ///< m
  std::uint64_t non_finite = 0;           ///< IMU samples after which the state or P was not finite
  std::uint64_t p_checks = 0, p_bad = 0;  ///< covariance checks, those not symmetric PD
  long long allocations = 0;              ///< heap allocations during the block (caller's counter)
  std::uint64_t poses = 0, accepted = 0, rejected = 0, outliers = 0, outliers_accepted = 0;
  std::uint64_t call_errors = 0;  ///< push calls refused with an error other than the gate
  long long rss_bytes = -1;       ///< resident set at the block's end (-1: unknown)

  double fused_rmse() const noexcept {
    return scored ? std::sqrt(fused_sq / static_cast<double>(scored)) : 0.0;
  }
  double vision_rmse() const noexcept {
    return scored ? std::sqrt(vision_sq / static_cast<double>(scored)) : 0.0;
  }
  double causal_rmse() const noexcept {
    return causal_n ? std::sqrt(causal_sq / static_cast<double>(causal_n)) : 0.0;
  }
  double ratio() const noexcept { return scored ? fused_rmse() / vision_rmse() : 0.0; }
  double fused_map_rmse() const noexcept {
    return scored ? std::sqrt(fused_map_sq / static_cast<double>(scored)) : 0.0;
  }
  double vision_map_rmse() const noexcept {
    return scored ? std::sqrt(vision_map_sq / static_cast<double>(scored)) : 0.0;
  }
  /// Fused over vision against the drifting map's truth: the share of the poses' own noise
  /// left in the estimate (the drift is common to both and cancels).
  double map_ratio() const noexcept { return scored ? fused_map_rmse() / vision_map_rmse() : 0.0; }
};

/// A stretch without poses (a dropout or the night's end) and how the filter came back.
struct soak_return {
  double t = 0;             ///< s, the first exposure time after the stretch
  double first_taken = -1;  ///< s, exposure time of the first pose taken after it (-1: none)
  double delay() const noexcept { return first_taken >= 0 ? first_taken - t : -1.0; }
};

/// The report of a run.
struct soak_report {
  std::vector<soak_block> blocks;
  std::vector<soak_return> returns;  ///< every dropout, then the night's end
  long long rss_start = -1, rss_warm = -1,
            rss_end = -1;            ///< bytes: before the loop, after warm-up, at the end
  long long allocations_warmup = 0;  ///< during the warm-up (the first `warmup_seconds`)
  long long allocations_after = 0;   ///< after it
  double wall_seconds = 0;
  std::uint64_t imu_samples = 0, poses = 0;
  std::uint32_t starts = 0, reinitialisations = 0, reanchors = 0, resets = 0;
  double started_at = -1;  ///< s, time of the first start

  std::uint64_t non_finite() const noexcept {
    std::uint64_t n = 0;
    for (const auto& b : blocks) n += b.non_finite;
    return n;
  }
  std::uint64_t p_bad() const noexcept {
    std::uint64_t n = 0;
    for (const auto& b : blocks) n += b.p_bad;
    return n;
  }
  double worst_ratio() const noexcept {
    double w = 0;
    for (const auto& b : blocks) w = std::max(w, b.ratio());
    return w;
  }
  double worst_map_ratio() const noexcept {
    double w = 0;
    for (const auto& b : blocks) w = std::max(w, b.map_ratio());
    return w;
  }
  double worst_return_delay() const noexcept {
    double w = 0;
    for (const auto& r : returns)
      w = r.first_taken < 0 ? std::numeric_limits<double>::infinity() : std::max(w, r.delay());
    return w;
  }
};

/// Options of the runner.
struct soak_options {
  double block_seconds = 600.0;
  double warmup_seconds = 60.0;
  int check_every = 1000;  ///< IMU samples between covariance checks
  /// Heap allocations so far (e.g. a counting global operator new); null: not counted.
  long long (*allocations)() = nullptr;
};

/// The process's resident set size [bytes] from /proc/self/statm (-1 where unavailable).
inline long long resident_bytes() noexcept {
#if defined(__linux__)
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return -1;
  long long size = 0, resident = 0;
  const int n = std::fscanf(f, "%lld %lld", &size, &resident);
  std::fclose(f);
  if (n != 2) return -1;
  return resident * static_cast<long long>(::sysconf(_SC_PAGESIZE));
#else
  return -1;
#endif
}

namespace detail {
template <class S>
bool covariance_spd(const Eigen::Matrix<S, 15, 15>& P) noexcept {
  const S tol = std::is_same<S, float>::value ? S(1e-4) : S(1e-9);
  const S scale = P.cwiseAbs().maxCoeff();
  if (!(scale > S(0))) return false;
  if ((P - P.transpose()).cwiseAbs().maxCoeff() > tol * scale) return false;
  Eigen::LLT<Eigen::Matrix<S, 15, 15>> llt(P);
  return llt.info() == Eigen::Success;
}

/// The map-frame position of a filter state (through its own anchor).
template <class S>
Eigen::Vector3d map_position(const fusion::eskf_state<S>& s) noexcept {
  const Eigen::Quaterniond q = s.world_T_map.q.template cast<double>();
  const Eigen::Vector3d t = s.world_T_map.p.template cast<double>();
  return q.conjugate() * (s.x.p.template cast<double>() - t);
}
}  // namespace detail

/// Runs the stream of `c` and `seed` through a `fusion::estimator<S>` with `params` (the
/// caller's densities; the poses are of the IMU frame, so imu_T_cam should be the identity).
/// The estimator is created before the loop; the loop itself does not allocate.
template <class S>
expected<soak_report> run_soak(const soak_config& c, std::uint64_t seed,
                               const fusion::estimator_params<S>& params,
                               const soak_options& opt = {}) {
  using clock = std::chrono::steady_clock;
  auto stream = soak_stream::make(c, seed);
  if (!stream) return stream.error();
  QUADNAV_TRY(params.validate());
  if (!(opt.block_seconds > 0.0) || opt.check_every < 1)
    return status(errc::invalid_argument,
                  "run_soak: block_seconds must be > 0 and check_every >= 1");
  using est_t = fusion::estimator<S>;
  auto est = std::make_unique<est_t>(params);
  soak_report rep;
  const auto nblocks = static_cast<std::size_t>(std::ceil(c.seconds / opt.block_seconds - 1e-9));
  rep.blocks.resize(std::max<std::size_t>(nblocks, 1));
  for (std::size_t b = 0; b < rep.blocks.size(); ++b) {
    rep.blocks[b].t_begin = static_cast<double>(b) * opt.block_seconds;
    rep.blocks[b].t_end = std::min(c.seconds, static_cast<double>(b + 1) * opt.block_seconds);
  }
  // Every dropout that begins in the run, and the night's end.
  if (c.dropout_length > 0.0) {
    for (double t = c.dropout_first; t + c.dropout_length < c.seconds; t += c.dropout_every) {
      soak_return r;
      r.t = t + c.dropout_length;
      rep.returns.push_back(r);
    }
  }
  if (c.night_length > 0.0 && c.night_begin + c.night_length < c.seconds) {
    soak_return r;
    r.t = c.night_begin + c.night_length;
    rep.returns.push_back(r);
  }
  std::sort(rep.returns.begin(), rep.returns.end(),
            [](const soak_return& a, const soak_return& b) { return a.t < b.t; });
  auto count_alloc = [&]() -> long long {
    return opt.allocations != nullptr ? opt.allocations() : 0;
  };

  rep.rss_start = resident_bytes();
  const auto wall0 = clock::now();
  const long long alloc0 = count_alloc();
  long long alloc_block = alloc0, alloc_warm = alloc0;
  bool warm = false;
  std::size_t blk = 0;
  std::size_t next_return = 0;
  imu::imu_sample<double> sd;
  body_state truth;
  soak_pose z;
  typename est_t::filter_type::filter_state fs;
  std::int64_t k = 0;
  auto close_block = [&](std::size_t b) {
    const long long a = count_alloc();
    rep.blocks[b].allocations = a - alloc_block;
    alloc_block = a;
    rep.blocks[b].rss_bytes = resident_bytes();
  };

  while (stream->next(sd, truth)) {
    const double t = truth.t;
    while (blk + 1 < rep.blocks.size() && t >= rep.blocks[blk].t_end) close_block(blk++);
    soak_block& B = rep.blocks[blk];
    if (!warm && t >= opt.warmup_seconds) {
      warm = true;
      alloc_warm = count_alloc();
      rep.allocations_warmup = alloc_warm - alloc0;
      rep.rss_warm = resident_bytes();
    }
    // Poses that have arrived by this sample go in first (their exposure is at an older sample).
    while (stream->pop_arrived(t, z)) {
      const auto t_ns = static_cast<std::int64_t>(std::llround(z.t_meas * 1e9));
      fusion::pose_outcome oc = fusion::pose_outcome::rejected;
      const Eigen::Quaternion<S> q = z.q.template cast<S>();
      const Eigen::Matrix<S, 3, 1> p = z.p.template cast<S>();
      const auto c0 = clock::now();
      const status st = est->push_pose(t_ns, q, p, &oc);
      const auto c1 = clock::now();
      B.pose_latency.add(static_cast<double>(
          std::chrono::duration_cast<std::chrono::nanoseconds>(c1 - c0).count()));
      ++B.poses;
      ++rep.poses;
      if (!st.ok() && st != errc::rejected_by_gate) ++B.call_errors;
      const bool taken =
          st.ok() &&
          (oc == fusion::pose_outcome::accepted || oc == fusion::pose_outcome::anchored ||
           oc == fusion::pose_outcome::reset || oc == fusion::pose_outcome::reanchored);
      if (taken)
        ++B.accepted;
      else
        ++B.rejected;
      if (z.outlier) {
        ++B.outliers;
        if (taken) ++B.outliers_accepted;
      }
      while (next_return < rep.returns.size() && z.t_meas >= rep.returns[next_return].t) {
        if (!taken) break;
        rep.returns[next_return].first_taken = z.t_meas;
        ++next_return;
      }
      if (!z.outlier && est->started() && est->state_at(t_ns, fs).ok()) {
        const Eigen::Vector3d pf = detail::map_position<S>(fs);
        if (pf.allFinite()) {
          const double ef = (pf - z.p_true).norm(), ev = (z.p - z.p_true).norm();
          B.fused_sq += ef * ef;
          B.vision_sq += ev * ev;
          const double mf = (pf - z.p_map_true).norm(), mv = (z.p - z.p_map_true).norm();
          B.fused_map_sq += mf * mf;
          B.vision_map_sq += mv * mv;
          B.fused_max = std::max(B.fused_max, ef);
          B.vision_max = std::max(B.vision_max, ev);
          ++B.scored;
        }
      }
    }
    imu::imu_sample<S> s;
    s.t_ns = sd.t_ns;
    s.gyro = sd.gyro.template cast<S>();
    s.accel = sd.accel.template cast<S>();
    const auto c0 = clock::now();
    const status st = est->push_imu(s);
    const auto c1 = clock::now();
    B.imu_latency.add(
        static_cast<double>(std::chrono::duration_cast<std::chrono::nanoseconds>(c1 - c0).count()));
    ++rep.imu_samples;
    if (!st.ok()) ++B.call_errors;
    if (est->started()) {
      const auto& cur = est->filter().current();
      const bool finite = cur.x.p.allFinite() && cur.x.v.allFinite() &&
                          cur.x.q.coeffs().allFinite() && cur.x.ba.allFinite() &&
                          cur.x.bg.allFinite() && cur.P.allFinite();
      if (!finite) {
        ++B.non_finite;
      } else {
        const double e = (detail::map_position<S>(cur) - truth.p).norm();
        B.causal_sq += e * e;
        B.causal_max = std::max(B.causal_max, e);
        ++B.causal_n;
      }
      if (k % opt.check_every == 0) {
        ++B.p_checks;
        if (!detail::covariance_spd<S>(cur.P)) ++B.p_bad;
      }
    }
    ++k;
  }
  close_block(blk);
  rep.allocations_after = count_alloc() - alloc_warm;
  if (!warm) {
    rep.allocations_warmup = count_alloc() - alloc0;
    rep.allocations_after = 0;
  }
  rep.rss_end = resident_bytes();
  rep.wall_seconds = std::chrono::duration<double>(clock::now() - wall0).count();
  rep.starts = est->stats().starts;
  rep.reinitialisations = est->stats().reinitialisations;
  const fusion::eskf_stats fst = est->filter_stats();
  rep.reanchors = fst.reanchors;
  rep.resets = fst.divergence_resets;
  rep.started_at = est->stats().first_start_ns >= 0
                       ? static_cast<double>(est->stats().first_start_ns) * 1e-9
                       : -1.0;
  return rep;
}

/// The estimator settings a soak uses: the library's defaults with the stream's IMU densities
/// and gravity, poses of the IMU frame.
template <class S>
fusion::estimator_params<S> soak_params(const soak_config& c) {
  fusion::estimator_params<S> p;
  p.filter.imu.accel_noise_density = static_cast<S>(c.patrol.imu_noise.accel_noise_density);
  p.filter.imu.gyro_noise_density = static_cast<S>(c.patrol.imu_noise.gyro_noise_density);
  p.filter.imu.accel_random_walk = static_cast<S>(c.patrol.imu_noise.accel_random_walk);
  p.filter.imu.gyro_random_walk = static_cast<S>(c.patrol.imu_noise.gyro_random_walk);
  p.filter.gravity = static_cast<S>(c.patrol.gravity);
  return p;
}

}  // namespace quadnav::sim
