/// @file
/// Stereo matching of ORB features on rectified images, and triangulation with its uncertainty.
///
/// The method is ORB-SLAM's stereo frame (Mur-Artal and Tardos, IEEE T-RO 2017, section III-A;
/// `Frame::ComputeStereoMatches` of ORB-SLAM2), written from its description:
///  1. a right keypoint is a candidate for a left one when its row is within
///     `band * scale(octave_right)` pixels, its octave within one of the left octave, and its
///     disparity d = u_L - u_R in [min_disparity, max_disparity];
///  2. the candidate with the smallest Hamming distance wins if the distance is at most
///     `max_descriptor_distance`;
///  3. sub-pixel refinement on the left keypoint's pyramid level: the 11x11 left patch is slid
///     along the right row within +-`search_radius` pixels, and a parabola through the best
///     score and its two neighbours gives the sub-pixel shift (rejected when the best is on the
///     window's edge or the shift exceeds one pixel). ORB-SLAM scores with the SAD of
///     centre-subtracted patches; a parabola through a SAD (V-shaped near its minimum) is biased
///     towards the integer shift, by up to half a level pixel (the tests measured a 0.25-0.29 px
///     median error with it), so the score here is the zero-mean SSD,
///     sum(e^2) - (sum e)^2 / n with e = L - R, which is locally quadratic;
///  4. matches whose (ORB-SLAM) SAD at the best shift exceeds `sad_outlier_factor` times the
///     median SAD are dropped.
///
/// Triangulation (rectified pinhole, baseline b, focal f, centre (cx, cy)):
/// Z = f b / d, X = (u_L - cx) Z / f, Y = (v_L - cy) Z / f. The covariance propagates
/// independent Gaussian errors of u_L, v_L and u_R, with standard deviation
/// `pixel_sigma * scale(octave)` (ORB-SLAM's level sigma), through the exact Jacobian of
/// (X, Y, Z) with respect to (u_L, v_L, u_R); to first order sigma_Z = sqrt(2) sigma Z^2 / (f b).
///
/// Memory: the matcher allocates its work arrays at construction for `capacity` keypoints per
/// image; match() never allocates.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include <Eigen/Core>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/features/orb.hpp"
#include "quadnav/image/view.hpp"

namespace quadnav::vo {

/// A rectified stereo rig: shared intrinsics and the baseline (camera 1 at +baseline along x).
struct stereo_rig {
  float f = 0.0f, cx = 0.0f, cy = 0.0f;
  float baseline = 0.0f;  ///< metres, > 0
};

/// Tuning of stereo_matcher (defaults are ORB-SLAM2's).
struct stereo_match_params {
  float band = 2.0f;                 ///< row band half-width, in pixels of the right octave
  float min_disparity = 0.0f;        ///< pixels
  float max_disparity = -1.0f;       ///< pixels; < 0: f (depths down to one baseline, ORB-SLAM)
  int max_descriptor_distance = 75;  ///< Hamming, (TH_HIGH + TH_LOW) / 2 of ORB-SLAM
  int patch_half = 5;                ///< 11x11 patch (1..15)
  int search_radius = 5;             ///< +-5 pixel search on the level (1..32)
  float sad_outlier_factor = 2.1f;   ///< 1.5 * 1.4 in ORB-SLAM
  float pixel_sigma = 1.0f;          ///< keypoint position sigma on level 0, pixels
};

/// Pyramid levels of one image, as the ORB extractor built them (views stay owned by it).
struct pyramid_ref {
  static constexpr int max_levels = 16;
  int levels = 0;
  const_gray8_view level[max_levels];
  float scale[max_levels] = {};

