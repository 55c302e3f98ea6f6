/// @file
/// The stereo visual-odometry tracker: per rectified stereo frame, predict, match against the
/// local map by projection, solve the pose in RANSAC, refine it, decide on keyframes, and detect
/// tracking loss, relocalisation and re-initialisation.
///
/// Per frame (`track`):
///  1. Prediction: the constant-velocity motion model cam_T_world(k) = V cam_T_world(k-1),
///     V = cam_T_world(k-1) cam_T_world(k-2)^-1, or the caller's prediction (the fused IMU
///     pose) when one is given.
///  2. Guided matching: every map point is projected with the prediction; the frame features
///     within `search_radius` scale^octave pixels (a grid of 16-pixel cells), on an octave
///     within 1 of the point's predicted octave (its creation octave shifted by
///     log(creation distance / distance now) / log(scale), ORB-SLAM's PredictScale, with
///     `scale_aware_matching`; else its creation octave), vote by Hamming distance (at most `max_hamming`); each feature
///     keeps its closest map point, so duplicates of one landmark in several keyframes cannot
///     claim two features. Too few matches: retry with a radius `wide_factor` times larger.
///  3. RANSAC over the matches (pose_solver.hpp), then the robust refinement (refine.hpp), which
///     also gives the 6x6 covariance of the camera pose, including the map points' own
///     triangulation error (each correspondence carries its map point's covariance). Without a RANSAC consensus, the
///     refinement starts from the prediction.
///  4. Keyframes (local_map.hpp): a new one when the inliers fall under `keyframe_inlier_ratio`
///     of the inliers of the frame that made the newest keyframe, or the camera moved more than `keyframe_distance` /
///     `keyframe_angle_deg` from it, or (with fewer than `keyframe_min_inliers`) to keep tracking;
///     with `keep_richer_keyframes`, a full map does not evict a keyframe richer than the candidate.
///  5. Loss: fewer than `min_inliers` inliers. While lost, each frame is matched with the wide
///     radius around the last good pose (the motion model is reset to rest); success is a
///     relocalisation (the pose stays in the old map's frame). After `reinit_after` frames with
///     enough stereo features that still fail, the map is cleared and re-initialised at the last
///     good (or the caller's predicted) pose: `map_epoch` increments, so that a fusion filter
///     knows the pose stream restarted and must re-anchor. Black or featureless frames do not
///     count towards re-initialisation (they cannot relocalise anything).
///
/// Memory: everything is allocated in the constructor (map slab, correspondence and match
/// buffers, feature grid); `track` never allocates. Not thread-safe.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/vo/local_map.hpp"
#include "quadnav/vo/pose_solver.hpp"
#include "quadnav/vo/refine.hpp"
#include "quadnav/vo/types.hpp"

