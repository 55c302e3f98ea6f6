// eskf_params::validate and eskf::set_params: every field is checked (finite, in its range), a
// bad value is refused with a message naming that field, and a refused set_params leaves the
// filter's settings exactly as they were. The ends of each range that are allowed are taken.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "quadnav/fusion/eskf.hpp"
#include "quadnav/fusion/eskf_params.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

template <class S>
S nan_v() {
  return std::numeric_limits<S>::quiet_NaN();
}
template <class S>
S inf_v() {
  return std::numeric_limits<S>::infinity();
}

/// Valid settings that differ from the defaults in every field (so that "unchanged" means
/// something).
template <class S>
eskf_params<S> reference() {
  eskf_params<S> p;
  p.imu.accel_noise_density = S(0.02);
  p.imu.accel_random_walk = S(0.01);
  p.imu.gyro_noise_density = S(0.002);
  p.imu.gyro_random_walk = S(1e-4);
  p.gravity = S(9.80665);
  p.imu_T_cam.q =
      Eigen::Quaternion<S>(Eigen::AngleAxis<S>(S(0.3), Eigen::Matrix<S, 3, 1>::UnitY()));
  p.imu_T_cam.p = Eigen::Matrix<S, 3, 1>(S(0.01), S(-0.06), S(0.02));
  p.pose_position_sigma = S(0.01);
  p.pose_rotation_sigma = S(0.008);
  p.adaptive_noise = true;
  p.adaptive_forgetting = S(0.1);
  p.adaptive_min_sigma = S(0.002);
  p.adaptive_max_sigma = S(0.2);
  p.gate_probability = S(0.99);
  p.vibration_accel_psd = S(0.05);
  p.max_imu_gap = S(0.04);
  p.reanchor_after = 4;
  p.recover_after_coast = S(0.6);
  p.return_vetoes = 1;
  p.reanchor_position_tolerance = S(0.06);
  p.reanchor_rotation_tolerance = S(0.04);
  p.reanchor_min_jump_position = S(0.3);
  p.reanchor_min_jump_rotation = S(0.12);
  p.reanchor_coast_accel = S(0.3);
  p.anchor_votes = 2;
  p.anchor_vote_timeout = S(1.5);
  p.reset_min_error = S(1.5);
  p.reset_after = S(1.2);
  p.reset_min_poses = 6;
  p.reset_max_accel = S(25);
  p.zero_velocity_recover_after = 2;
  p.recover_tilt = S(0.25);
  return p;
}

template <class S>
bool same_params(const eskf_params<S>& a, const eskf_params<S>& b) {
  return a.imu.accel_noise_density == b.imu.accel_noise_density &&
         a.imu.accel_random_walk == b.imu.accel_random_walk &&
         a.imu.gyro_noise_density == b.imu.gyro_noise_density &&
         a.imu.gyro_random_walk == b.imu.gyro_random_walk && a.gravity == b.gravity &&
         a.imu_T_cam.q.coeffs().isApprox(b.imu_T_cam.q.coeffs(), S(1e-6)) &&
         a.imu_T_cam.p == b.imu_T_cam.p && a.pose_position_sigma == b.pose_position_sigma &&
         a.pose_rotation_sigma == b.pose_rotation_sigma && a.adaptive_noise == b.adaptive_noise &&
         a.adaptive_forgetting == b.adaptive_forgetting &&
         a.adaptive_min_sigma == b.adaptive_min_sigma &&
         a.adaptive_max_sigma == b.adaptive_max_sigma && a.gate_probability == b.gate_probability &&
         a.vibration_accel_psd == b.vibration_accel_psd && a.max_imu_gap == b.max_imu_gap &&
         a.reanchor_after == b.reanchor_after && a.recover_after_coast == b.recover_after_coast &&
         a.return_vetoes == b.return_vetoes &&
         a.reanchor_position_tolerance == b.reanchor_position_tolerance &&
         a.reanchor_rotation_tolerance == b.reanchor_rotation_tolerance &&
         a.reanchor_min_jump_position == b.reanchor_min_jump_position &&
         a.reanchor_min_jump_rotation == b.reanchor_min_jump_rotation &&
         a.reanchor_coast_accel == b.reanchor_coast_accel && a.anchor_votes == b.anchor_votes &&
         a.anchor_vote_timeout == b.anchor_vote_timeout && a.reset_min_error == b.reset_min_error &&
         a.reset_after == b.reset_after && a.reset_min_poses == b.reset_min_poses &&
         a.reset_max_accel == b.reset_max_accel &&
         a.zero_velocity_recover_after == b.zero_velocity_recover_after &&
         a.recover_tilt == b.recover_tilt;
}

