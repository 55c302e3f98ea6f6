/// @file
/// A small local map of stereo keyframes with bounded capacity.
///
/// Each keyframe keeps its pose and the world positions and descriptors of its stereo
/// features (triangulated at insertion, up to `max_depth`), in a fixed slot of a slab allocated
/// at construction: memory is `max_keyframes * max_points_per_keyframe` points, whatever the
/// sequence length. Insertion into a full map first culls one keyframe by the bounded rule
/// below; the newest keyframe (the tracker's reference) is never culled.
///
/// Culling rule: the keyframe with the fewest points matched in the last tracked frame
/// (`note_match`), ties broken by age (oldest first). A keyframe none of whose points has been
/// matched for `stale_frames` tracked frames is culled by `cull_stale()` as well.
/// Points of different keyframes may describe the same landmark; the tracker assigns each frame
/// feature to one map point only (docs/vo.md). No allocation after construction.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/vo/types.hpp"

namespace quadnav::vo {

/// A map point: a world position, the descriptor and octave of the feature that created it.
struct map_point {
  Eigen::Vector3d world = Eigen::Vector3d::Zero();
  std::uint8_t desc[32] = {};
  int octave = 0;
  /// Covariance of `world` (m^2): the stereo triangulation error of the creating feature
  /// (types.hpp's triangulation_covariance at its octave's sigma), rotated into the world frame.
  /// The creating keyframe's own pose error is not in it (docs/vo.md).
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  /// Distance (m) from the creating keyframe's camera centre (for the scale prediction).
  float distance = 0.0f;
};

/// A keyframe: its pose and the slot range of its points.
struct keyframe {
  Eigen::Isometry3d cam_T_world = Eigen::Isometry3d::Identity();
  double timestamp = 0;
  std::uint64_t id = 0;          ///< increasing insertion number
  std::size_t count = 0;         ///< points in its slot
  std::size_t matched_last = 0;  ///< points matched in the last tracked frame
  std::uint64_t last_matched_frame = 0;
  bool used = false;
};

class local_map {
 public:
  /// Allocates the slab (set-up time).
  local_map(std::size_t max_keyframes = 6, std::size_t max_points_per_keyframe = 600)
      : max_kf_(max_keyframes < 2 ? 2 : max_keyframes),
        per_kf_(max_points_per_keyframe < 8 ? 8 : max_points_per_keyframe),
        kfs_(max_kf_),
        points_(max_kf_ * per_kf_) {}

  std::size_t max_keyframes() const noexcept { return max_kf_; }
  std::size_t max_points_per_keyframe() const noexcept { return per_kf_; }
  std::size_t max_points() const noexcept { return points_.size(); }
  std::size_t keyframe_count() const noexcept {
    std::size_t n = 0;
    for (const keyframe& k : kfs_) n += k.used ? 1u : 0u;
    return n;
  }
  std::size_t point_count() const noexcept {
    std::size_t n = 0;
    for (const keyframe& k : kfs_) n += k.used ? k.count : 0u;
    return n;
  }
  /// Slot `s` (0 <= s < max_keyframes()); check `used`.
  const keyframe& slot(std::size_t s) const noexcept { return kfs_[s]; }
  /// The points of slot `s`.
  span<const map_point> points(std::size_t s) const noexcept {
    return span<const map_point>(points_.data() + s * per_kf_, kfs_[s].count);
  }
  /// The slot of the newest keyframe, or max_keyframes() when the map is empty.
  std::size_t newest() const noexcept {
    std::size_t best = max_kf_;
    for (std::size_t s = 0; s < max_kf_; ++s)
      if (kfs_[s].used && (best == max_kf_ || kfs_[s].id > kfs_[best].id)) best = s;
    return best;
  }

  /// Removes every keyframe (re-initialisation).
  void clear() noexcept {
    for (keyframe& k : kfs_) k = keyframe{};
  }

  /// Records that `matched` points of slot `s` were matched in tracked frame `frame`.
  void note_match(std::size_t s, std::size_t matched, std::uint64_t frame) noexcept {
    if (s >= max_kf_ || !kfs_[s].used) return;
    kfs_[s].matched_last = matched;
    if (matched > 0) kfs_[s].last_matched_frame = frame;
  }