namespace quadnav::vo {

/// Tracker settings.
struct tracker_params {
  std::size_t max_features = 2000;  ///< frame features accepted per call
  std::size_t max_keyframes = 6;
  std::size_t max_points_per_keyframe = 800;
  double max_depth_baselines =
      40.0;  ///< map points up to this many baselines deep (ORB-SLAM's "close")
  std::size_t min_init_features = 40;  ///< stereo features needed to (re)initialise
  std::size_t min_inliers = 20;        ///< fewer after refinement: tracking is lost
  std::size_t min_matches = 30;        ///< fewer guided matches: retry with the wide radius
  double search_radius = 12.0;  ///< guided-matching radius at octave 0 (pixels), see search_focal
  /// With a value > 0 the radius grows with the focal length above this one (pixels):
  /// search_radius * max(1, f / search_focal) (a prediction error is an angle; its image is f
  /// times it). 0 (default): pixels as given. Measured (docs/vo.md, 2026-12-14): on a
  /// 1241x376 rig (f 757) it helps with retry_match_ratio 0 (ATE 2.40 -> 1.28 cm) but is worse
  /// than retry_match_ratio alone (0.73 against 0.54 cm; frame-skipped x2 2.24 against
  /// 0.61 cm), so it is off.
  double search_focal = 0.0;
  double wide_factor = 4.0;  ///< radius factor of the retry and of relocalisation
  /// The wide search is also retried (and kept when it gives at least as many inliers) when the
  /// first one matched fewer than this share of the previous frame's inliers: the
  /// constant-velocity model mispredicts the trot's periodic pitch and roll, the more so the
  /// lower the frame rate (docs/vo.md, "Data it has never seen"). 0: only below min_matches.
  double retry_match_ratio = 0.5;
  int max_hamming = 64;  ///< ORB-SLAM's TH_LOW 50 .. TH_HIGH 100
  /// Guided matching predicts each map point's pyramid octave from its distance now against
  /// its distance when it was created (ORB-SLAM's MapPoint::PredictScale) and searches the
  /// octaves next to that prediction, with the radius of the predicted octave. Off (default):
  /// the octave it was created at. Experimental (docs/vo.md, "The corner loss"): with
  /// keep_richer_keyframes it completes the corner route on day seed 23 and night seed 1, but
  /// it also lost held-out day seed 21 and drifts more on the synthetic corridor walk.
  bool scale_aware_matching = false;
  /// A full map does not evict a keyframe for a new one with fewer map points than the keyframe
  /// the culling rule would drop (that keyframe goes when it is stale instead). Off (default):
  /// a camera facing a bare wall replaces the whole map by keyframes of a dozen points each.
  /// Experimental, see scale_aware_matching.
  bool keep_richer_keyframes = false;
  double keyframe_inlier_ratio = 0.5;
  std::size_t keyframe_min_inliers = 80;
  double keyframe_distance = 0.3;  ///< metres from the reference keyframe
  double keyframe_angle_deg = 15.0;
  std::uint64_t stale_frames = 60;  ///< cull keyframes unmatched for this many tracked frames
  int reinit_after = 5;             ///< failed frames (with features) before re-initialising
  ransac_params ransac{};
  refine_params refine{};
};

/// Tracking state after a frame.
enum class tracking_state : std::uint8_t {
  not_initialized,  ///< no map yet (too few stereo features so far)
  tracking,         ///< the pose is valid
  lost,             ///< the pose is the last good one (or the prediction), not measured
};

/// What happened in this frame, for the fusion filter.
enum class track_event : std::uint8_t {
  none,
  initialized,    ///< first map: the pose stream starts (epoch 0)
  relocalized,    ///< tracking resumed in the same map after a loss (the frame is consistent)
  reinitialized,  ///< a new map after a loss: re-anchor (map_epoch incremented)
};

constexpr const char* to_string(tracking_state s) noexcept {
  return s == tracking_state::tracking ? "tracking"
         : s == tracking_state::lost   ? "lost"
                                       : "not_initialized";
}
constexpr const char* to_string(track_event e) noexcept {
  return e == track_event::initialized     ? "initialized"
         : e == track_event::relocalized   ? "relocalized"
         : e == track_event::reinitialized ? "reinitialized"
                                           : "none";
}

/// Milliseconds per stage of one track() call.
struct track_times {
  double predict = 0, match = 0, ransac = 0, refine = 0, map = 0, total = 0;
};

/// The per-frame output.
struct track_result {
  tracking_state state = tracking_state::not_initialized;
  track_event event = track_event::none;
  Eigen::Isometry3d world_T_cam = Eigen::Isometry3d::Identity();  ///< rectified left camera
  /// Covariance of (translation, rotation) of the camera-frame error of world_T_cam
  /// (types.hpp's delta); meaningful only while tracking.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
  std::size_t features = 0, stereo_features = 0, matches = 0, ransac_inliers = 0, inliers = 0;
  std::size_t map_points = 0, keyframes = 0;
  /// Median image distance (left camera, pixels) between the inliers' map points projected
  /// with the prediction and with the solved pose: how far off the prediction was (0 when
  /// not tracking).
  double prediction_px = 0;
  bool keyframe_inserted = false;
  /// The wide search was retried because the first one matched fewer than retry_match_ratio
  /// of the previous frame's inliers (not the retry below min_matches), and whether its
  /// solution was kept (else the narrow one stands).
  bool ratio_retry = false, ratio_retry_kept = false;
  std::uint32_t map_epoch = 0;
  track_times times{};
};

class stereo_tracker {
 public:
  static constexpr int cell = 16;  ///< feature-grid cell (pixels)