/// True when the message names `field` as "eskf_params::<field> ".
bool names_field(const status& s, const char* field) {
  const std::string m = s.message();
  return m.find(std::string("eskf_params::") + field + " ") != std::string::npos;
}

template <class S>
struct bad_case {
  const char* field;
  void (*set)(eskf_params<S>&);
};

/// One or more bad values for every field.
template <class S>
std::vector<bad_case<S>> bad_cases() {
  using P = eskf_params<S>;
  return {
      {"imu.accel_noise_density", [](P& p) { p.imu.accel_noise_density = S(0); }},
      {"imu.accel_noise_density", [](P& p) { p.imu.accel_noise_density = inf_v<S>(); }},
      {"imu.accel_random_walk", [](P& p) { p.imu.accel_random_walk = S(-1e-6); }},
      {"imu.accel_random_walk", [](P& p) { p.imu.accel_random_walk = nan_v<S>(); }},
      {"imu.gyro_noise_density", [](P& p) { p.imu.gyro_noise_density = S(-1); }},
      {"imu.gyro_noise_density", [](P& p) { p.imu.gyro_noise_density = nan_v<S>(); }},
      {"imu.gyro_random_walk", [](P& p) { p.imu.gyro_random_walk = S(-1); }},
      {"imu.gyro_random_walk", [](P& p) { p.imu.gyro_random_walk = inf_v<S>(); }},
      {"gravity", [](P& p) { p.gravity = S(0); }},
      {"gravity", [](P& p) { p.gravity = inf_v<S>(); }},
      {"gravity", [](P& p) { p.gravity = nan_v<S>(); }},
      {"imu_T_cam.q", [](P& p) { p.imu_T_cam.q.coeffs() *= S(1.01); }},
      {"imu_T_cam.q", [](P& p) { p.imu_T_cam.q.coeffs().setZero(); }},
      {"imu_T_cam.q", [](P& p) { p.imu_T_cam.q.w() = nan_v<S>(); }},
      {"imu_T_cam.p", [](P& p) { p.imu_T_cam.p.y() = inf_v<S>(); }},
      {"imu_T_cam.p", [](P& p) { p.imu_T_cam.p.x() = nan_v<S>(); }},
      {"pose_position_sigma", [](P& p) { p.pose_position_sigma = S(0); }},
      {"pose_position_sigma", [](P& p) { p.pose_position_sigma = S(-1); }},
      {"pose_position_sigma", [](P& p) { p.pose_position_sigma = inf_v<S>(); }},
      {"pose_rotation_sigma", [](P& p) { p.pose_rotation_sigma = S(0); }},
      {"pose_rotation_sigma", [](P& p) { p.pose_rotation_sigma = nan_v<S>(); }},
      {"adaptive_forgetting", [](P& p) { p.adaptive_forgetting = S(0); }},
      {"adaptive_forgetting", [](P& p) { p.adaptive_forgetting = S(1.001); }},
      {"adaptive_forgetting", [](P& p) { p.adaptive_forgetting = nan_v<S>(); }},
      {"adaptive_min_sigma", [](P& p) { p.adaptive_min_sigma = S(0); }},
      {"adaptive_min_sigma", [](P& p) { p.adaptive_min_sigma = nan_v<S>(); }},
      {"adaptive_max_sigma", [](P& p) { p.adaptive_max_sigma = p.adaptive_min_sigma / S(2); }},
      {"adaptive_max_sigma", [](P& p) { p.adaptive_max_sigma = inf_v<S>(); }},
      {"adaptive_max_sigma", [](P& p) { p.adaptive_max_sigma = nan_v<S>(); }},
      {"gate_probability", [](P& p) { p.gate_probability = S(0); }},
      {"gate_probability", [](P& p) { p.gate_probability = S(-0.5); }},
      {"gate_probability", [](P& p) { p.gate_probability = S(1.5); }},
      {"gate_probability", [](P& p) { p.gate_probability = nan_v<S>(); }},
      {"vibration_accel_psd", [](P& p) { p.vibration_accel_psd = S(-0.01); }},
      {"vibration_accel_psd", [](P& p) { p.vibration_accel_psd = inf_v<S>(); }},
      {"max_imu_gap", [](P& p) { p.max_imu_gap = S(0); }},
      {"max_imu_gap", [](P& p) { p.max_imu_gap = inf_v<S>(); }},
      {"reanchor_after", [](P& p) { p.reanchor_after = 0; }},
      {"reanchor_after", [](P& p) { p.reanchor_after = -3; }},
      {"recover_after_coast", [](P& p) { p.recover_after_coast = S(-1); }},
      {"recover_after_coast", [](P& p) { p.recover_after_coast = inf_v<S>(); }},
      {"recover_after_coast", [](P& p) { p.recover_after_coast = nan_v<S>(); }},
      {"return_vetoes", [](P& p) { p.return_vetoes = -1; }},
      {"reanchor_position_tolerance", [](P& p) { p.reanchor_position_tolerance = S(0); }},
      {"reanchor_position_tolerance", [](P& p) { p.reanchor_position_tolerance = nan_v<S>(); }},
      {"reanchor_rotation_tolerance", [](P& p) { p.reanchor_rotation_tolerance = S(-0.1); }},
      {"reanchor_rotation_tolerance", [](P& p) { p.reanchor_rotation_tolerance = inf_v<S>(); }},
      {"reanchor_min_jump_position", [](P& p) { p.reanchor_min_jump_position = S(0); }},
      {"reanchor_min_jump_position", [](P& p) { p.reanchor_min_jump_position = nan_v<S>(); }},
      {"reanchor_min_jump_rotation", [](P& p) { p.reanchor_min_jump_rotation = S(0); }},
      {"reanchor_min_jump_rotation", [](P& p) { p.reanchor_min_jump_rotation = inf_v<S>(); }},
      {"reanchor_coast_accel", [](P& p) { p.reanchor_coast_accel = S(-0.25); }},
      {"reanchor_coast_accel", [](P& p) { p.reanchor_coast_accel = nan_v<S>(); }},
      {"anchor_votes", [](P& p) { p.anchor_votes = 0; }},
      {"anchor_votes", [](P& p) { p.anchor_votes = -1; }},
      {"anchor_vote_timeout", [](P& p) { p.anchor_vote_timeout = S(-0.1); }},
      {"anchor_vote_timeout", [](P& p) { p.anchor_vote_timeout = inf_v<S>(); }},
      {"anchor_vote_timeout", [](P& p) { p.anchor_vote_timeout = nan_v<S>(); }},
      {"reset_min_error", [](P& p) { p.reset_min_error = S(-1); }},
      {"reset_min_error", [](P& p) { p.reset_min_error = inf_v<S>(); }},
      {"reset_min_error", [](P& p) { p.reset_min_error = nan_v<S>(); }},
      {"reset_after", [](P& p) { p.reset_after = S(-1); }},
      {"reset_after", [](P& p) { p.reset_after = inf_v<S>(); }},
      {"reset_after", [](P& p) { p.reset_after = nan_v<S>(); }},
      {"reset_min_poses", [](P& p) { p.reset_min_poses = 2; }},
      {"reset_max_accel", [](P& p) { p.reset_max_accel = S(0); }},
      {"reset_max_accel", [](P& p) { p.reset_max_accel = nan_v<S>(); }},
      {"zero_velocity_recover_after", [](P& p) { p.zero_velocity_recover_after = -1; }},
      {"recover_tilt", [](P& p) { p.recover_tilt = S(-0.01); }},
      {"recover_tilt", [](P& p) { p.recover_tilt = S(1.01); }},
      {"recover_tilt", [](P& p) { p.recover_tilt = nan_v<S>(); }},
  };
}

