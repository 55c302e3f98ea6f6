/// @file
/// FAST-9 corner scores (Rosten and Drummond, ECCV 2006; the 16-pixel circle of radius 3, arcs
/// of 9), as score rows and maps, and the two corner-detector policies of the ORB extractor.
///
/// Score: the largest threshold t for which the pixel is a FAST-9 corner (9 contiguous circle
/// pixels all brighter than centre + t, or all darker than centre - t). This is the score that
/// `cv::FAST` reports as `KeyPoint::response` and that ORB-SLAM ranks keypoints by (the test
/// tests/features/test_fast.cpp checks the equality against `cv::FAST`).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "quadnav/core/status.hpp"
#include "quadnav/features/backend.hpp"
#include "quadnav/features/detail/fast_avx2.hpp"
#include "quadnav/features/detail/fast_avx512.hpp"
#include "quadnav/features/detail/fast_neon.hpp"
#include "quadnav/features/detail/fast_scalar.hpp"
#include "quadnav/features/detail/fast_sse.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::features {

/// Scores of the `n` pixels starting at `center` (one row): `out[i]` is the FAST-9 score when it
/// is >= `threshold` (1..254), else 0. Reads 3 rows above and below and 3 pixels either side of
/// [center, center + n), nothing else. Never allocates.
template <class Backend = features::best_backend>
inline void fast9_score_row(const std::uint8_t* center, std::ptrdiff_t stride, int n, int threshold,
                            std::uint8_t* out) noexcept {
  static_assert(simd::is_available_v<Backend>, "backend not compiled in");
#if QUADNAV_HAS_AVX512 && QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
  if constexpr (std::is_same_v<Backend, simd::avx512_t>) {
    return detail::fast9_row_avx512(center, stride, n, threshold, out);
  }
#endif
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
  if constexpr (std::is_same_v<Backend, simd::avx2_t>) {
    return detail::fast9_row_avx2(center, stride, n, threshold, out);
  }
#endif
#if QUADNAV_HAS_SSE
  if constexpr (std::is_same_v<Backend, simd::sse_t>) {
    return detail::fast9_row_sse(center, stride, n, threshold, out);
  }
#endif
#if QUADNAV_HAS_NEON
  if constexpr (std::is_same_v<Backend, simd::neon_t>) {
    return detail::fast9_row_neon(center, stride, n, threshold, out);
  }
#endif
  detail::fast9_row_scalar(center, stride, 0, n, threshold, out);
}

/// Scores of every pixel of `image` with a full circle ([3, w-3) x [3, h-3)); the 3-pixel frame
/// of `scores` is set to 0. `scores` has the size of `image`; threshold in [1, 254].
template <class Backend = features::best_backend>
inline status fast9_score_map(const_gray8_view image, int threshold, gray8_view scores) noexcept {
  QUADNAV_TRY(image.validate(7, 7));
  QUADNAV_TRY(const_gray8_view(scores).validate());
  if (scores.width() != image.width() || scores.height() != image.height())
    return status(errc::bad_size, "the score map differs in size from the image");
  if (threshold < 1 || threshold > 254)
    return status(errc::invalid_argument, "the FAST threshold must be in [1, 254]");
  if (overlaps(image, scores)) return status(errc::invalid_argument, "image and scores overlap");
  const int w = image.width();
  const int h = image.height();
  for (int y = 0; y < h; ++y) {
    std::uint8_t* out = scores.row(y);
    if (y < 3 || y >= h - 3) {
      std::memset(out, 0, static_cast<std::size_t>(w));
      continue;
    }
    out[0] = out[1] = out[2] = 0;
    out[w - 1] = out[w - 2] = out[w - 3] = 0;
    fast9_score_row<Backend>(image.row(y) + 3, image.stride(), w - 6, threshold, out + 3);
  }
  return status::success();
}

/// Corner-detector policy: quadnav's SIMD FAST-9 with backend `Backend`. Never allocates.
///
/// A detector policy has `static constexpr const char* name` and
/// `status score(const_gray8_view level, int x0, int y0, int x1, int y1, int threshold,
/// gray8_view scores)`, which writes the score (or 0) of every pixel of [x0, x1) x [y0, y1) into
/// the same pixels of `scores`; the level has at least 3 pixels around that rectangle.
template <class Backend = features::best_backend>
struct simd_fast {
  static constexpr const char* name = "simd_fast";
  using backend = Backend;  ///< also the backend of the extractor's 3x3-maxima scan
  status score(const_gray8_view level, int x0, int y0, int x1, int y1, int threshold,
               gray8_view scores) noexcept {
    for (int y = y0; y < y1; ++y)
      fast9_score_row<Backend>(level.row(y) + x0, level.stride(), x1 - x0, threshold,
                               scores.row(y) + x0);
    return status::success();
  }
};

/// Corner-detector policy: `cv::FAST` (TYPE_9_16) as the reference. It reports scores only with
/// its 3x3 non-maximum suppression on, so only local maxima get a score; the extractor keeps
/// exactly those, so the keypoints are the same. Allocates inside OpenCV on every call: for comparisons only, not for the embedded loop.
struct opencv_fast {
  static constexpr const char* name = "cv::FAST";
  status score(const_gray8_view level, int x0, int y0, int x1, int y1, int threshold,
               gray8_view scores) noexcept {
    const cv::Mat roi(y1 - y0 + 6, x1 - x0 + 6, CV_8UC1,
                      const_cast<std::uint8_t*>(level.row(y0 - 3) + x0 - 3),
                      static_cast<std::size_t>(level.stride()));
    for (int y = y0; y < y1; ++y)
      std::memset(scores.row(y) + x0, 0, static_cast<std::size_t>(x1 - x0));
    keypoints_.clear();
    cv::FAST(roi, keypoints_, threshold, true, cv::FastFeatureDetector::TYPE_9_16);
    for (const cv::KeyPoint& k : keypoints_) {
      const int x = static_cast<int>(k.pt.x) + x0 - 3;
      const int y = static_cast<int>(k.pt.y) + y0 - 3;
      if (x >= x0 && x < x1 && y >= y0 && y < y1)
        scores.row(y)[x] = static_cast<std::uint8_t>(k.response);
    }
    return status::success();
  }

 private:
  std::vector<cv::KeyPoint> keypoints_;
};

}  // namespace quadnav::features
