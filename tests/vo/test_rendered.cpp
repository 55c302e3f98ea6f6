// quadnav-test: imgcodecs labels=slow
// The whole stereo VO pipeline on rendered sequences of the simulated Go1 patrol (rendered by
// vo/rendered_sequence.hpp from the seeded renderer: the patrol hall dressed with the shipped
// photographs, 376 x 240, the first seconds of the walk including the start-up and the trot's
// vibration): by day the VO body trajectory is within 2 % of the path length of the ground
// truth (ATE, SE(3) alignment), and the sub-pixel stereo front end beats the descriptor-only row
// matcher; by night (light level 0.01, the night sensor model) the paper's truncated AGC tracks
// (nearly) every frame within the same ATE bound where the un-enhanced pipeline does not even
// initialise (measured: 80/80 against 0/80 frames); at every 3rd frame the tracker's re-search
// (retry_match_ratio) runs and is counted in track_result. No heap allocation per frame after
// the warm-up. About 17 s of CPU natively (labels=slow: not run under qemu).
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/metrics/trajectory_error.hpp"
#include "quadnav/vo/frontend.hpp"
#include "quadnav/vo/tracker.hpp"
#include "test_support.hpp"
#include "vo/rendered_sequence.hpp"

using namespace quadnav;

namespace {

using vo_test::rendered_sequence;

/// `seconds` of the patrol at light level `light` (1 = day) with seed `seed`, 376 x 240 unless
/// `o` says otherwise.
rendered_sequence render_patrol(double seconds, double light, std::uint64_t seed,
                                vo_test::sequence_options o = {}) {
  o.seconds = seconds;
  o.light = light;
  o.seed = seed;
  return vo_test::render_patrol(o);
}

struct vo_run {
  bool row_aligned = false, remapped = false;
  std::size_t frames = 0, tracked = 0;
  double ate_rmse = 0, ate_max = 0, path = 0;
  long long allocations = 0;  ///< after the first 5 frames
  double nees_mean = 0;       ///< mean NEES of the camera pose against the truth (tracked frames)
  double nees_in_band = 0;    ///< share of frames with NEES under chi^2(6)'s 95 % point 12.59
  std::size_t retries = 0, retries_kept = 0;  ///< track_result::ratio_retry / ratio_retry_kept
  double tracked_share() const {
    return frames ? static_cast<double>(tracked) / static_cast<double>(frames) : 0.0;
  }
};

template <class Enhancement>
vo_run run_vo(const rendered_sequence& seq, vo::stereo_method method,
              const vo::tracker_params& tp = {}, std::size_t every = 1) {
  vo_run r;
  auto rect = camera::stereo_rectify(seq.rig);
  REQUIRE(rect.has_value());
  vo::frontend_params fp;
  fp.method = method;
  vo::stereo_frontend<Enhancement> fe(seq.rig, *rect, fp);
  REQUIRE(fe.prepare(seq.rig.cam0.width, seq.rig.cam0.height).ok());
  vo::stereo_tracker tr(fe.camera(), tp);
  REQUIRE(tr.init_status().ok());
  r.row_aligned = fe.row_aligned();
  r.remapped = fe.remaps_images();
  const Eigen::Isometry3d cam_T_body =
      (seq.rig.cam0.body_T_cam * Eigen::Isometry3d(rect->rect0_R_cam0.transpose())).inverse();
  // Anchor the map at the true first camera pose, so that the VO pose is comparable with the
  // truth without an alignment (for the NEES).
  metrics::trajectory gt;  // world_T_body at the frame times
  for (std::size_t i = 0; i < seq.t.size(); ++i) {
    metrics::stamped_pose p;
    p.t = seq.t[i];
    p.p = seq.world_T_body[i].translation();
    p.q = Eigen::Quaterniond(seq.world_T_body[i].linear());
    gt.poses.push_back(p);
  }
  auto true_world_T_cam = [&](std::size_t i) {
    const metrics::stamped_pose& g = gt.poses[i];
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = g.q.toRotationMatrix();
    T.translation() = g.p;
    return Eigen::Isometry3d(T * cam_T_body.inverse());
  };
  tr.set_initial_pose(true_world_T_cam(0));
  double nees_sum = 0;
  std::size_t nees_n = 0, nees_in = 0;
  metrics::trajectory est;
  for (std::size_t i = 0; i < seq.t.size(); i += every) {  // every `every`-th frame
    quadnav_test::alloc_counter a;
    auto feats = fe.process(seq.left[i].cview(), seq.right[i].cview());
    REQUIRE(feats.has_value());
    auto res = tr.track(seq.t[i], *feats);
    REQUIRE(res.has_value());
    if (r.frames >= 5) r.allocations += a.count();
    ++r.frames;
    r.retries += res->ratio_retry ? 1u : 0u;
    r.retries_kept += res->ratio_retry_kept ? 1u : 0u;
    if (res->state != vo::tracking_state::tracking) continue;
    ++r.tracked;
    if (res->event != vo::track_event::initialized) {
      const Eigen::Matrix<double, 6, 1> e =
          vo::local_delta(res->world_T_cam.inverse(), true_world_T_cam(i).inverse());
      const double nees = e.dot(res->covariance.ldlt().solve(e));
      nees_sum += nees;
      nees_in += nees < 12.59 ? 1u : 0u;
      ++nees_n;
    }
    const Eigen::Isometry3d world_T_body = res->world_T_cam * cam_T_body;
    metrics::stamped_pose p;
    p.t = seq.t[i];
    p.p = world_T_body.translation();
    p.q = Eigen::Quaterniond(world_T_body.linear()).normalized();
    est.poses.push_back(p);
  }
  if (est.poses.size() >= 3) {
    auto ate = metrics::compute_ate(est, gt);
    REQUIRE(ate.has_value());
    r.ate_rmse = ate->translation.rmse;
    r.ate_max = ate->translation.max;
  }
  r.path = metrics::path_length(gt);
  if (nees_n > 0) {
    r.nees_mean = nees_sum / static_cast<double>(nees_n);
    r.nees_in_band = static_cast<double>(nees_in) / static_cast<double>(nees_n);
  }
  return r;
}

}  // namespace

