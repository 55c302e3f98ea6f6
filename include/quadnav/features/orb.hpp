/// @file
/// The ORB extractor: ORB-SLAM2/3-compatible oriented FAST + rBRIEF features (Rublee et al.,
/// ICCV 2011; Mur-Artal and Tardos, T-RO 2017), with the enhancement, pyramid kernel and corner
/// detector as compile-time policies, and an allocation-free per-frame path.
///
/// Per frame: the enhancement policy writes pyramid level 0 from the input; the pyramid kernel
/// builds levels 1..L-1 (each `scale` times smaller); on each level FAST-9 scores are computed on
/// [19, w-19) x [19, h-19) (ORB-SLAM's 19-pixel edge minus its 3-pixel FAST border, plus that
/// border), corners are the 3x3 strict local maxima with score >= `ini_threshold`, or
/// >= `min_threshold` in the ~30-pixel cells with no corner at `ini_threshold`; of the level's
/// budget (`n (1 - 1/s) / (1 - 1/s^L)` times `1/s^l`, ORB-SLAM's geometric series) the share
/// `orb_params::spread` is placed by adaptive non-maximal suppression among the strongest
/// corners (or by ORB-SLAM's quadtree, one keypoint per node: `orb_params::spread_by`), and the
/// strongest remaining corners fill the rest; the angle is the intensity centroid over the circular 31-pixel patch;
/// the windows that rBRIEF reads are blurred (7x7, sigma 2) and rBRIEF computed on them. Each
/// pyramid level is built right before it is processed.
/// Keypoints are reported in level-0 pixels (level coordinates times `scale^l`) with octave,
/// size `31 scale^l`, angle in degrees and the FAST score as response, as ORB-SLAM reports them
/// (except that ORB-SLAM truncates the size to an integer, as the drop-in in opencv.hpp does).
///
/// Deliberate differences from ORB-SLAM2's ORBextractor (docs/features.md measures them):
/// non-maximum suppression runs over the whole level rather than inside each cell (no duplicate
/// corners on cell seams); the quadtree breaks ties deterministically; the node's keypoint is
/// chosen by `orb_params::retain` (ORB-SLAM's largest FAST score by default); only part of the
/// budget is spread, by ANMS rather than the quadtree (`spread_by = quadtree, spread = 1,
/// oversample = 1` restores ORB-SLAM's rule); the
/// pyramid and blur are quadnav's fixed-point kernels (within 1-2 grey levels of OpenCV's).
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <utility>
#include <vector>

#include "quadnav/simd/backend.hpp"

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/features/backend.hpp"
#include "quadnav/features/detail/anms.hpp"
#include "quadnav/features/detail/blur_avx512.hpp"
#include "quadnav/features/detail/maxima.hpp"
#include "quadnav/features/detail/orientation.hpp"
#include "quadnav/features/detail/quadtree.hpp"
#include "quadnav/features/detail/rbrief.hpp"
#include "quadnav/features/detail/subpixel.hpp"
#include "quadnav/features/fast.hpp"
#include "quadnav/image/blur.hpp"
#include "quadnav/image/enhance.hpp"
#include "quadnav/image/pyramid.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::features {

/// How the quadtree picks the keypoint of a node.
enum class retain_rule : std::uint8_t {
  orbslam,   ///< the largest FAST score (ORB-SLAM2/3)
  contrast,  ///< the largest FAST score, ties broken by the stronger local contrast (see docs)
};

/// Which rule places the spread share of each level's budget (`orb_params::spread`).
enum class spread_rule : std::uint8_t {
  quadtree,  ///< ORB-SLAM's quadtree, one keypoint per node
  anms,      ///< adaptive non-maximal suppression (Brown, Szeliski, Winder, CVPR 2005)
};

/// Where a keypoint of level l is reported in level-0 pixels (the descriptor and the angle are
/// computed at the integer level pixel under every rule).
enum class position_rule : std::uint8_t {
  level_corner,  ///< level position times scale^l (ORB-SLAM2/3 and cv::ORB)
  /// the level pixel's centre, mapped as the pyramid's resize maps it: (x + 0.5) r - 0.5 with
  /// r = level-0 size / level size per axis (removes the 0.5 (s - 1) px shift of level_corner)
  pixel_centre,
  /// pixel_centre of the level position plus a sub-pixel offset: a parabola through the FAST
  /// scores of the 3x3 neighbourhood (column sums across x, row sums across y), in [-0.5, 0.5]
  pixel_centre_subpixel,
};