  /// Allocates every buffer. Check `init_status()` (a bad camera leaves the tracker unusable).
  stereo_tracker(const stereo_camera& cam, const tracker_params& p = {})
      : cam_(cam),
        p_(p),
        map_(p.max_keyframes, p.max_points_per_keyframe),
        corrs_(map_.max_points()),
        corr_point_(map_.max_points()),
        mask_(map_.max_points()),
        feat_best_(p.max_features),
        feat_dist_(p.max_features),
        cell_items_(p.max_features),
        kf_matches_(p.max_keyframes),
        pred_err_(map_.max_points()) {
    init_ = cam_.validate();
    if (init_.ok()) {
      base_radius_ = p_.search_radius *
                     (p_.search_focal > 0.0 ? std::max(1.0, cam_.f / p_.search_focal) : 1.0);
      gw_ = (cam_.width + cell - 1) / cell;
      gh_ = (cam_.height + cell - 1) / cell;
      cell_start_.assign(static_cast<std::size_t>(gw_ * gh_ + 1), 0u);
      cell_fill_.assign(static_cast<std::size_t>(gw_ * gh_), 0u);
    }
  }

  status init_status() const noexcept { return init_; }
  const stereo_camera& camera() const noexcept { return cam_; }
  const local_map& map() const noexcept { return map_; }
  tracking_state state() const noexcept { return state_; }
  std::uint32_t map_epoch() const noexcept { return epoch_; }

  /// The world pose of the first keyframe (default identity); call before the first frame.
  void set_initial_pose(const Eigen::Isometry3d& world_T_cam) noexcept { initial_ = world_T_cam; }

  /// Forgets the map and the motion (the next frame initialises).
  void reset() noexcept {
    map_.clear();
    state_ = tracking_state::not_initialized;
    have_prev_ = false;
    failed_ = 0;
  }

