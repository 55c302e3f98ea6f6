/// @file
/// Views of OpenCV matrices (opencv2/core only), for tools, tests, benchmarks and adapters.
///
/// A view borrows the matrix's pixels and its row step (any step, e.g. a ROI of a larger matrix):
/// no copy, no allocation. It stays valid while the matrix is neither released nor reallocated.
/// A matrix of another element type (or with more than two dimensions) gives an EMPTY view, which
/// every quadnav kernel refuses with `errc::empty_input`; where the message matters, check
/// `is_image_of<T>(m)` first and report the type.
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

#include "quadnav/image/view.hpp"

namespace quadnav {

/// Whether `m` is a non-empty 2-D single-channel matrix of `T` (CV_8UC1 for std::uint8_t,
/// CV_32FC1 for float, ...).
template <class T = std::uint8_t>
inline bool is_image_of(const cv::Mat& m) noexcept {
  return !m.empty() && m.dims == 2 && m.type() == cv::traits::Type<T>::value;
}

/// A read-only view of `m`'s pixels (default: 8-bit gray); empty unless `is_image_of<T>(m)`.
template <class T = std::uint8_t>
inline image_view<const T> view_of(const cv::Mat& m) noexcept {
  if (!is_image_of<T>(m)) return image_view<const T>();
  return image_view<const T>(reinterpret_cast<const T*>(m.data), m.cols, m.rows,
                             static_cast<std::ptrdiff_t>(m.step));
}

/// A writable view of `m`'s pixels (default: 8-bit gray); empty unless `is_image_of<T>(m)`.
template <class T = std::uint8_t>
inline image_view<T> view_of(cv::Mat& m) noexcept {
  if (!is_image_of<T>(m)) return image_view<T>();
  return image_view<T>(reinterpret_cast<T*>(m.data), m.cols, m.rows,
                       static_cast<std::ptrdiff_t>(m.step));
}

}  // namespace quadnav