/// Extractor parameters; the defaults are ORB-SLAM's (EuRoC settings file: 1000 features) except
/// the spread rule: 0.4 of each level's budget placed by ANMS among the strongest two budgets,
/// the rest by score (quadnav's choice, docs/features.md; set `spread_by = quadtree,
/// spread = 1, oversample = 1` for ORB-SLAM's exact distribution rule).
struct orb_params {
  int nfeatures = 1000;
  float scale_factor = 1.2f;
  int nlevels = 8;
  int ini_threshold = 20;  ///< FAST threshold tried first in each cell
  int min_threshold = 7;   ///< FAST threshold of cells that found nothing at ini_threshold
  retain_rule retain = retain_rule::orbslam;
  /// The quadtree aims at `oversample` times the level budget; the strongest `budget` node
  /// keypoints are then kept (1 = ORB-SLAM: every node's keypoint). Values above 1 trade a little
  /// spread for repeatability (docs/features.md).
  float oversample = 2.0f;
  /// The share of each level's budget placed by the spread rule (`spread_by`: ANMS, or the
  /// quadtree with one keypoint per node over `spread * budget` nodes); the rest of the budget
  /// goes to the strongest of the level's remaining corners. 1 = the rule alone (the quadtree
  /// then applies `oversample`; with oversample 1 this is ORB-SLAM's exact rule).
  /// docs/features.md measures the trade-off between spread, repeatability and VO accuracy that
  /// sets the default.
  float spread = 0.4f;
  /// The rule that places the `spread` share. `anms` (default): the corners with the largest
  /// ANMS suppression radii (distance to the nearest corner whose FAST score times
  /// `anms_robust` exceeds theirs), among the strongest `anms_pool * budget` corners of the
  /// level (0: all); with `spread = 1` ANMS places the whole budget (`oversample` is not used).
  /// `quadtree`: ORB-SLAM's quadtree.
  spread_rule spread_by = spread_rule::anms;
  float anms_robust =
      1.0f;  ///< Brown et al.'s c_robust, in (0, 1] (1: any stronger corner suppresses)
  float anms_pool = 2.0f;  ///< 0, or in [1, 64]: ANMS only among this many budgets of the strongest
  /// How level positions map to level-0 pixels (docs/features.md measures the rules).
  position_rule position = position_rule::level_corner;
};

/// A keypoint in level-0 pixels, with ORB-SLAM's fields.
struct orb_keypoint {
  float x, y;      ///< level-0 position (level position times scale^octave; orb_params::position)
  float angle;     ///< degrees in [0, 360), intensity-centroid direction
  float response;  ///< FAST-9 score on its level
  float size;      ///< 31 * scale^octave
  int octave;      ///< pyramid level
};

/// A 256-bit rBRIEF descriptor, bit j of byte i from test 8 i + j (OpenCV's layout).
struct orb_descriptor {
  std::uint8_t bytes[32];
};

/// Milliseconds spent in each stage of the last extract() call.
struct orb_stage_times {
  double enhance = 0, pyramid = 0, detect = 0, angle = 0, blur = 0, describe = 0, total = 0;
};

namespace detail {
template <class D, class Fallback, class = void>
struct detector_backend {
  using type = Fallback;
};
template <class D, class Fallback>
struct detector_backend<D, Fallback, std::void_t<typename D::backend>> {
  using type = typename D::backend;
};
/// `D::backend` when the detector policy names one, else `Fallback`.
template <class D, class Fallback>
using detector_backend_t = typename detector_backend<D, Fallback>::type;

inline constexpr int orb_edge = 19;   ///< ORB-SLAM's EDGE_THRESHOLD
inline constexpr int orb_patch = 31;  ///< PATCH_SIZE
inline constexpr int orb_half_patch = 15;
inline constexpr int orb_cell = 30;       ///< the FAST cell size
inline constexpr int rbrief_radius = 18;  ///< |rounded rotated pattern coordinate| <= 18
}  // namespace detail

/// The extractor. `Enhancement`: image/enhance.hpp policy applied to level 0. `PyramidKernel`:
/// image/pyramid.hpp kernel policy. `Detector`: fast.hpp corner-detector policy.
///
/// `prepare(w, h)` (or the first frame of a new size) allocates every buffer; extract() on frames
/// of that size never allocates afterwards (with the allocation-free policies: `opencv_fast`
/// allocates inside OpenCV). Not thread-safe; use one extractor per thread (stereo.hpp).
template <class Enhancement = image::no_enhancement,
          class PyramidKernel = image::bilinear_kernel<kernel_backend_t<features::best_backend>>,
          class Detector = simd_fast<features::best_backend>>