  /// Tracks one rectified stereo frame. `features`: left features with `ur` set for stereo
  /// matches (detail/stereo_rows.hpp or vo/stereo_match.hpp); at most max_features are used.
  /// `predicted_world_T_cam`: an optional external prediction (e.g. the IMU-propagated fused
  /// pose); null uses the motion model. Errors: the constructor's status, `out_of_order` for a
  /// timestamp not after the last one, `not_finite` for a non-finite timestamp or prediction;
  /// the state is then unchanged. Featureless frames are not errors (they are lost frames).
  /// No allocation.
  expected<track_result> track(double timestamp, span<const stereo_feature> features,
                               const Eigen::Isometry3d* predicted_world_T_cam = nullptr) noexcept {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    QUADNAV_TRY(init_);
    if (!std::isfinite(timestamp)) return status(errc::not_finite, "track: timestamp not finite");
    if (have_time_ && !(timestamp > last_time_))
      return status(errc::out_of_order, "track: the timestamp does not increase");
    if (predicted_world_T_cam != nullptr && !predicted_world_T_cam->matrix().allFinite())
      return status(errc::not_finite, "track: the prediction is not finite");
    have_time_ = true;
    last_time_ = timestamp;
    ++frame_;
    const span<const stereo_feature> feats =
        features.size() > p_.max_features ? features.first(p_.max_features) : features;

    track_result r;
    r.features = feats.size();
    for (const stereo_feature& f : feats) r.stereo_features += f.has_depth() ? 1u : 0u;
    r.map_epoch = epoch_;

    if (state_ == tracking_state::not_initialized) {
      const Eigen::Isometry3d world_T_cam =
          predicted_world_T_cam != nullptr ? *predicted_world_T_cam : initial_;
      if (r.stereo_features >= p_.min_init_features && start_map(world_T_cam, feats, timestamp)) {
        r.event = track_event::initialized;
        r.keyframe_inserted = true;
      }
      return finish(r, t0);
    }

    // 1. Prediction.
    Eigen::Isometry3d pred = last_cam_T_world_;
    if (predicted_world_T_cam != nullptr) {
      pred = predicted_world_T_cam->inverse();
    } else if (state_ == tracking_state::tracking && have_prev_) {
      pred = velocity_ * last_cam_T_world_;
    }
    const auto t1 = clock::now();
    r.times.predict = ms(t0, t1);

    // 2.-3. Match, solve, refine (wide radius when lost or short of matches).
    const bool was_lost = state_ == tracking_state::lost;
    bool ok = false;
    refine_result best{};
    if (r.stereo_features >= 3) {
      ok = solve(feats, pred, was_lost ? p_.wide_factor : 1.0, r, best, t1);
      if (!ok && !was_lost) {
        ok = solve(feats, pred, p_.wide_factor, r, best, t1);
      } else if (ok && !was_lost && p_.retry_match_ratio > 0.0 && p_.wide_factor > 1.0 &&
                 static_cast<double>(r.matches) <
                     p_.retry_match_ratio * static_cast<double>(last_inliers_)) {
        // Too few matches for what the last frame saw: the prediction was probably off by
        // more than the radius. Keep the wide solution unless it is poorer; then re-solve the
        // narrow one (RANSAC is seeded: the same result) so that the buffers match it.
        const refine_result narrow = best;
        const std::size_t narrow_matches = r.matches, narrow_ransac = r.ransac_inliers;
        refine_result wide{};
        const bool ok_wide = solve(feats, pred, p_.wide_factor, r, wide, clock::now());
        r.ratio_retry = true;
        if (ok_wide && wide.inliers >= narrow.inliers) {
          best = wide;
          r.ratio_retry_kept = true;
        } else {
          (void)solve(feats, pred, 1.0, r, best, clock::now());
          best = narrow;
          r.matches = narrow_matches;
          r.ransac_inliers = narrow_ransac;
        }
      }
    }

    const auto t4 = clock::now();
    if (ok) {
      const Eigen::Isometry3d cam_T_world = best.cam_T_world;
      if (state_ == tracking_state::tracking) {
        velocity_ = cam_T_world * last_cam_T_world_.inverse();
        have_prev_ = true;
      } else {
        velocity_ = Eigen::Isometry3d::Identity();
        have_prev_ = false;
        r.event = track_event::relocalized;
      }
      last_cam_T_world_ = cam_T_world;
      state_ = tracking_state::tracking;
      failed_ = 0;
      r.covariance = best.covariance;
      r.inliers = best.inliers;
      r.prediction_px = prediction_error_px(pred, cam_T_world);
      last_inliers_ = best.inliers;
      // Bookkeeping of matches per keyframe (for culling) and the keyframe decision.
      std::fill(kf_matches_.begin(), kf_matches_.end(), std::size_t{0});
      for (std::size_t i = 0; i < ncorr_; ++i)
        if (mask_[i]) ++kf_matches_[corr_point_[i] / map_.max_points_per_keyframe()];
      for (std::size_t s = 0; s < map_.max_keyframes(); ++s)
        map_.note_match(s, kf_matches_[s], frame_);
      (void)map_.cull_stale(frame_, p_.stale_frames);
      if (need_keyframe(cam_T_world, best.inliers) && !poorer_than_victim(feats)) {
        auto ins = map_.insert(cam_, cam_T_world, feats, timestamp, frame_,
                               p_.max_depth_baselines * cam_.baseline);
        r.keyframe_inserted = ins.has_value();
        if (r.keyframe_inserted) ref_inliers_ = best.inliers;
      }
    } else {
      // Lost: keep the last good pose (or follow the caller's prediction).
      if (predicted_world_T_cam != nullptr) last_cam_T_world_ = pred;
      state_ = tracking_state::lost;
      have_prev_ = false;
      velocity_ = Eigen::Isometry3d::Identity();
      if (r.stereo_features >= p_.min_init_features) ++failed_;
      if (failed_ >= p_.reinit_after) {
        map_.clear();
        if (start_map(last_cam_T_world_.inverse(), feats, timestamp)) {
          ++epoch_;
          r.event = track_event::reinitialized;
          r.keyframe_inserted = true;
          r.map_epoch = epoch_;
        }
      }
    }
    r.times.map = ms(t4, clock::now());
    return finish(r, t0);
  }