/// Values at the allowed ends of the ranges.
template <class S>
std::vector<bad_case<S>> edge_cases() {
  using P = eskf_params<S>;
  return {
      {"imu random walks 0", [](P& p) { p.imu.accel_random_walk = p.imu.gyro_random_walk = S(0); }},
      {"imu_T_cam.q norm 1 + 5e-4", [](P& p) { p.imu_T_cam.q.coeffs() *= S(1.0005); }},
      {"adaptive_forgetting 1", [](P& p) { p.adaptive_forgetting = S(1); }},
      {"adaptive_max_sigma = adaptive_min_sigma",
       [](P& p) { p.adaptive_max_sigma = p.adaptive_min_sigma; }},
      {"gate_probability 1", [](P& p) { p.gate_probability = S(1); }},
      {"vibration_accel_psd 0", [](P& p) { p.vibration_accel_psd = S(0); }},
      {"reanchor_after 1", [](P& p) { p.reanchor_after = 1; }},
      {"recover_after_coast 0", [](P& p) { p.recover_after_coast = S(0); }},
      {"return_vetoes 0", [](P& p) { p.return_vetoes = 0; }},
      {"reanchor_coast_accel 0", [](P& p) { p.reanchor_coast_accel = S(0); }},
      {"anchor_votes 1", [](P& p) { p.anchor_votes = 1; }},
      {"anchor_vote_timeout 0", [](P& p) { p.anchor_vote_timeout = S(0); }},
      {"reset_min_error 0", [](P& p) { p.reset_min_error = S(0); }},
      {"reset_after 0", [](P& p) { p.reset_after = S(0); }},
      {"reset_min_poses 3", [](P& p) { p.reset_min_poses = 3; }},
      {"zero_velocity_recover_after 0", [](P& p) { p.zero_velocity_recover_after = 0; }},
      {"recover_tilt 0", [](P& p) { p.recover_tilt = S(0); }},
      {"recover_tilt 1", [](P& p) { p.recover_tilt = S(1); }},
  };
}

}  // namespace