class orb_extractor {
  static_assert(image::is_enhancement_policy_v<Enhancement>, "Enhancement is not a policy");

 public:
  using enhancement_type = Enhancement;
  /// The backend of the patch moments and rBRIEF (the pyramid kernel's).
  using backend = typename PyramidKernel::backend;
  /// The backend of the 3x3-maxima scan and the window blur: the detector's
  /// (`simd_fast<avx512_t>` runs both with AVX-512), or `backend` for detectors without one.
  using scan_backend = detail::detector_backend_t<Detector, backend>;

  explicit orb_extractor(const orb_params& p = {}, Enhancement e = {})
      : params_(p), enhance_(e), weights_(make_umax(umax_)) {}

  /// Checks the parameters and allocates for `width` x `height` frames. Allocates.
  status prepare(int width, int height) {
    QUADNAV_TRY(check_params(params_));
    if (width <= 0 || height <= 0) return status(errc::empty_input, "the image is empty");
    if (width > 16383 || height > 16383)
      return status(errc::bad_size, "the image is larger than 16383 pixels on a side");
    const int min_side = 2 * (detail::orb_edge - 3) + detail::orb_cell;  // one cell per level
    QUADNAV_TRY(pyr_.prepare(width, height, params_.nlevels, params_.scale_factor, min_side));
    width_ = width;
    height_ = height;
    // Per-level budgets (ORB-SLAM's geometric series).
    const float factor = 1.0f / params_.scale_factor;
    float desired = static_cast<float>(params_.nfeatures) * (1 - factor) /
                    (1 - std::pow(factor, static_cast<float>(params_.nlevels)));
    int sum = 0;
    for (int l = 0; l < params_.nlevels - 1; ++l) {
      budget_[l] = static_cast<int>(std::nearbyint(desired));
      sum += budget_[l];
      desired *= factor;
    }
    budget_[params_.nlevels - 1] = std::max(params_.nfeatures - sum, 0);
    max_keypoints_ = 0;
    int max_budget = 0;
    for (int l = 0; l < params_.nlevels; ++l) {
      max_keypoints_ += static_cast<std::size_t>(budget_[l] + 3);
      max_budget = std::max(max_budget, budget_[l]);
    }
    const std::size_t area = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
    const int score_stride = ((width + 63) / 64) * 64 + 64;
    scores_buf_.assign(static_cast<std::size_t>(score_stride) * static_cast<std::size_t>(height),
                       0);
    scores_ = gray8_view(scores_buf_.data(), width, height, score_stride);
    blur_buf_.assign(static_cast<std::size_t>(score_stride) * static_cast<std::size_t>(height), 0);
    blurred_ = gray8_view(blur_buf_.data(), width, height, score_stride);
    blur_.prepare(width);
    blur_mask_.assign(
        static_cast<std::size_t>(height) * static_cast<std::size_t>(((width + 15) / 16 + 63) / 64),
        0);
    candidates_.assign(area / 4 + static_cast<std::size_t>(width) + 16, detail::candidate{});
    taken_.assign(candidates_.size(), 0);
    rest_.assign(candidates_.size(), 0);
    const std::size_t cells = static_cast<std::size_t>(width / detail::orb_cell + 2) *
                              static_cast<std::size_t>(height / detail::orb_cell + 2);
    cell_strong_.assign(cells, 0);
    cell_col_.assign(static_cast<std::size_t>(width) + 64, 0);
    const float over = std::max(1.0f, params_.oversample);
    tree_.reserve(candidates_.size(),
                  static_cast<std::size_t>(static_cast<float>(max_budget) * over) + 64);
    keep_.assign(std::max(tree_.node_capacity(), static_cast<std::size_t>(max_budget)) + 8, 0);
    anms_.reserve(candidates_.size(), width, height);
    all_.resize(candidates_.size());
    for (std::size_t i = 0; i < all_.size(); ++i) all_[i] = static_cast<int>(i);
    level_xy_.assign(max_keypoints_ + 8, xy{0, 0});
    return status::success();
  }