  /// The pyramid of the last frame of an orb_extractor (or anything with levels(), level(l) and
  /// scale(l)).
  template <class Extractor>
  static pyramid_ref of(const Extractor& e) noexcept {
    pyramid_ref p;
    p.levels = std::min(e.levels(), max_levels);
    for (int l = 0; l < p.levels; ++l) {
      p.level[l] = e.level(l);
      p.scale[l] = e.scale(l);
    }
    return p;
  }
};

/// The stereo result for one left keypoint.
struct stereo_match {
  std::int32_t right = -1;   ///< matched right keypoint, or -1
  float u_right = -1.0f;     ///< refined right column (level-0 pixels)
  float disparity = 0.0f;    ///< u_left - u_right
  float depth = 0.0f;        ///< Z in the rectified left camera (metres)
  float depth_sigma = 0.0f;  ///< standard deviation of Z (metres)
  int descriptor_distance = 0;
  int sad = 0;
  Eigen::Vector3f point = Eigen::Vector3f::Zero();  ///< (X, Y, Z) in the rectified left camera
  Eigen::Matrix3f covariance = Eigen::Matrix3f::Zero();
  bool valid() const noexcept { return right >= 0; }
};

/// Hamming distance of two 256-bit descriptors.
inline int hamming(const features::orb_descriptor& a, const features::orb_descriptor& b) noexcept {
  int d = 0;
  for (int i = 0; i < 4; ++i) {
    std::uint64_t x, y;
    std::memcpy(&x, a.bytes + 8 * i, 8);
    std::memcpy(&y, b.bytes + 8 * i, 8);
    d += __builtin_popcountll(x ^ y);
  }
  return d;
}

/// Triangulates a rectified match and propagates pixel noise (see the file comment).
/// `sigma`: standard deviation of each of u_L, v_L, u_R in pixels. Returns false for d <= 0.
template <class Scalar>
bool triangulate(const stereo_rig& rig, Scalar u_left, Scalar v_left, Scalar u_right, Scalar sigma,
                 Eigen::Matrix<Scalar, 3, 1>& point,
                 Eigen::Matrix<Scalar, 3, 3>* covariance = nullptr) noexcept {
  const Scalar d = u_left - u_right;
  if (!(d > Scalar(0))) return false;
  const Scalar f = Scalar(rig.f), b = Scalar(rig.baseline);
  const Scalar xl = u_left - Scalar(rig.cx), yl = v_left - Scalar(rig.cy);
  const Scalar Z = f * b / d;
  point = Eigen::Matrix<Scalar, 3, 1>(xl * b / d, yl * b / d, Z);
  if (covariance != nullptr) {
    const Scalar bd = b / d, bdd = b / (d * d);
    Eigen::Matrix<Scalar, 3, 3> J;            // columns: u_L, v_L, u_R
    J << bd - xl * bdd, Scalar(0), xl * bdd,  //
        -yl * bdd, bd, yl * bdd,              //
        -f * bdd, Scalar(0), f * bdd;
    *covariance = (sigma * sigma) * (J * J.transpose());
  }
  return true;
}

/// ORB stereo matcher along rectified rows (see the file comment).
class stereo_matcher {
 public:
  /// `capacity`: the most keypoints either image will have (e.g. orb max_keypoints()).
  /// Allocates the work arrays.
  explicit stereo_matcher(std::size_t capacity, const stereo_match_params& p = {})
      : params_(p), order_(capacity), keys_(capacity), sads_(capacity) {}

  const stereo_match_params& params() const noexcept { return params_; }
  std::size_t capacity() const noexcept { return order_.size(); }

