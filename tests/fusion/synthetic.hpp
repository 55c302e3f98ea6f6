// Test-local synthetic visual-inertial data with an exactly known truth. The truth is integrated
// with the same zero-order-hold discrete equations the filter uses (so the only differences
// between truth and filter are the modelled noises), the IMU is eq. 13 with the seeded noise
// generator, and camera poses carry Gaussian noise of known covariance.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "quadnav/fusion/eskf.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace qn_synth {

using quadnav::fusion::rigid;
using quadnav::fusion::so3_exp;
using quadnav::fusion::so3_log;

struct truth_sample {
  std::int64_t t_ns;
  Eigen::Vector3d p, v;
  Eigen::Quaterniond q;
  Eigen::Vector3d ba, bg;
};

struct pose_meas {
  std::int64_t t_ns;
  Eigen::Quaterniond q;  // map_q_cam
  Eigen::Vector3d p;
  std::size_t imu_index;  // the IMU sample at or before t_ns
};

struct dataset {
  std::vector<quadnav::imu::imu_sample<double>> imu;
  std::vector<truth_sample> truth;  // one per IMU sample
  std::vector<pose_meas> poses;
  rigid<double> imu_T_cam;
};

struct options {
  double duration = 60.0;
  double imu_rate = 200.0;
  int pose_every = 10;         // 20 Hz
  double pose_offset_s = 0.0;  // pose time after its IMU sample (tests partial intervals)
  double sigma_p = 0.005, sigma_r = 0.005;
  quadnav::imu::noise_densities<double> noise{};
  Eigen::Vector3d ba0 = Eigen::Vector3d(0.05, -0.03, 0.08);
  Eigen::Vector3d bg0 = Eigen::Vector3d(0.004, -0.006, 0.002);
  double motion = 1.0;  // scales accelerations and rates
};

inline rigid<double> euroc_imu_T_cam() {
  Eigen::Matrix3d R;
  R << 0.0148655429818, -0.999880929698, 0.00414029679422, 0.999557249008, 0.0149672133247,
      0.025715529948, -0.0257744366974, 0.00375618835797, 0.999660727178;
  rigid<double> t;
  t.q = Eigen::Quaterniond(R).normalized();
  t.p = Eigen::Vector3d(-0.0216401454975, -0.064676986768, 0.00981073058949);
  return t;
}

/// World acceleration and body rate of a smooth, exciting motion.
inline void motion_at(double t, double k, Eigen::Vector3d& a_w, Eigen::Vector3d& w_b) {
  a_w = k * Eigen::Vector3d(0.8 * std::sin(0.9 * t), 0.6 * std::cos(0.7 * t + 0.3),
                            0.3 * std::sin(1.3 * t + 1.0));
  w_b = k * Eigen::Vector3d(0.3 * std::sin(0.5 * t + 0.2), 0.25 * std::cos(0.8 * t),
                            0.4 * std::sin(0.35 * t + 0.5));
}

inline dataset make(const options& o, std::uint64_t seed) {
  dataset d;
  d.imu_T_cam = euroc_imu_T_cam();
  quadnav::imu::noise_generator<double> gen(o.noise, seed);
  gen.set_biases(o.ba0, o.bg0);
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ULL);
  std::normal_distribution<double> n01(0.0, 1.0);
  const double dt = 1.0 / o.imu_rate;
  const auto steps = static_cast<std::size_t>(o.duration * o.imu_rate);
  const Eigen::Vector3d g(0, 0, -9.81);
  truth_sample x;
  x.t_ns = 1000000000LL;
  x.p = Eigen::Vector3d(0.3, -0.2, 1.0);
  x.v = Eigen::Vector3d(0.0, 0.0, 0.0);
  x.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()) *
                           Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()));
  const std::int64_t dt_ns = static_cast<std::int64_t>(std::llround(dt * 1e9));
  for (std::size_t k = 0; k <= steps; ++k) {
    const double t = static_cast<double>(k) * dt;
    Eigen::Vector3d a_w, w_b;
    motion_at(t, o.motion, a_w, w_b);
    // The filter rotates the held specific force by the interval's midpoint attitude
    // R Exp(w dt / 2): generate it so that this gives exactly a_w.
    const Eigen::Vector3d f_true = (x.q * so3_exp<double>(0.5 * dt * w_b)).conjugate() * (a_w - g);
    quadnav::imu::imu_sample<double> s;
    s.t_ns = x.t_ns;
    gen.corrupt(dt, f_true, w_b, s.accel, s.gyro);
    x.ba = gen.accel_bias();
    x.bg = gen.gyro_bias();
    d.imu.push_back(s);
    d.truth.push_back(x);
    if (k % static_cast<std::size_t>(o.pose_every) == 0 && k > 0) {
      // Truth at t_k + offset (same zero-order hold), then the camera pose with noise.
      const double off = o.pose_offset_s;
      truth_sample y = x;
      // The filter's split step over [t_k, t_k + off] (midpoint attitude of that part).
      const Eigen::Vector3d a_off = (x.q * so3_exp<double>(0.5 * off * w_b)) * f_true + g;
      y.p = x.p + x.v * off + 0.5 * a_off * off * off;
      y.q = (x.q * so3_exp<double>(w_b * off)).normalized();
      rigid<double> wi;
      wi.q = y.q;
      wi.p = y.p;
      const rigid<double> wc = wi * d.imu_T_cam;
      pose_meas m;
      m.t_ns = x.t_ns + static_cast<std::int64_t>(std::llround(off * 1e9));
      m.p = wc.p + o.sigma_p * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
      m.q = (wc.q * so3_exp<double>(o.sigma_r * Eigen::Vector3d(n01(rng), n01(rng), n01(rng))))
                .normalized();
      m.imu_index = k;
      d.poses.push_back(m);
    }
    // Truth step with the same discrete equations as the filter.
    x.p += x.v * dt + 0.5 * a_w * dt * dt;
    x.v += a_w * dt;
    x.q = (x.q * so3_exp<double>(w_b * dt)).normalized();
    x.t_ns += dt_ns;
  }
  return d;
}