 private:
  static double ms(std::chrono::steady_clock::time_point a,
                   std::chrono::steady_clock::time_point b) noexcept {
    return std::chrono::duration<double, std::milli>(b - a).count();
  }

  track_result& finish(track_result& r, std::chrono::steady_clock::time_point t0) noexcept {
    r.state = state_;
    r.world_T_cam = last_cam_T_world_.inverse();
    r.map_points = map_.point_count();
    r.keyframes = map_.keyframe_count();
    r.times.total = ms(t0, std::chrono::steady_clock::now());
    return r;
  }

  bool start_map(const Eigen::Isometry3d& world_T_cam, span<const stereo_feature> feats,
                 double timestamp) noexcept {
    const Eigen::Isometry3d cam_T_world = world_T_cam.inverse();
    auto ins = map_.insert(cam_, cam_T_world, feats, timestamp, frame_,
                           p_.max_depth_baselines * cam_.baseline);
    if (!ins) return false;
    ref_inliers_ = map_.slot(*ins).count;
    last_inliers_ = 0;
    last_cam_T_world_ = cam_T_world;
    velocity_ = Eigen::Isometry3d::Identity();
    have_prev_ = false;
    state_ = tracking_state::tracking;
    failed_ = 0;
    return true;
  }

  bool need_keyframe(const Eigen::Isometry3d& cam_T_world, std::size_t inliers) const noexcept {
    const std::size_t ref = map_.newest();
    if (ref >= map_.max_keyframes()) return true;
    const keyframe& k = map_.slot(ref);
    const Eigen::Isometry3d rel = cam_T_world * k.cam_T_world.inverse();
    const double angle = so3_log(rel.linear()).norm() * 180.0 / 3.14159265358979323846;
    if (rel.translation().norm() > p_.keyframe_distance || angle > p_.keyframe_angle_deg)
      return true;
    if (inliers < p_.keyframe_min_inliers) return true;
    return static_cast<double>(inliers) <
           p_.keyframe_inlier_ratio * static_cast<double>(ref_inliers_);
  }

  /// Median over the current inliers of |project(pred x) - project(solved x)| (pixels).
  double prediction_error_px(const Eigen::Isometry3d& pred,
                             const Eigen::Isometry3d& solved) noexcept {
    std::size_t n = 0;
    for (std::size_t i = 0; i < ncorr_; ++i) {
      if (!mask_[i]) continue;
      const Eigen::Vector3d a = pred * corrs_[i].world, b = solved * corrs_[i].world;
      if (!(a.z() > 1e-9) || !(b.z() > 1e-9)) continue;
      const double du = cam_.f * (a.x() / a.z() - b.x() / b.z());
      const double dv = cam_.f * (a.y() / a.z() - b.y() / b.z());
      pred_err_[n++] = std::sqrt(du * du + dv * dv);
    }
    if (n == 0) return 0.0;
    const auto mid = pred_err_.begin() + static_cast<std::ptrdiff_t>(n / 2);
    std::nth_element(pred_err_.begin(), mid, pred_err_.begin() + static_cast<std::ptrdiff_t>(n));
    return *mid;
  }

  /// True when the map is full and the keyframe that insertion would cull holds more points
  /// than `feats` would give (keep_richer_keyframes).
  bool poorer_than_victim(span<const stereo_feature> feats) const noexcept {
    if (!p_.keep_richer_keyframes || map_.keyframe_count() < map_.max_keyframes()) return false;
    const std::size_t v = map_.victim();
    if (v >= map_.max_keyframes()) return false;
    const double max_depth = p_.max_depth_baselines * cam_.baseline;
    std::size_t usable = 0;
    Eigen::Vector3d x;
    for (const stereo_feature& f : feats)
      if (triangulate(cam_, f.u, f.v, f.ur, x) && x.z() <= max_depth) ++usable;
    return std::min(usable, map_.max_points_per_keyframe()) < map_.slot(v).count;
  }