  /// Extracts keypoints and descriptors of `image` (8-bit, at least one 30-pixel cell plus the
  /// borders on the smallest level). `mask`: empty, or the image's size; keypoints on zero mask
  /// pixels are dropped. Writes up to max_keypoints() entries to `keypoints` and `descriptors`
  /// (both need that capacity; `descriptors` may be empty to skip rBRIEF) and returns the count.
  /// Allocates only when the frame size changes. On error the outputs are untouched.
  expected<std::size_t> extract(const_gray8_view image, const_gray8_view mask,
                                span<orb_keypoint> keypoints,
                                span<orb_descriptor> descriptors) noexcept {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    QUADNAV_TRY(image.validate());
    if (!mask.empty() || mask.data() != nullptr) {
      QUADNAV_TRY(mask.validate());
      if (mask.width() != image.width() || mask.height() != image.height())
        return status(errc::bad_size, "the mask differs in size from the image");
    }
    if (image.width() != width_ || image.height() != height_) {
      // Warm-up for a new frame size (allocates). Without exceptions, a failed allocation aborts.
      QUADNAV_TRY(prepare_checked(image.width(), image.height()));
    }
    if (keypoints.size() < max_keypoints_)
      return status(errc::capacity_exceeded,
                    "the keypoint output holds fewer than max_keypoints()");
    if (!descriptors.empty() && descriptors.size() < max_keypoints_)
      return status(errc::capacity_exceeded,
                    "the descriptor output holds fewer than max_keypoints()");

    QUADNAV_TRY(enhance_.apply(image, pyr_.level(0)));
    const auto t1 = clock::now();
    times_ = orb_stage_times{};
    times_.enhance = ms(t0, t1);
    std::size_t count = 0;
    for (int l = 0; l < params_.nlevels; ++l) {
      // Each level is made right before it is processed (it and the level before are in cache).
      auto ta = clock::now();
      if (l > 0) {
        QUADNAV_TRY(pyr_.build_level(l));
        const auto tp = clock::now();
        times_.pyramid += ms(ta, tp);
        ta = tp;
      }
      const const_gray8_view lv = pyr_.level(l);
      int n = detect_level(lv, l);
      auto tb = clock::now();
      times_.detect += ms(ta, tb);
      const float s = pyr_.scale(l);
      const std::size_t first = count;
      const bool centre = params_.position != position_rule::level_corner;
      const bool subpixel = params_.position == position_rule::pixel_centre_subpixel;
      // Level-0 size over level size, per axis: the pyramid's resizes compose to this ratio.
      const float rx = static_cast<float>(width_) / static_cast<float>(lv.width());
      const float ry = static_cast<float>(height_) / static_cast<float>(lv.height());
      for (int k = 0; k < n; ++k) {
        const detail::candidate& c =
            candidates_[static_cast<std::size_t>(keep_[static_cast<std::size_t>(k)])];
        float x0 = l == 0 ? static_cast<float>(c.x) : static_cast<float>(c.x) * s;
        float y0 = l == 0 ? static_cast<float>(c.y) : static_cast<float>(c.y) * s;
        if (centre) {
          float dx = 0.0f, dy = 0.0f;
          // The level's score map is intact until the next level is detected.
          if (subpixel) detail::score_peak_offset(scores_.row(c.y) + c.x, scores_.stride(), dx, dy);
          x0 = detail::level_to_base(static_cast<float>(c.x) + dx, rx);
          y0 = detail::level_to_base(static_cast<float>(c.y) + dy, ry);
        }
        if (!mask.empty()) {
          const int mx = std::min(static_cast<int>(std::lround(x0)), mask.width() - 1);
          const int my = std::min(static_cast<int>(std::lround(y0)), mask.height() - 1);
          if (mask(mx, my) == 0) continue;
        }
        int m10 = 0, m01 = 0;
        detail::patch_moments_simd<backend>(lv.row(c.y) + c.x, lv.stride(), weights_, umax_, m10,
                                            m01);
        orb_keypoint& kp = keypoints[count++];
        kp.x = x0;
        kp.y = y0;
        kp.angle = detail::fast_atan2_deg(static_cast<float>(m01), static_cast<float>(m10));
        kp.response = static_cast<float>(c.score);
        kp.size = static_cast<float>(detail::orb_patch) * s;
        kp.octave = l;
        level_xy_[count - 1] = {c.x, c.y};
      }
      auto tc = clock::now();
      times_.angle += ms(tb, tc);
      if (descriptors.empty() || count == first) continue;
      // Blur only what rBRIEF reads: the rotated pattern stays within 18 pixels of the centre
      // (coordinates in [-13, 13]), so the 37x37 windows around the keypoints, in blocks of
      // 16 columns.
      const gray8_view bl = blurred_.sub(0, 0, lv.width(), lv.height());
      blur_windows(lv, bl, first, count);
      auto td = clock::now();
      times_.blur += ms(tc, td);
      for (std::size_t i = first; i < count; ++i) {
        const auto p = level_xy_[i];
        detail::rbrief_describe<backend>(bl.row(p.y) + p.x, bl.stride(), keypoints[i].angle,
                                         descriptors[i].bytes);
      }
      times_.describe += ms(td, clock::now());
    }
    times_.total = ms(t0, clock::now());
    return count;
  }