/// The 15-dim error x_true [-] x_hat in the filter's convention (R_true = R_hat Exp(dtheta)).
template <class S>
inline Eigen::Matrix<double, 15, 1> error_state(const truth_sample& t,
                                                const quadnav::fusion::nominal_state<S>& x) {
  Eigen::Matrix<double, 15, 1> e;
  e.segment<3>(0) = t.p - x.p.template cast<double>();
  e.segment<3>(3) = t.v - x.v.template cast<double>();
  e.segment<3>(6) = so3_log<double>(x.q.template cast<double>().conjugate() * t.q);
  e.segment<3>(9) = t.ba - x.ba.template cast<double>();
  e.segment<3>(12) = t.bg - x.bg.template cast<double>();
  return e;
}

/// Initial covariance and a state drawn from it around the truth.
inline Eigen::Matrix<double, 15, 15> initial_cov() {
  Eigen::Matrix<double, 15, 1> sd;
  sd << 0.02, 0.02, 0.02, 0.05, 0.05, 0.05, 0.02, 0.02, 0.02, 0.1, 0.1, 0.1, 0.01, 0.01, 0.01;
  return sd.array().square().matrix().asDiagonal();
}

template <class S>
inline quadnav::fusion::nominal_state<S> perturbed_start(const truth_sample& t,
                                                         std::uint64_t seed) {
  std::mt19937_64 rng(seed * 7 + 1);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::Matrix<double, 15, 15> P0 = initial_cov();
  Eigen::Matrix<double, 15, 1> e;
  for (int i = 0; i < 15; ++i) e(i) = std::sqrt(P0(i, i)) * n01(rng);
  quadnav::fusion::nominal_state<double> x;
  x.p = t.p - e.segment<3>(0);
  x.v = t.v - e.segment<3>(3);
  x.q = (t.q * so3_exp<double>(Eigen::Vector3d(-e.segment<3>(6)))).normalized();
  x.ba = t.ba - e.segment<3>(9);
  x.bg = t.bg - e.segment<3>(12);
  quadnav::fusion::nominal_state<S> out;
  out.p = x.p.cast<S>();
  out.v = x.v.cast<S>();
  out.q = x.q.cast<S>();
  out.ba = x.ba.cast<S>();
  out.bg = x.bg.cast<S>();
  return out;
}

template <class S>
inline quadnav::fusion::eskf_params<S> params_for(const options& o, const rigid<double>& ic) {
  quadnav::fusion::eskf_params<S> p;
  p.imu = o.noise.cast<S>();
  p.gravity = S(9.81);
  p.imu_T_cam.q = ic.q.cast<S>();
  p.imu_T_cam.p = ic.p.cast<S>();
  p.pose_position_sigma = S(o.sigma_p);
  p.pose_rotation_sigma = S(o.sigma_r);
  return p;
}

template <class S>
inline quadnav::imu::imu_sample<S> cast_sample(const quadnav::imu::imu_sample<double>& s) {
  quadnav::imu::imu_sample<S> o;
  o.t_ns = s.t_ns;
  o.gyro = s.gyro.cast<S>();
  o.accel = s.accel.cast<S>();
  return o;
}

}  // namespace qn_synth