  /// Buckets the features into the grid (counting sort; no allocation).
  void build_grid(span<const stereo_feature> feats) noexcept {
    std::fill(cell_start_.begin(), cell_start_.end(), 0u);
    for (const stereo_feature& f : feats)
      ++cell_start_[static_cast<std::size_t>(cell_of(f.u, f.v)) + 1];
    for (std::size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
    std::copy(cell_start_.begin(), cell_start_.end() - 1, cell_fill_.begin());
    for (std::size_t i = 0; i < feats.size(); ++i) {
      const std::size_t c = static_cast<std::size_t>(cell_of(feats[i].u, feats[i].v));
      cell_items_[cell_fill_[c]++] = static_cast<std::uint32_t>(i);
    }
  }
  int cell_of(float u, float v) const noexcept {
    const int cx = std::clamp(static_cast<int>(u) / cell, 0, gw_ - 1);
    const int cy = std::clamp(static_cast<int>(v) / cell, 0, gh_ - 1);
    return cy * gw_ + cx;
  }

  /// The octave at which a map point created at distance `mp.distance` on octave `mp.octave`
  /// appears at distance `dist`: octave + log(distance / dist) / log(scale), rounded (a point
  /// seen twice as close looks twice as large: log(2) / log(1.2) = 3.8 octaves up). Never below 0.
  int predicted_octave(const map_point& mp, double dist) const noexcept {
    if (!(mp.distance > 0.0f) || !(dist > 1e-6) || !(cam_.scale_factor > 1.0)) return mp.octave;
    const double o =
        static_cast<double>(mp.octave) +
        std::log(static_cast<double>(mp.distance) / dist) / std::log(cam_.scale_factor);
    return std::max(0, static_cast<int>(std::lround(std::clamp(o, -64.0, 64.0))));
  }

  /// Guided matching with radius factor `wide`, RANSAC and refinement. True on success.
  bool solve(span<const stereo_feature> feats, const Eigen::Isometry3d& pred, double wide,
             track_result& r, refine_result& out,
             std::chrono::steady_clock::time_point t_start) noexcept {
    using clock = std::chrono::steady_clock;
    build_grid(feats);
    const std::size_t nf = feats.size();
    constexpr std::uint32_t none = std::numeric_limits<std::uint32_t>::max();
    std::fill(feat_best_.begin(), feat_best_.begin() + static_cast<std::ptrdiff_t>(nf), none);
    std::fill(feat_dist_.begin(), feat_dist_.begin() + static_cast<std::ptrdiff_t>(nf), 256);
    const std::size_t per = map_.max_points_per_keyframe();
    for (std::size_t s = 0; s < map_.max_keyframes(); ++s) {
      if (!map_.slot(s).used) continue;
      const span<const map_point> pts = map_.points(s);
      for (std::size_t i = 0; i < pts.size(); ++i) {
        const map_point& mp = pts[i];
        const Eigen::Vector3d x = pred * mp.world;
        double u, v, ur;
        if (!project_stereo(cam_, x, u, v, ur)) continue;
        if (u < 0 || v < 0 || u >= cam_.width || v >= cam_.height) continue;
        const int oct = p_.scale_aware_matching ? predicted_octave(mp, x.norm()) : mp.octave;
        const double radius = wide * base_radius_ * cam_.sigma(oct) / cam_.sigma_px;
        const int c0 = std::max(0, static_cast<int>((u - radius) / cell));
        const int c1 = std::min(gw_ - 1, static_cast<int>((u + radius) / cell));
        const int r0 = std::max(0, static_cast<int>((v - radius) / cell));
        const int r1 = std::min(gh_ - 1, static_cast<int>((v + radius) / cell));
        int best = p_.max_hamming + 1;
        std::uint32_t best_j = none;
        for (int cy = r0; cy <= r1; ++cy) {
          for (int cx = c0; cx <= c1; ++cx) {
            const std::size_t c = static_cast<std::size_t>(cy * gw_ + cx);
            for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
              const std::uint32_t j = cell_items_[k];
              const stereo_feature& f = feats[j];
              const double du = static_cast<double>(f.u) - u, dv = static_cast<double>(f.v) - v;
              if (du * du + dv * dv > radius * radius) continue;
              if (std::abs(f.octave - oct) > 1) continue;
              // A stereo feature must agree on the disparity too (within the radius).
              if (f.has_depth() && std::abs(static_cast<double>(f.u - f.ur) - (u - ur)) > radius)
                continue;
              const int h = hamming256(mp.desc, f.desc);
              if (h < best) {
                best = h;
                best_j = j;
              }
            }
          }
        }
        if (best_j != none && best < feat_dist_[best_j]) {
          feat_dist_[best_j] = best;
          feat_best_[best_j] = static_cast<std::uint32_t>(s * per + i);
        }
      }
    }
    // Correspondences from the features that kept a map point.
    ncorr_ = 0;
    for (std::size_t j = 0; j < nf; ++j) {
      if (feat_best_[j] == none) continue;
      const stereo_feature& f = feats[j];
      const std::size_t gi = feat_best_[j];
      const map_point& mp = map_.points(gi / per)[gi % per];
      correspondence& c = corrs_[ncorr_];
      c.world = mp.world;
      c.u = f.u;
      c.v = f.v;
      c.ur = f.ur;
      c.sigma = cam_.sigma(f.octave);
      c.world_cov = mp.cov;
      if (!(f.has_depth() && triangulate(cam_, f.u, f.v, f.ur, c.cam))) {
        c.ur = -1;
        c.cam = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
      }
      corr_point_[ncorr_] = gi;
      ++ncorr_;
    }
    r.matches = ncorr_;
    const auto t2 = clock::now();
    r.times.match += ms(t_start, t2);
    if (ncorr_ < std::max<std::size_t>(p_.min_inliers, 6)) return false;
    if (ncorr_ < p_.min_matches && wide <= 1.0) return false;

    const span<const correspondence> cs(corrs_.data(), ncorr_);
    const span<std::uint8_t> ms_(mask_.data(), ncorr_);
    Eigen::Isometry3d init = pred;
    ransac_params rp = p_.ransac;
    rp.min_inliers = p_.min_inliers;
    auto rs = ransac_pose(cam_, cs, ms_, rp);
    const auto t3 = clock::now();
    r.times.ransac += ms(t2, t3);
    if (rs) {
      init = rs->cam_T_world;
      r.ransac_inliers = rs->inliers;
    } else {
      std::fill(ms_.begin(), ms_.end(), std::uint8_t{1});
      r.ransac_inliers = 0;
    }
    refine_params fp = p_.refine;
    fp.min_inliers = p_.min_inliers;
    auto rf = refine_pose(cam_, init, cs, ms_, fp);
    r.times.refine += ms(t3, clock::now());
    if (!rf || rf->inliers < p_.min_inliers) {
      std::fill(ms_.begin(), ms_.end(), std::uint8_t{0});
      return false;
    }
    out = *rf;
    return true;
  }