  /// Matches `left` keypoints (with descriptors) against `right` ones on rectified images whose
  /// pyramids are `lp`/`rp`, writing one stereo_match per left keypoint into `out` (size >=
  /// left.size()). Returns the number of valid matches. Errors (outputs untouched): more
  /// keypoints than the capacity, mismatched spans, an invalid rig or parameters, pyramids
  /// with fewer levels than a keypoint's octave. Never allocates.
  expected<std::size_t> match(const stereo_rig& rig, span<const features::orb_keypoint> left,
                              span<const features::orb_descriptor> left_desc,
                              span<const features::orb_keypoint> right,
                              span<const features::orb_descriptor> right_desc,
                              const pyramid_ref& lp, const pyramid_ref& rp,
                              span<stereo_match> out) noexcept {
    QUADNAV_TRY(check(rig, left, left_desc, right, right_desc, lp, rp, out));
    const float max_d = params_.max_disparity >= 0.0f ? params_.max_disparity : rig.f;
    const float min_d = params_.min_disparity;
    // Right keypoints sorted by row (indices into `right`).
    const std::size_t nr = right.size();
    for (std::size_t i = 0; i < nr; ++i) order_[i] = static_cast<std::int32_t>(i);
    std::sort(order_.begin(), order_.begin() + static_cast<std::ptrdiff_t>(nr),
              [&](std::int32_t a, std::int32_t b) {
                return right[static_cast<std::size_t>(a)].y < right[static_cast<std::size_t>(b)].y;
              });
    for (std::size_t i = 0; i < nr; ++i) keys_[i] = right[static_cast<std::size_t>(order_[i])].y;
    float max_band = 0.0f;
    for (int l = 0; l < rp.levels; ++l) max_band = std::max(max_band, params_.band * rp.scale[l]);

    std::size_t n_sad = 0;
    for (std::size_t i = 0; i < left.size(); ++i) {
      stereo_match& m = out[i];
      m = stereo_match{};
      const features::orb_keypoint& kl = left[i];
      const float* lo = std::lower_bound(keys_.data(), keys_.data() + nr, kl.y - max_band);
      const float* hi = std::upper_bound(keys_.data(), keys_.data() + nr, kl.y + max_band);
      int best = params_.max_descriptor_distance + 1;
      std::int32_t best_j = -1;
      for (const float* k = lo; k != hi; ++k) {
        const std::int32_t j = order_[static_cast<std::size_t>(k - keys_.data())];
        const features::orb_keypoint& kr = right[static_cast<std::size_t>(j)];
        if (kr.octave < kl.octave - 1 || kr.octave > kl.octave + 1) continue;
        if (std::abs(kr.y - kl.y) > params_.band * rp.scale[kr.octave]) continue;
        const float d = kl.x - kr.x;
        if (d < min_d || d > max_d) continue;
        const int dist = hamming(left_desc[i], right_desc[static_cast<std::size_t>(j)]);
        if (dist < best) {
          best = dist;
          best_j = j;
        }
      }
      if (best_j < 0) continue;
      float u_r = 0.0f;
      int sad = 0;
      if (!refine(kl, right[static_cast<std::size_t>(best_j)], lp, rp, u_r, sad)) continue;
      float d = kl.x - u_r;
      if (d < min_d || d >= max_d) continue;
      if (d <= 0.0f) {  // ORB-SLAM keeps a zero-disparity match as "very far"
        d = 0.01f;
        u_r = kl.x - d;
      }
      m.right = best_j;
      m.u_right = u_r;
      m.disparity = d;
      m.descriptor_distance = best;
      m.sad = sad;
      const float sigma = params_.pixel_sigma * lp.scale[kl.octave];
      triangulate<float>(rig, kl.x, kl.y, u_r, sigma, m.point, &m.covariance);
      m.depth = m.point.z();
      m.depth_sigma = std::sqrt(std::max(0.0f, m.covariance(2, 2)));
      sads_[n_sad++] = sad;
    }
    // Drop matches whose SAD is far above the median.
    std::size_t count = 0;
    if (n_sad > 0) {
      std::nth_element(sads_.begin(), sads_.begin() + static_cast<std::ptrdiff_t>(n_sad / 2),
                       sads_.begin() + static_cast<std::ptrdiff_t>(n_sad));
      const float th = params_.sad_outlier_factor * static_cast<float>(sads_[n_sad / 2]);
      for (std::size_t i = 0; i < left.size(); ++i) {
        if (!out[i].valid()) continue;
        if (static_cast<float>(out[i].sad) > th) {
          out[i] = stereo_match{};
        } else {
          ++count;
        }
      }
    }
    return count;
  }

 private:
  status check(const stereo_rig& rig, span<const features::orb_keypoint> left,
               span<const features::orb_descriptor> left_desc,
               span<const features::orb_keypoint> right,
               span<const features::orb_descriptor> right_desc, const pyramid_ref& lp,
               const pyramid_ref& rp, span<stereo_match> out) const noexcept {
    if (!(rig.f > 0.0f && rig.baseline > 0.0f) || !std::isfinite(rig.cx) ||
        !std::isfinite(rig.cy) || !std::isfinite(rig.f) || !std::isfinite(rig.baseline)) {
      return status(errc::invalid_argument, "stereo_matcher: f and baseline must be positive");
    }
    if (left.size() > capacity() || right.size() > capacity()) {
      return status(errc::capacity_exceeded, "stereo_matcher: more keypoints than the capacity");
    }
    if (left_desc.size() < left.size() || right_desc.size() < right.size() ||
        out.size() < left.size()) {
      return status(errc::bad_size, "stereo_matcher: descriptor or output spans too short");
    }
    if (params_.patch_half < 1 || params_.patch_half > 15 || params_.search_radius < 1 ||
        params_.search_radius > 32 || !(params_.band >= 0.0f) || !(params_.pixel_sigma > 0.0f) ||
        !(params_.sad_outlier_factor > 0.0f)) {
      return status(errc::invalid_argument, "stereo_matcher: bad parameters");
    }
    if (lp.levels < 1 || rp.levels < 1 || lp.levels > pyramid_ref::max_levels ||
        rp.levels > pyramid_ref::max_levels) {
      return status(errc::invalid_argument, "stereo_matcher: empty pyramid");
    }
    for (int l = 0; l < lp.levels; ++l) QUADNAV_TRY(lp.level[l].validate());
    for (int l = 0; l < rp.levels; ++l) QUADNAV_TRY(rp.level[l].validate());
    for (const auto& k : left) {
      if (k.octave < 0 || k.octave >= lp.levels || k.octave >= rp.levels) {
        return status(errc::invalid_argument,
                      "stereo_matcher: keypoint octave outside the pyramid");
      }
      if (!std::isfinite(k.x) || !std::isfinite(k.y)) {
        return status(errc::not_finite, "stereo_matcher: keypoint position not finite");
      }
    }
    for (const auto& k : right) {
      if (k.octave < 0 || k.octave >= rp.levels) {
        return status(errc::invalid_argument,
                      "stereo_matcher: keypoint octave outside the pyramid");
      }
      if (!std::isfinite(k.x) || !std::isfinite(k.y)) {
        return status(errc::not_finite, "stereo_matcher: keypoint position not finite");
      }
    }
    return status::success();
  }