  /// Without a mask.
  expected<std::size_t> extract(const_gray8_view image, span<orb_keypoint> keypoints,
                                span<orb_descriptor> descriptors) noexcept {
    return extract(image, const_gray8_view(), keypoints, descriptors);
  }

  /// The output capacity extract() needs: the sum of the level budgets plus 3 per level (the
  /// quadtree's last split may overshoot a budget by up to 3). Valid after prepare().
  std::size_t max_keypoints() const noexcept { return max_keypoints_; }
  /// Same, for parameters and no prepared size.
  static std::size_t max_keypoints_for(const orb_params& p) noexcept {
    return static_cast<std::size_t>(p.nfeatures) + 3u * static_cast<std::size_t>(p.nlevels) + 8u;
  }
  const orb_params& params() const noexcept { return params_; }
  int levels() const noexcept { return params_.nlevels; }
  float scale(int level) const noexcept { return pyr_.scale(level); }
  int level_budget(int level) const noexcept { return budget_[level]; }
  /// Pyramid level `l` of the last frame (level 0 is the enhanced image).
  const_gray8_view level(int l) const noexcept { return pyr_.level(l); }
  /// The level position (integer pixels) of keypoint i of the last extract().
  void level_position(std::size_t i, int& x, int& y) const noexcept {
    x = level_xy_[i].x;
    y = level_xy_[i].y;
  }
  const orb_stage_times& last_times() const noexcept { return times_; }
  Enhancement& enhancement() noexcept { return enhance_; }
  int width() const noexcept { return width_; }
  int height() const noexcept { return height_; }

  static status check_params(const orb_params& p) noexcept {
    if (p.nfeatures < 1 || p.nfeatures > 100000)
      return status(errc::invalid_argument, "nfeatures must be in [1, 100000]");
    if (!(p.oversample >= 1.0f && p.oversample <= 8.0f))
      return status(errc::invalid_argument, "oversample must be in [1, 8]");
    if (!(p.spread > 0.0f && p.spread <= 1.0f))
      return status(errc::invalid_argument, "spread must be in (0, 1]");
    if (p.spread_by != spread_rule::quadtree && p.spread_by != spread_rule::anms)
      return status(errc::invalid_argument, "spread_by is not a spread_rule");
    if (!(p.anms_robust > 0.0f && p.anms_robust <= 1.0f))
      return status(errc::invalid_argument, "anms_robust must be in (0, 1]");
    if (!(p.anms_pool == 0.0f || (p.anms_pool >= 1.0f && p.anms_pool <= 64.0f)))
      return status(errc::invalid_argument, "anms_pool must be 0 or in [1, 64]");
    if (p.position != position_rule::level_corner && p.position != position_rule::pixel_centre &&
        p.position != position_rule::pixel_centre_subpixel)
      return status(errc::invalid_argument, "position is not a position_rule");
    if (p.nlevels < 1 || p.nlevels > 16)
      return status(errc::invalid_argument, "nlevels must be in [1, 16]");
    if (!(p.scale_factor > 1.0f && p.scale_factor <= 1.75f))
      return status(errc::invalid_argument, "scale_factor must be in (1, 1.75]");
    if (p.ini_threshold < 1 || p.ini_threshold > 254 || p.min_threshold < 1 ||
        p.min_threshold > p.ini_threshold)
      return status(errc::invalid_argument, "FAST thresholds must satisfy 1 <= min <= ini <= 254");
    return status::success();
  }

 private:
  struct xy {
    int x, y;
  };

  static const int* make_umax(int* umax) noexcept {
    detail::circular_patch(detail::orb_half_patch, umax);
    return umax;
  }

  static double ms(std::chrono::steady_clock::time_point a,
                   std::chrono::steady_clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
  }

  status prepare_checked(int w, int h) noexcept {
    // prepare() allocates; with exceptions disabled a failed allocation terminates, which is the
    // library-wide policy for set-up allocations.
    QUADNAV_TRY(check_params(params_));
    const int min_side = 2 * (detail::orb_edge - 3) + detail::orb_cell;
    float s = 1.0f;
    for (int l = 1; l < params_.nlevels; ++l) s *= params_.scale_factor;
    const float inv = 1.0f / s;
    if (std::nearbyint(static_cast<float>(w) * inv) < static_cast<float>(min_side) ||
        std::nearbyint(static_cast<float>(h) * inv) < static_cast<float>(min_side))
      return status(errc::bad_size, "the image is too small for the number of pyramid levels");
    return prepare(w, h);
  }