TEST_SUITE("fusion/eskf_params") {
  TEST_CASE_TEMPLATE("the defaults and the reference settings are valid", S, float, double) {
    CHECK(eskf_params<S>{}.validate().ok());
    CHECK(reference<S>().validate().ok());
    auto f = std::make_unique<eskf<S, 16>>(reference<S>());
    CHECK(same_params(f->params(), reference<S>()));
  }

  TEST_CASE_TEMPLATE("every field: a bad value is refused with its name, the settings unchanged", S,
                     float, double) {
    auto f = std::make_unique<eskf<S, 16>>(reference<S>());
    const eskf_params<S> before = f->params();
    const S gate = f->gate_threshold(), gate3 = f->zero_update_gate_threshold();
    const auto cases = bad_cases<S>();
    CHECK(cases.size() >= 60);
    for (const auto& c : cases) {
      CAPTURE(c.field);
      eskf_params<S> p = reference<S>();
      c.set(p);
      const status v = p.validate();
      CHECK(v == errc::invalid_argument);
      CHECK_MESSAGE(names_field(v, c.field), v.message());
      const status s = f->set_params(p);
      CHECK(s == errc::invalid_argument);
      CHECK(std::strcmp(s.message(), v.message()) == 0);
      CHECK(same_params(f->params(), before));
      CHECK(f->gate_threshold() == gate);
      CHECK(f->zero_update_gate_threshold() == gate3);
    }
  }

  TEST_CASE_TEMPLATE("the allowed ends of the ranges are taken", S, float, double) {
    for (const auto& c : edge_cases<S>()) {
      CAPTURE(c.field);
      eskf_params<S> p = reference<S>();
      c.set(p);
      CHECK(p.validate().ok());
      auto f = std::make_unique<eskf<S, 16>>(reference<S>());
      CHECK(f->set_params(p).ok());
      eskf_params<S> expect = p;
      expect.imu_T_cam.q.normalize();  // set_params normalises the extrinsic rotation
      CHECK(same_params(f->params(), expect));
    }
    eskf_params<S> p = reference<S>();
    p.gate_probability = S(1);
    auto f = std::make_unique<eskf<S, 16>>(p);
    CHECK(std::isinf(f->gate_threshold()));
    CHECK(std::isinf(f->zero_update_gate_threshold()));
  }
}