  /// Scores of the (2w+1)^2 patch at shifts -r..r: ORB-SLAM's centre-subtracted SAD and the
  /// zero-mean SSD. `W` > 0 fixes the half-width at compile time (else `w_runtime`).
  template <int W>
  static void patch_scores(const_gray8_view L, const_gray8_view R, int ul, int vl, int ur0, int r,
                           int* sad, double* zssd, int w_runtime = W) noexcept {
    const int w = W > 0 ? W : w_runtime;
    const int side = 2 * w + 1;
    const double n = static_cast<double>(side * side);
    const int cl = L(ul, vl);
    for (int s = -r; s <= r; ++s) {
      const int c0 = cl - R(ur0 + s, vl);
      int acc = 0, se = 0, se2 = 0;
      for (int y = -w; y <= w; ++y) {
        const std::uint8_t* pl = L.row(vl + y) + ul - w;
        const std::uint8_t* pr = R.row(vl + y) + ur0 + s - w;
        for (int x = 0; x < side; ++x) {
          const int e = pl[x] - pr[x];
          acc += std::abs(e - c0);
          se += e;
          se2 += e * e;
        }
      }
      sad[s + r] = acc;
      zssd[s + r] =
          static_cast<double>(se2) - static_cast<double>(se) * static_cast<double>(se) / n;
    }
  }

  /// Sub-pixel refinement on the left keypoint's level; see step 3 of the file comment.
  bool refine(const features::orb_keypoint& kl, const features::orb_keypoint& kr,
              const pyramid_ref& lp, const pyramid_ref& rp, float& u_right,
              int& best_sad) const noexcept {
    const int oct = kl.octave;
    const float inv = 1.0f / lp.scale[oct];
    const const_gray8_view L = lp.level[oct], R = rp.level[oct];
    const int w = params_.patch_half, r = params_.search_radius;
    const int ul = static_cast<int>(std::lround(kl.x * inv));
    const int vl = static_cast<int>(std::lround(kl.y * inv));
    const int ur0 = static_cast<int>(std::lround(kr.x * inv));
    if (vl - w < 0 || vl + w >= L.height() || vl + w >= R.height()) return false;
    if (ul - w < 0 || ul + w >= L.width()) return false;
    if (ur0 - r - w < 0 || ur0 + r + w >= R.width()) return false;
    int sad[2 * 32 + 1];
    double zssd[2 * 32 + 1];
    if (w == 5) {
      patch_scores<5>(L, R, ul, vl, ur0, r, sad, zssd);  // the default: a fixed-size inner loop
    } else {
      patch_scores<0>(L, R, ul, vl, ur0, r, sad, zssd, w);
    }
    int best = 0;
    for (int k = 1; k <= 2 * r; ++k)
      if (zssd[k] < zssd[best]) best = k;
    if (best == 0 || best == 2 * r) return false;
    const double d1 = zssd[best - 1], d2 = zssd[best], d3 = zssd[best + 1];
    const double den = 2.0 * (d1 + d3 - 2.0 * d2);
    if (!(den > 0.0)) return false;
    const double delta = (d1 - d3) / den;
    if (delta < -1.0 || delta > 1.0) return false;
    u_right = lp.scale[oct] * (static_cast<float>(ur0 + best - r) + static_cast<float>(delta));
    best_sad = sad[best];
    return true;
  }

  stereo_match_params params_;
  std::vector<std::int32_t> order_;
  std::vector<float> keys_;
  std::vector<int> sads_;
};

}  // namespace quadnav::vo