  // FAST scores, local maxima, the per-cell threshold and the quadtree on level l. Leaves the
  // retained candidates' indices in keep_ and returns their count.
  int detect_level(const_gray8_view lv, int l) noexcept {
    const int w = lv.width(), h = lv.height();
    const int x0 = detail::orb_edge, y0 = detail::orb_edge;
    const int x1 = w - detail::orb_edge, y1 = h - detail::orb_edge;
    if (x1 <= x0 || y1 <= y0) return 0;
    // ORB-SLAM's cell grid over [16, w-16): nCols = width / 30, wCell = ceil(width / nCols).
    const int gw = w - 2 * (detail::orb_edge - 3), gh = h - 2 * (detail::orb_edge - 3);
    const int ncols = std::max(1, gw / detail::orb_cell),
              nrows = std::max(1, gh / detail::orb_cell);
    const int wcell = (gw + ncols - 1) / ncols, hcell = (gh + nrows - 1) / nrows;
    std::fill(cell_strong_.begin(), cell_strong_.begin() + ncols * nrows + ncols + nrows + 1, 0);
    // Column -> cell column, so that no division runs per candidate.
    for (int x = x0; x < x1; ++x)
      cell_col_[static_cast<std::size_t>(x)] =
          static_cast<std::uint16_t>(std::min((x - x0) / wcell, ncols - 1));
    const int ini = params_.ini_threshold;
    std::size_t n = 0;
    const std::size_t cap = candidates_.size();
    // Per candidate: locals rather than members (the byte stores to the cell flags may alias
    // anything, which would force reloads), and the strong-cell flag set without a branch.
    detail::candidate* const cand = candidates_.data();
    const std::uint16_t* const cell_col = cell_col_.data();
    const bool plain = params_.retain == retain_rule::orbslam;
    auto scan = [&](const std::uint8_t* up, const std::uint8_t* row, const std::uint8_t* dn,
                    int y) {
      std::uint8_t* const strong_row =
          cell_strong_.data() + std::min((y - y0) / hcell, nrows - 1) * ncols;
      std::size_t k = n;
      detail::scan_maxima_row<scan_backend>(up, row, dn, x0, x1, [&](int x) {
        if (k >= cap) return;
        const int sv = row[x];
        detail::candidate& c = cand[k++];
        c.x = x;
        c.y = y;
        c.score = sv;
        c.rank = plain ? sv : rank_of(lv, x, y, sv);
        strong_row[cell_col[x]] |= static_cast<std::uint8_t>(sv >= ini);
      });
      n = k;
    };
    {
      const gray8_view sc = scores_.sub(0, 0, w, h);
      // Zero frame around the scored rectangle, so the 3x3 test sees 0 outside it.
      std::memset(sc.row(y0 - 1) + x0 - 1, 0, static_cast<std::size_t>(x1 - x0 + 2));
      std::memset(sc.row(y1) + x0 - 1, 0, static_cast<std::size_t>(x1 - x0 + 2));
      for (int y = y0; y < y1; ++y) {
        sc.row(y)[x0 - 1] = 0;
        sc.row(y)[x1] = 0;
      }
      static_cast<void>(detector_.score(lv, x0, y0, x1, y1, params_.min_threshold, sc));
      for (int y = y0; y < y1; ++y) scan(sc.row(y - 1), sc.row(y), sc.row(y + 1), y);
    }
    // Keep strong corners, and weak ones only in cells without a strong one.
    // Branch-free compaction (each candidate is copied, the count advances when it is kept).
    std::size_t m = 0;
    int row_y = -1;
    const std::uint8_t* strong_row = cell_strong_.data();
    for (std::size_t i = 0; i < n; ++i) {
      const detail::candidate c = cand[i];
      if (c.y != row_y) {
        row_y = c.y;
        strong_row = cell_strong_.data() + std::min((c.y - y0) / hcell, nrows - 1) * ncols;
      }
      cand[m] = c;
      m += static_cast<std::size_t>((c.score >= ini) | (strong_row[cell_col[c.x]] == 0));
    }
    const int minb = detail::orb_edge - 3;
    const detail::candidate* cs = candidates_.data();
    auto stronger = [cs](int a, int b) {  // ties by position, so the order does not matter
      if (cs[a].rank != cs[b].rank) return cs[a].rank > cs[b].rank;
      if (cs[a].y != cs[b].y) return cs[a].y < cs[b].y;
      return cs[a].x < cs[b].x;
    };
    const bool anms = params_.spread_by == spread_rule::anms;
    if (params_.spread < 1.0f || anms) {
      // The quadtree (or ANMS) spreads spread * budget keypoints (one per node); the strongest
      // of the other corners fill the budget.
      const int budget = budget_[l];
      const int nodes =
          std::max(1, static_cast<int>(std::lround(static_cast<float>(budget) * params_.spread)));
      int kept = 0;
      if (anms) {
        const int pool = params_.anms_pool > 0.0f
                             ? std::max(nodes, static_cast<int>(std::lround(
                                                   static_cast<float>(budget) * params_.anms_pool)))
                             : 0;
        kept = anms_.select(candidates_.data(), all_.data(), static_cast<int>(m), pool,
                            std::min(nodes, budget), w, h, params_.anms_robust, keep_.data());
      } else {
        kept = tree_.distribute(candidates_.data(), static_cast<int>(m), minb, w - minb, minb,
                                h - minb, nodes, keep_.data());
      }
      if (kept > budget) {
        std::nth_element(keep_.begin(), keep_.begin() + budget, keep_.begin() + kept, stronger);
        kept = budget;
      }
      for (int k = 0; k < kept; ++k)
        taken_[static_cast<std::size_t>(keep_[static_cast<std::size_t>(k)])] = 1;
      std::size_t nrest = 0;
      for (std::size_t i = 0; i < m; ++i)
        if (taken_[i] == 0) rest_[nrest++] = static_cast<int>(i);
      for (int k = 0; k < kept; ++k)
        taken_[static_cast<std::size_t>(keep_[static_cast<std::size_t>(k)])] = 0;
      const int take = static_cast<int>(std::min(static_cast<std::size_t>(budget - kept), nrest));
      if (params_.retain == retain_rule::orbslam) {
        // Ranks are FAST scores (< 256): a histogram gives the cut score; every corner above it
        // is taken, and those at it in scan order, which is the comparator's position order
        // (the candidates are in row-major order). The same set as nth_element, in two passes.
        int hist[256] = {};
        for (std::size_t i = 0; i < nrest; ++i) ++hist[cs[rest_[i]].rank & 255];
        int cut = 255, above = 0;
        for (; cut > 0 && above + hist[cut] < take; --cut) above += hist[cut];
        int at_cut = take - above, out = kept;
        for (std::size_t i = 0; i < nrest && out < kept + take; ++i) {
          const int r = cs[rest_[i]].rank;
          if (r > cut || (r == cut && at_cut-- > 0))
            keep_[static_cast<std::size_t>(out++)] = rest_[i];
        }
      } else {
        std::nth_element(rest_.begin(), rest_.begin() + take,
                         rest_.begin() + static_cast<std::ptrdiff_t>(nrest), stronger);
        std::copy(rest_.begin(), rest_.begin() + take, keep_.begin() + kept);
      }
      kept += take;
      std::sort(keep_.begin(), keep_.begin() + kept);  // scan order
      return kept;
    }
    const int target =
        static_cast<int>(std::lround(static_cast<float>(budget_[l]) * params_.oversample));
    int kept = tree_.distribute(candidates_.data(), static_cast<int>(m), minb, w - minb, minb,
                                h - minb, std::max(target, budget_[l]), keep_.data());
    if (target > budget_[l] && kept > budget_[l]) {
      // The strongest node keypoints; ties by position, so the order does not matter.
      std::nth_element(keep_.begin(), keep_.begin() + budget_[l], keep_.begin() + kept, stronger);
      kept = budget_[l];
      std::sort(keep_.begin(), keep_.begin() + kept);  // back to scan order
    }
    return std::min(kept, budget_[l] + 3);
  }

