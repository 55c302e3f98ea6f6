#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
// VO tracker on synthetic stereo sequences: accuracy against known poses, keyframe bounds,
// external prediction, loss and relocalisation after blank frames, re-initialisation on a new
// scene, bad input, the local map's culling rule, the row stereo matcher, and no heap per frame.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "quadnav/vo/detail/stereo_rows.hpp"
#include "quadnav/vo/local_map.hpp"
#include "quadnav/vo/tracker.hpp"
#include "synthetic_scene.hpp"
#include "test_support.hpp"

using namespace quadnav::vo;
using quadnav::span;

namespace {

struct landmark {
  Eigen::Vector3d p;
  std::uint8_t desc[32];
  int octave;
};

/// Points on the walls, floor and ceiling of a 4 m wide, 2.5 m high, 30 m long corridor.
std::vector<landmark> corridor(std::uint32_t seed, int n) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> along(-2.0, 30.0), across(-2.0, 2.0), up(-1.25, 1.25);
  std::uniform_int_distribution<int> byte(0, 255), face(0, 3), oct(0, 2);
  std::vector<landmark> out(static_cast<std::size_t>(n));
  for (landmark& l : out) {
    const int f = face(rng);
    if (f == 0) l.p = Eigen::Vector3d(-2.0, up(rng), along(rng));
    if (f == 1) l.p = Eigen::Vector3d(2.0, up(rng), along(rng));
    if (f == 2) l.p = Eigen::Vector3d(across(rng), 1.25, along(rng));
    if (f == 3) l.p = Eigen::Vector3d(across(rng), -1.25, along(rng));
    for (auto& b : l.desc) b = static_cast<std::uint8_t>(byte(rng));
    l.octave = oct(rng);
  }
  return out;
}

/// The true camera pose at frame k: forward 2 cm per frame, with a slow yaw and a bob.
Eigen::Isometry3d true_world_T_cam(int k) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const double t = k * 0.05;
  T.linear() = so3_exp(Eigen::Vector3d(0.02 * std::sin(3 * t), 0.15 * std::sin(0.5 * t), 0.01));
  T.translation() = Eigen::Vector3d(0.3 * std::sin(0.4 * t), 0.02 * std::sin(8 * t), 0.4 * t);
  return T;
}

/// Features of the landmarks visible from world_T_cam: noisy positions (0.5 px), a few flipped
/// descriptor bits, some without a stereo match, plus `clutter` random features.
std::vector<stereo_feature> observe(const stereo_camera& cam, const std::vector<landmark>& lms,
                                    const Eigen::Isometry3d& world_T_cam, std::mt19937& rng,
                                    int clutter = 40) {
  std::normal_distribution<double> noise(0.0, 0.5);
  std::uniform_int_distribution<int> bit(0, 255), byte(0, 255);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<stereo_feature> out;
  const Eigen::Isometry3d cam_T_world = world_T_cam.inverse();
  for (const landmark& l : lms) {
    const Eigen::Vector3d x = cam_T_world * l.p;
    double u, v, ur;
    if (!project_stereo(cam, x, u, v, ur) || x.z() > 20.0) continue;
    if (u < 2 || v < 2 || u >= cam.width - 2 || v >= cam.height - 2 || ur < 0) continue;
    const double s = cam.sigma(l.octave) * 0.5;
    stereo_feature f;
    f.u = static_cast<float>(u + s * noise(rng) / 0.5);
    f.v = static_cast<float>(v + s * noise(rng) / 0.5);
    f.ur = unit(rng) < 0.15 ? -1.0f : static_cast<float>(ur + s * noise(rng) / 0.5);
    f.octave = l.octave;
    for (int i = 0; i < 32; ++i) f.desc[i] = l.desc[i];
    for (int k = 0; k < 6; ++k) {
      const int b = bit(rng);
      f.desc[b / 8] = static_cast<std::uint8_t>(f.desc[b / 8] ^ (1u << (b % 8)));
    }
    out.push_back(f);
  }
  for (int i = 0; i < clutter; ++i) {
    stereo_feature f;
    f.u = static_cast<float>(unit(rng) * (cam.width - 1));
    f.v = static_cast<float>(unit(rng) * (cam.height - 1));
    f.ur = f.u - static_cast<float>(1.0 + 40.0 * unit(rng));
    for (auto& b : f.desc) b = static_cast<std::uint8_t>(byte(rng));
    out.push_back(f);
  }
  std::shuffle(out.begin(), out.end(), rng);
  return out;
}