TEST_SUITE("vo/rendered") {
  TEST_CASE(
      "day patrol (4 s, 376 x 240): ATE under 2 % of the path, sub-pixel stereo better than rows") {
    const rendered_sequence seq = render_patrol(4.0, 1.0, 1);
    const vo_run sub = run_vo<image::truncated_agc>(seq, vo::stereo_method::subpixel);
    const vo_run rows = run_vo<image::truncated_agc>(seq, vo::stereo_method::rows);
    MESSAGE("day subpixel: " << sub.tracked << "/" << sub.frames << " tracked, ATE rmse "
                             << sub.ate_rmse << " m, max " << sub.ate_max << " m, path " << sub.path
                             << " m");
    MESSAGE("day rows:     " << rows.tracked << "/" << rows.frames << " tracked, ATE rmse "
                             << rows.ate_rmse << " m, max " << rows.ate_max << " m");
    CHECK(sub.row_aligned);  // the renderer's undistorted parallel pair: raw images, no remap
    CHECK_FALSE(sub.remapped);
    CHECK(sub.path > 0.8);  // the walk, not a standing robot
    CHECK(sub.tracked == sub.frames);
    CHECK(sub.ate_rmse < 0.02 * sub.path);
    CHECK(sub.ate_rmse < rows.ate_rmse);
    CHECK(sub.allocations == 0);
  }

  TEST_CASE("the reported covariance against the rendered truth (NEES, day, 4 s)") {
    // The same frames tracked with the map points' triangulation error ignored (pixel-only H^-1,
    // point_noise = ignore), in the sandwich covariance (same poses) and fully weighted.
    // NEES of the camera pose against the renderer's truth, the map anchored at the true first
    // pose: the error includes the drift since the start, which no per-frame covariance holds.
    const rendered_sequence seq = render_patrol(4.0, 1.0, 1);
    vo::tracker_params tp;
    tp.refine.point_noise = vo::map_point_noise::ignore;
    const vo_run ign = run_vo<image::truncated_agc>(seq, vo::stereo_method::subpixel, tp);
    tp.refine.point_noise = vo::map_point_noise::covariance;
    const vo_run cov = run_vo<image::truncated_agc>(seq, vo::stereo_method::subpixel, tp);
    tp.refine.point_noise = vo::map_point_noise::weighted;
    const vo_run wgt = run_vo<image::truncated_agc>(seq, vo::stereo_method::subpixel, tp);
    for (const auto& [name, v] : {std::pair<const char*, const vo_run*>{"pixel-only", &ign},
                                  {"sandwich  ", &cov},
                                  {"weighted  ", &wgt}}) {
      MESSAGE(std::string(name) << ": NEES mean " << v->nees_mean << ", under chi2(6) 95 % point "
                                << 100.0 * v->nees_in_band << " %, ATE rmse " << v->ate_rmse
                                << " m, " << v->tracked << "/" << v->frames << " tracked");
    }
    CHECK(cov.tracked == ign.tracked);
    CHECK(cov.ate_rmse == ign.ate_rmse);  // the covariance mode leaves every pose unchanged
    CHECK(cov.nees_mean < 0.5 * ign.nees_mean);
    CHECK(cov.nees_in_band > ign.nees_in_band);
    CHECK(wgt.tracked_share() >= 0.95);
    CHECK(wgt.ate_rmse < 0.02 * wgt.path);
  }

  TEST_CASE("every 3rd frame (6.7 Hz, day, 4 s): the re-search runs on some frames and says so") {
    // tracker_params::retry_match_ratio: at 3x the motion per frame the constant-
    // velocity prediction misses the trot's pitch reversals; track_result::ratio_retry counts the
    // frames on which the wide search was retried, ratio_retry_kept those that kept it.
    const rendered_sequence seq = render_patrol(4.0, 1.0, 1);
    vo::tracker_params tp;
    const vo_run on = run_vo<image::truncated_agc>(seq, vo::stereo_method::subpixel, tp, 3);
    tp.retry_match_ratio = 0.0;
    const vo_run off = run_vo<image::truncated_agc>(seq, vo::stereo_method::subpixel, tp, 3);
    for (const auto& [name, v] :
         {std::pair<const char*, const vo_run*>{"retry 0.5", &on}, {"retry 0  ", &off}}) {
      MESSAGE(std::string(name) << " x3: " << v->tracked << "/" << v->frames
                                << " tracked, re-search on " << v->retries << " frames (kept "
                                << v->retries_kept << "), ATE rmse " << v->ate_rmse << " m of "
                                << v->path << " m");
    }
    CHECK(on.frames == 27);
    CHECK(on.retries > 0);
    CHECK(on.retries_kept <= on.retries);
    CHECK(off.retries == 0);
    CHECK(off.retries_kept == 0);
    CHECK(on.tracked_share() >= 0.95);
    CHECK(on.ate_rmse < 0.02 * on.path);
    CHECK(on.allocations == 0);
  }

  TEST_CASE("night patrol (4 s, light 0.01): AGC keeps tracking where no enhancement loses it") {
    const rendered_sequence seq = render_patrol(4.0, 0.01, 3);
    const vo_run agc = run_vo<image::truncated_agc>(seq, vo::stereo_method::subpixel);
    const vo_run raw = run_vo<image::no_enhancement>(seq, vo::stereo_method::subpixel);
    MESSAGE("night AGC:  " << agc.tracked << "/" << agc.frames << " tracked, ATE rmse "
                           << agc.ate_rmse << " m, max " << agc.ate_max << " m");
    MESSAGE("night none: " << raw.tracked << "/" << raw.frames << " tracked, ATE rmse "
                           << raw.ate_rmse << " m, max " << raw.ate_max << " m");
    CHECK(agc.tracked_share() >= 0.95);
    CHECK(raw.tracked_share() < 0.5);
    CHECK(agc.ate_rmse < 0.02 * agc.path);
    if (raw.tracked >= 10) CHECK(agc.ate_rmse < raw.ate_rmse);
    CHECK(agc.allocations == 0);
  }

  TEST_CASE(
      "other rigs: non-square pixels (320 x 240, fx 195, fy 229) and a distorted pair (remapped)") {
    vo_test::sequence_options square;
    square.width = 320;
    square.height = 240;
    const rendered_sequence a = render_patrol(3.0, 1.0, 4, square);
    const vo_run ra = run_vo<image::truncated_agc>(a, vo::stereo_method::subpixel);
    MESSAGE("320x240: " << ra.tracked << "/" << ra.frames << " tracked, ATE rmse " << ra.ate_rmse
                        << " m of " << ra.path << " m");
    CHECK(ra.row_aligned);
    CHECK(ra.tracked_share() >= 0.95);
    CHECK(ra.ate_rmse < 0.02 * ra.path);

    vo_test::sequence_options distorted;
    distorted.distort = true;
    const rendered_sequence b = render_patrol(3.0, 1.0, 5, distorted);
    const vo_run rb = run_vo<image::truncated_agc>(b, vo::stereo_method::subpixel);
    MESSAGE("distorted 376x240: " << rb.tracked << "/" << rb.frames << " tracked, ATE rmse "
                                  << rb.ate_rmse << " m of " << rb.path << " m");
    CHECK_FALSE(rb.row_aligned);
    CHECK(rb.remapped);
    CHECK(rb.tracked_share() >= 0.95);
    CHECK(rb.ate_rmse < 0.02 * rb.path);
    CHECK(rb.allocations == 0);
  }
}