  /// Culls keyframes (not the newest) whose points were last matched more than `stale_frames`
  /// tracked frames before `frame`. Returns how many were removed.
  std::size_t cull_stale(std::uint64_t frame, std::uint64_t stale_frames) noexcept {
    const std::size_t keep = newest();
    std::size_t removed = 0;
    for (std::size_t s = 0; s < max_kf_; ++s) {
      if (!kfs_[s].used || s == keep) continue;
      if (frame > kfs_[s].last_matched_frame + stale_frames) {
        kfs_[s] = keyframe{};
        ++removed;
      }
    }
    return removed;
  }

  /// Inserts a keyframe at cam_T_world from the stereo features of a frame (those with
  /// `has_depth()` and a depth in (0, max_depth]), up to max_points_per_keyframe() of them in
  /// input order. Culls one keyframe first when the map is full. Returns the slot.
  /// Errors: `invalid_argument` for a bad camera or pose, `empty_input` when no feature has a
  /// usable depth (the map is then unchanged). No allocation.
  expected<std::size_t> insert(const stereo_camera& cam, const Eigen::Isometry3d& cam_T_world,
                               span<const stereo_feature> features, double timestamp,
                               std::uint64_t frame, double max_depth) noexcept {
    QUADNAV_TRY(cam.validate());
    if (!cam_T_world.matrix().allFinite())
      return status(errc::invalid_argument, "local_map::insert: the pose is not finite");
    std::size_t usable = 0;
    Eigen::Vector3d x;
    for (const stereo_feature& f : features)
      if (triangulate(cam, f.u, f.v, f.ur, x) && x.z() <= max_depth) ++usable;
    if (usable == 0) return status(errc::empty_input, "local_map::insert: no stereo feature");
    std::size_t s = max_kf_;
    for (std::size_t i = 0; i < max_kf_ && s == max_kf_; ++i)
      if (!kfs_[i].used) s = i;
    if (s == max_kf_) s = cull_one();
    const Eigen::Isometry3d world_T_cam = cam_T_world.inverse();
    keyframe& k = kfs_[s];
    k = keyframe{};
    k.used = true;
    k.cam_T_world = cam_T_world;
    k.timestamp = timestamp;
    k.id = next_id_++;
    k.last_matched_frame = frame;
    map_point* out = points_.data() + s * per_kf_;
    for (const stereo_feature& f : features) {
      if (k.count == per_kf_) break;
      if (!triangulate(cam, f.u, f.v, f.ur, x) || x.z() > max_depth) continue;
      map_point& p = out[k.count++];
      p.world = world_T_cam * x;
      p.distance = static_cast<float>(x.norm());
      const Eigen::Matrix3d& R = world_T_cam.linear();
      p.cov =
          R * triangulation_covariance(cam, f.u, f.v, f.ur, cam.sigma(f.octave)) * R.transpose();
      for (int b = 0; b < 32; ++b) p.desc[b] = f.desc[b];
      p.octave = f.octave;
    }
    k.matched_last = k.count;
    return s;
  }

 private:
  /// The culling rule of the file comment; the map is full, so a victim exists.
  std::size_t cull_one() noexcept {
    const std::size_t v = victim();
    kfs_[v] = keyframe{};
    return v;
  }

  std::size_t max_kf_, per_kf_;
  std::vector<keyframe> kfs_;
  std::vector<map_point> points_;
  std::uint64_t next_id_ = 1;

 public:
  /// The slot the culling rule would drop next (used keyframes only, never the newest), or
  /// max_keyframes() when there is none.
  std::size_t victim() const noexcept {
    const std::size_t keep = newest();
    std::size_t best = max_kf_;
    for (std::size_t s = 0; s < max_kf_; ++s) {
      if (s == keep || !kfs_[s].used) continue;
      if (best == max_kf_ || kfs_[s].matched_last < kfs_[best].matched_last ||
          (kfs_[s].matched_last == kfs_[best].matched_last && kfs_[s].id < kfs_[best].id))
        best = s;
    }
    return best;
  }
};

}  // namespace quadnav::vo