double position_error(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

}  // namespace

TEST_SUITE("vo/tracker") {
  TEST_CASE("tracks a synthetic corridor walk with bounded keyframes and no heap per frame") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    const auto lms = corridor(7, 4000);
    std::mt19937 rng(11);
    stereo_tracker tr(cam);
    REQUIRE(tr.init_status().ok());
    tr.set_initial_pose(true_world_T_cam(0));
    const int frames = 120;  // 6 s, 2.4 m
    std::vector<std::vector<stereo_feature>> seq;
    for (int k = 0; k < frames; ++k) seq.push_back(observe(cam, lms, true_world_T_cam(k), rng));
    double max_err = 0, max_rot = 0;
    long long allocs = 0;
    std::size_t kf_inserted = 0;
    for (int k = 0; k < frames; ++k) {
      const auto& f = seq[static_cast<std::size_t>(k)];
      quadnav_test::alloc_counter a;
      auto r = tr.track(0.05 * k, span<const stereo_feature>(f.data(), f.size()));
      if (k >= 5) allocs += a.count();
      REQUIRE(r.has_value());
      if (k == 0) CHECK(r->event == track_event::initialized);
      CHECK(r->state == tracking_state::tracking);
      CHECK(r->keyframes <= tr.map().max_keyframes());
      kf_inserted += r->keyframe_inserted ? 1u : 0u;
      const Eigen::Isometry3d truth = true_world_T_cam(k);
      max_err = std::max(max_err, position_error(r->world_T_cam, truth));
      max_rot = std::max(max_rot, vo_test::rotation_error_deg(r->world_T_cam, truth));
      if (k > 0) {
        CHECK(r->inliers >= 50);
        // The covariance is symmetric positive definite and small (cm, tenths of a degree).
        CHECK((r->covariance - r->covariance.transpose()).norm() < 1e-12);
        CHECK(r->covariance.ldlt().isPositive());
        CHECK(std::sqrt(r->covariance(2, 2)) < 0.05);
      }
    }
    MESSAGE("max position error " << max_err << " m, rotation " << max_rot << " deg over 2.4 m, "
                                  << kf_inserted << " keyframes inserted");
    CHECK(allocs == 0);
    CHECK(max_err < 0.05);  // 2 % of the path length
    CHECK(max_rot < 1.0);
    CHECK(kf_inserted >= 3);  // the walk leaves the first keyframe behind
  }

  TEST_CASE("the covariance predicts the frame-to-map error (NEES over frames)") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    const auto lms = corridor(3, 4000);
    double nees = 0;
    int n = 0;
    for (std::uint32_t seed = 0; seed < 40; ++seed) {
      std::mt19937 rng(100 + seed);
      stereo_tracker tr(cam);
      tr.set_initial_pose(true_world_T_cam(0));
      // First frame exact (the map), second frame measured against it.
      auto f0 = observe(cam, lms, true_world_T_cam(0), rng, 0);
      for (auto& f : f0) {  // a noise-free map
        (void)f;
      }
      REQUIRE(tr.track(0.0, span<const stereo_feature>(f0.data(), f0.size())).has_value());
      auto f1 = observe(cam, lms, true_world_T_cam(1), rng, 0);
      auto r = tr.track(0.05, span<const stereo_feature>(f1.data(), f1.size()));
      REQUIRE(r.has_value());
      REQUIRE(r->state == tracking_state::tracking);
      const Eigen::Matrix<double, 6, 1> e =
          local_delta(r->world_T_cam.inverse(), true_world_T_cam(1).inverse());
      nees += e.dot(r->covariance.ldlt().solve(e));
      ++n;
    }
    nees /= n;
    MESSAGE("mean NEES " << nees);
    // observe() draws 0.5 sigma of the camera's noise model (the model's sigma is 1 px per
    // octave), for the frame and for the map alike. The covariance now holds the map points'
    // triangulation error too (refine_params::point_noise), so a consistent covariance gives
    // 6 / 2^2 = 1.5 here (measured 1.57; the pixel-only H^-1, point_noise = ignore, gives 3.2).
    CHECK(nees > 1.0);
    CHECK(nees < 2.5);
  }

  TEST_CASE("uses the external prediction, loses track on blank frames, relocalises") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    const auto lms = corridor(5, 4000);
    std::mt19937 rng(21);
    stereo_tracker tr(cam);
    tr.set_initial_pose(true_world_T_cam(0));
    const std::vector<stereo_feature> none;
    int lost = 0, reloc = 0, reinit = 0;
    for (int k = 0; k < 60; ++k) {
      const bool blank = k >= 20 && k < 32;  // 0.6 s of black frames: no features at all
      auto f = blank ? none : observe(cam, lms, true_world_T_cam(k), rng);
      const Eigen::Isometry3d pred = true_world_T_cam(k);  // a perfect IMU prediction
      auto r = tr.track(0.05 * k, span<const stereo_feature>(f.data(), f.size()),
                        k >= 20 ? &pred : nullptr);
      REQUIRE(r.has_value());
      if (blank) {
        CHECK(r->state == tracking_state::lost);
        ++lost;
      }
      if (r->event == track_event::relocalized) {
        ++reloc;
        CHECK(k == 32);
      }
      if (r->event == track_event::reinitialized) ++reinit;
      if (k >= 32) {
        CHECK(r->state == tracking_state::tracking);
        CHECK(position_error(r->world_T_cam, true_world_T_cam(k)) < 0.05);
        CHECK(r->map_epoch == 0);
      }
    }
    CHECK(lost == 12);
    CHECK(reloc == 1);
    CHECK(reinit == 0);
  }

  TEST_CASE("relocalises from the last pose after blank frames without any prediction") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    const auto lms = corridor(8, 4000);
    std::mt19937 rng(4);
    stereo_tracker tr(cam);
    const std::vector<stereo_feature> none;
    // A static camera (like the EuRoC micro sequence) with a black stretch in the middle.
    bool relocalised = false;
    for (int k = 0; k < 40; ++k) {
      const bool blank = k >= 10 && k < 25;
      auto f = blank ? none : observe(cam, lms, Eigen::Isometry3d::Identity(), rng);
      auto r = tr.track(0.05 * k, span<const stereo_feature>(f.data(), f.size()));
      REQUIRE(r.has_value());
      if (blank) CHECK(r->state == tracking_state::lost);
      if (r->event == track_event::relocalized) relocalised = true;
      if (k >= 25) {
        CHECK(r->state == tracking_state::tracking);
        CHECK(r->world_T_cam.translation().norm() < 0.01);
      }
    }
    CHECK(relocalised);
  }

  TEST_CASE("re-initialises on an unknown scene and reports a new map epoch") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    const auto a = corridor(1, 4000), b = corridor(2, 4000);  // same geometry law, new points
    std::mt19937 rng(6);
    tracker_params p;
    p.reinit_after = 3;
    stereo_tracker tr(cam, p);
    int reinit_at = -1;
    for (int k = 0; k < 30; ++k) {
      auto f = observe(cam, k < 10 ? a : b, true_world_T_cam(k), rng);
      auto r = tr.track(0.05 * k, span<const stereo_feature>(f.data(), f.size()));
      REQUIRE(r.has_value());
      if (r->event == track_event::reinitialized) {
        CHECK(reinit_at == -1);
        reinit_at = k;
        CHECK(r->map_epoch == 1);
      }
      if (k >= 10 && k < 12) CHECK(r->state == tracking_state::lost);
      if (k > 12) CHECK(r->state == tracking_state::tracking);
    }
    CHECK(reinit_at == 12);  // 3 failed frames with features: 10, 11, 12
    CHECK(tr.map_epoch() == 1);
  }

  TEST_CASE("bad input leaves the state intact") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    const auto lms = corridor(9, 3000);
    std::mt19937 rng(2);
    stereo_tracker tr(cam);
    auto f = observe(cam, lms, Eigen::Isometry3d::Identity(), rng);
    const span<const stereo_feature> fs(f.data(), f.size());
    REQUIRE(tr.track(1.0, fs).has_value());
    CHECK(tr.track(1.0, fs).error() == quadnav::errc::out_of_order);
    CHECK(tr.track(0.5, fs).error() == quadnav::errc::out_of_order);
    CHECK(tr.track(std::nan(""), fs).error() == quadnav::errc::not_finite);
    Eigen::Isometry3d bad = Eigen::Isometry3d::Identity();
    bad(0, 3) = std::nan("");
    CHECK(tr.track(2.0, fs, &bad).error() == quadnav::errc::not_finite);
    CHECK(tr.state() == tracking_state::tracking);
    auto r = tr.track(2.0, fs);
    REQUIRE(r.has_value());
    CHECK(r->state == tracking_state::tracking);
    stereo_camera badcam = cam;
    badcam.baseline = 0;
    stereo_tracker broken(badcam);
    CHECK(broken.init_status() == quadnav::errc::invalid_argument);
    CHECK(broken.track(0.0, fs).error() == quadnav::errc::invalid_argument);
  }
}