  // Blurs the union of the descriptor windows of keypoints [first, count) (level positions in
  // level_xy_, any order) from `lv` into `bl`.
  void blur_windows(const_gray8_view lv, gray8_view bl, std::size_t first,
                    std::size_t count) noexcept {
    constexpr int r = detail::rbrief_radius;
    constexpr int block = 16;
    const int lw = lv.width();
    const int nblocks = (lw + block - 1) / block;
    const int words = (nblocks + 63) / 64;
    int ymin = lv.height(), ymax = 0;
    for (std::size_t i = first; i < count; ++i) {
      ymin = std::min(ymin, level_xy_[i].y);
      ymax = std::max(ymax, level_xy_[i].y);
    }
    const int ya = std::max(0, ymin - r);
    const int yb = std::min(lv.height(), ymax + r + 1);
    std::uint64_t* mask = blur_mask_.data();
    std::fill(mask + static_cast<std::ptrdiff_t>(ya) * words,
              mask + static_cast<std::ptrdiff_t>(yb) * words, 0);
    for (std::size_t i = first; i < count; ++i) {
      const int x = level_xy_[i].x, y = level_xy_[i].y;
      const int b0 = std::max(0, x - r) / block, b1 = std::min(lw - 1, x + r) / block;
      const int y0 = std::max(ya, y - r), y1 = std::min(yb, y + r + 1);
      for (int wd = b0 / 64; wd <= b1 / 64; ++wd) {
        const int lo = std::max(b0, 64 * wd) - 64 * wd, hi = std::min(b1, 64 * wd + 63) - 64 * wd;
        const std::uint64_t bits = (~std::uint64_t{0} >> (63 - (hi - lo))) << lo;
        for (int yy = y0; yy < y1; ++yy) mask[static_cast<std::ptrdiff_t>(yy) * words + wd] |= bits;
      }
    }
    // First set bit at or after k (>= nblocks if none); end of the run of set bits at k.
    auto next_set = [nblocks](const std::uint64_t* m, int k) {
      while (k < nblocks) {
        const std::uint64_t rest = m[k >> 6] >> (k & 63);
        if (rest != 0) return k + __builtin_ctzll(rest);
        k = (k | 63) + 1;
      }
      return nblocks;
    };
    auto run_end = [nblocks](const std::uint64_t* m, int k) {
      while (k < nblocks) {
        const std::uint64_t rest = ~m[k >> 6] >> (k & 63);
        if (rest != 0) return std::min(nblocks, k + __builtin_ctzll(rest));
        k = (k | 63) + 1;
      }
      return nblocks;
    };
    // Gap worth blurring through, in 16-pixel blocks: one vector's width (none for scalar).
    constexpr int gap = scan_backend::lanes8 / block;
    for (int y = ya; y < yb; ++y) {
      const std::uint64_t* m = mask + static_cast<std::ptrdiff_t>(y) * words;
      int b = 0;
      while (b < nblocks) {
        // The next run of set bits [b, e), joined with the runs after it while the gaps are at
        // most `gap` blocks (blurring a short gap costs less than one more row_span call).
        b = next_set(m, b);
        if (b >= nblocks) break;
        int e = run_end(m, b);
        for (;;) {
          const int nb = next_set(m, e);
          if (nb >= nblocks || nb - e > gap) break;
          e = run_end(m, nb);
        }
        blur_.row_span<scan_backend>(lv, bl, y, b * block, std::min(lw, e * block));
        b = e;
      }
    }
  }