  stereo_camera cam_;
  tracker_params p_;
  status init_{};
  local_map map_;
  std::vector<correspondence> corrs_;
  std::vector<std::size_t> corr_point_;
  std::vector<std::uint8_t> mask_;
  std::vector<std::uint32_t> feat_best_;
  std::vector<int> feat_dist_;
  std::vector<std::uint32_t> cell_items_;
  std::vector<std::uint32_t> cell_start_, cell_fill_;
  std::vector<std::size_t> kf_matches_;
  std::vector<double> pred_err_;
  int gw_ = 0, gh_ = 0;
  double base_radius_ = 0;  ///< search_radius scaled by the focal length (search_focal)
  std::size_t ncorr_ = 0;
  std::size_t ref_inliers_ = 0;   ///< inliers of the frame that made the newest keyframe
  std::size_t last_inliers_ = 0;  ///< inliers of the last tracked frame
  tracking_state state_ = tracking_state::not_initialized;
  Eigen::Isometry3d last_cam_T_world_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d velocity_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d initial_ = Eigen::Isometry3d::Identity();
  bool have_prev_ = false, have_time_ = false;
  double last_time_ = 0;
  std::uint64_t frame_ = 0;
  int failed_ = 0;
  std::uint32_t epoch_ = 0;
};

}  // namespace quadnav::vo