TEST_SUITE("vo/local_map") {
  TEST_CASE("capacity is bounded and culling follows the rule") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    const auto lms = corridor(12, 3000);
    std::mt19937 rng(1);
    local_map m(3, 100);
    for (int k = 0; k < 3; ++k) {
      auto f = observe(cam, lms, true_world_T_cam(k), rng, 0);
      auto s = m.insert(cam, true_world_T_cam(k).inverse(),
                        span<const stereo_feature>(f.data(), f.size()), k,
                        static_cast<std::uint64_t>(k), 10.0);
      REQUIRE(s.has_value());
      CHECK(m.points(*s).size() == 100);  // capped per keyframe
    }
    CHECK(m.keyframe_count() == 3);
    CHECK(m.point_count() == 300);
    // Slot 1 matched least in the last frame: it is the one culled.
    m.note_match(0, 50, 3);
    m.note_match(1, 5, 3);
    m.note_match(2, 60, 3);
    auto f = observe(cam, lms, true_world_T_cam(3), rng, 0);
    auto s = m.insert(cam, true_world_T_cam(3).inverse(),
                      span<const stereo_feature>(f.data(), f.size()), 3, 3, 10.0);
    REQUIRE(s.has_value());
    CHECK(*s == 1);
    CHECK(m.keyframe_count() == 3);
    CHECK(m.newest() == 1);
    // Stale keyframes go; the newest stays even when stale.
    CHECK(m.cull_stale(100, 10) == 2);
    CHECK(m.keyframe_count() == 1);
    // No stereo feature: nothing changes.
    std::vector<stereo_feature> mono(5);
    CHECK(m.insert(cam, Eigen::Isometry3d::Identity(), span<const stereo_feature>(mono.data(), 5),
                   4, 4, 10.0)
              .error() == quadnav::errc::empty_input);
    CHECK(m.keyframe_count() == 1);
  }
}