  // The retention key inside a quadtree node (larger wins).
  int rank_of(const_gray8_view lv, int x, int y, int score) const noexcept {
    if (params_.retain == retain_rule::orbslam) return score;
    // Score first; among equal scores, the larger contrast between the opposite circle pixels
    // (a cheap stand-in for corner strength that breaks the many FAST-score ties).
    const std::uint8_t* p = lv.row(y) + x;
    const std::ptrdiff_t st = lv.stride();
    const int dx = std::abs(static_cast<int>(p[3]) - static_cast<int>(p[-3]));
    const int dy = std::abs(static_cast<int>(p[3 * st]) - static_cast<int>(p[-3 * st]));
    const int dd = std::abs(static_cast<int>(p[2 * st + 2]) - static_cast<int>(p[-2 * st - 2])) +
                   std::abs(static_cast<int>(p[2 * st - 2]) - static_cast<int>(p[-2 * st + 2]));
    return score * 2048 + std::min(2047, dx + dy + dd);
  }

  orb_params params_;
  Enhancement enhance_;
  Detector detector_{};
  image::pyramid<PyramidKernel> pyr_;
  detail::window_blur blur_;
  int width_ = 0, height_ = 0;
  int budget_[16] = {};
  std::size_t max_keypoints_ = 0;
  int umax_[detail::orb_half_patch + 2];
  detail::moment_weights weights_;
  std::vector<std::uint8_t> scores_buf_, blur_buf_;
  gray8_view scores_, blurred_;
  std::vector<detail::candidate> candidates_;
  std::vector<std::uint64_t> blur_mask_;
  std::vector<std::uint8_t> cell_strong_;
  std::vector<std::uint16_t> cell_col_;
  detail::quadtree tree_;
  detail::anms anms_;
  std::vector<int> keep_, rest_, all_;
  std::vector<std::uint8_t> taken_;
  std::vector<xy> level_xy_;
  orb_stage_times times_{};
};

}  // namespace quadnav::features