TEST_SUITE("vo/stereo_rows") {
  TEST_CASE("row matcher recovers the right columns of a synthetic pair") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    const auto lms = corridor(13, 3000);
    std::mt19937 rng(3);
    auto truth = observe(cam, lms, Eigen::Isometry3d::Identity(), rng, 0);
    std::vector<stereo_feature> left, right;
    std::normal_distribution<double> jitter(0.0, 0.3);
    for (const auto& f : truth) {
      if (!f.has_depth()) continue;
      left.push_back(f);
      stereo_feature r = f;
      r.u = f.ur;
      r.v = f.v + static_cast<float>(jitter(rng));
      right.push_back(r);
    }
    for (auto& l : left) l.ur = -5;  // must be overwritten
    detail::stereo_row_matcher m;
    m.prepare(right.size());
    quadnav_test::alloc_counter a;
    auto n = m.match(span<stereo_feature>(left.data(), left.size()),
                     span<const stereo_feature>(right.data(), right.size()), cam.scale_factor);
    CHECK(a.count() == 0);
    REQUIRE(n.has_value());
    std::size_t correct = 0, wrong = 0;
    for (std::size_t i = 0; i < left.size(); ++i) {
      if (left[i].ur < 0) {
        CHECK(left[i].ur == -1.0f);
        continue;
      }
      if (left[i].ur == right[i].u)
        ++correct;
      else
        ++wrong;
    }
    CHECK(*n == correct + wrong);
    CHECK(correct > left.size() * 9 / 10);
    CHECK(wrong < left.size() / 50 + 1);
    CHECK(m.match(span<stereo_feature>(left.data(), left.size()),
                  span<const stereo_feature>(right.data(), right.size()), 0.5)
              .error() == quadnav::errc::invalid_argument);
    std::vector<stereo_feature> many(right.size() + 1);
    CHECK(m.match(span<stereo_feature>(left.data(), left.size()),
                  span<const stereo_feature>(many.data(), many.size()), 1.2)
              .error() == quadnav::errc::capacity_exceeded);
  }
}
