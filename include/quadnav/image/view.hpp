/// @file
/// Non-owning image views: a pointer, a width and height in pixels, and a row stride in bytes.
///
/// Views never allocate and never own. Kernels take `image_view<const T>` for inputs and
/// `image_view<T>` for outputs; `validate()` turns a malformed view into a status that names the
/// fault, so that bad frames from a driver are reported, not dereferenced.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "quadnav/core/assert.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav {

/// A 2-D view of pixels of type `T` (`T` may be const).
template <class T>
class image_view {
 public:
  using pixel_type = T;
  using byte_type = std::conditional_t<std::is_const_v<T>, const std::uint8_t, std::uint8_t>;

  constexpr image_view() noexcept = default;
  /// `stride_bytes` is the distance between the starts of two rows; it must be at least
  /// `width * sizeof(T)` and a multiple of `sizeof(T)` (checked by validate()).
  constexpr image_view(T* data, int width, int height, std::ptrdiff_t stride_bytes) noexcept
      : data_(data), width_(width), height_(height), stride_(stride_bytes) {}
  /// A tightly packed view (stride = width * sizeof(T)).
  constexpr image_view(T* data, int width, int height) noexcept
      : image_view(data, width, height,
                   static_cast<std::ptrdiff_t>(width) * static_cast<std::ptrdiff_t>(sizeof(T))) {}

  /// A const view of a mutable one.
  template <class U, class = std::enable_if_t<std::is_same_v<const U, T> && !std::is_const_v<U>>>
  constexpr image_view(const image_view<U>& other) noexcept  // NOLINT(google-explicit-constructor)
      : data_(other.data()),
        width_(other.width()),
        height_(other.height()),
        stride_(other.stride()) {}

  constexpr T* data() const noexcept { return data_; }
  constexpr int width() const noexcept { return width_; }
  constexpr int height() const noexcept { return height_; }
  constexpr std::ptrdiff_t stride() const noexcept { return stride_; }
  constexpr bool empty() const noexcept { return data_ == nullptr || width_ <= 0 || height_ <= 0; }
  constexpr std::size_t pixel_count() const noexcept {
    return static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_);
  }

  /// Pointer to the first pixel of row `y` (0 <= y < height, unchecked in release builds).
  T* row(int y) const noexcept {
    QUADNAV_ASSERT(y >= 0 && y < height_, "image_view::row out of range");
    return reinterpret_cast<T*>(reinterpret_cast<byte_type*>(data_) +
                                static_cast<std::ptrdiff_t>(y) * stride_);
  }
  T& operator()(int x, int y) const noexcept {
    QUADNAV_ASSERT(x >= 0 && x < width_, "image_view pixel out of range");
    return row(y)[x];
  }

  /// The rectangle [x, x+w) x [y, y+h), which must lie inside the view.
  image_view sub(int x, int y, int w, int h) const noexcept {
    QUADNAV_ASSERT(x >= 0 && y >= 0 && w >= 0 && h >= 0 && x + w <= width_ && y + h <= height_,
                   "image_view::sub outside the view");
    return image_view(row(y) + x, w, h, stride_);
  }

  /// Checks the view: non-null, at least `min_width` x `min_height`, a stride that holds a row
  /// and is a multiple of the pixel size. Returns a status naming the first fault.
  constexpr status validate(int min_width = 1, int min_height = 1) const noexcept {
    if (data_ == nullptr) {
      return width_ == 0 && height_ == 0 ? status(errc::empty_input, "the image is empty")
                                         : status(errc::null_pointer, "the image data is null");
    }
    if (width_ <= 0 || height_ <= 0) return status(errc::empty_input, "the image is empty");
    if (width_ < min_width || height_ < min_height) {
      return status(errc::bad_size, "the image is smaller than the operation needs");
    }
    if (stride_ < static_cast<std::ptrdiff_t>(width_) * static_cast<std::ptrdiff_t>(sizeof(T))) {
      return status(errc::bad_stride, "the row stride is smaller than a row");
    }
    if (stride_ % static_cast<std::ptrdiff_t>(sizeof(T)) != 0) {
      return status(errc::bad_stride, "the row stride is not a multiple of the pixel size");
    }
    return status::success();
  }

 private:
  T* data_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  std::ptrdiff_t stride_ = 0;
};

using gray8_view = image_view<std::uint8_t>;
using const_gray8_view = image_view<const std::uint8_t>;

/// True when two views share any byte (used by kernels that allow only exact in-place use).
template <class T, class U>
bool overlaps(const image_view<T>& a, const image_view<U>& b) noexcept {
  if (a.empty() || b.empty()) return false;
  auto begin = [](const auto& v) { return reinterpret_cast<std::uintptr_t>(v.data()); };
  auto end = [](const auto& v) {
    return reinterpret_cast<std::uintptr_t>(v.row(v.height() - 1) + v.width());
  };
  return begin(a) < end(b) && begin(b) < end(a);
}

/// True when `a` and `b` are the same pixels (exact in-place use).
template <class T, class U>
bool same_pixels(const image_view<T>& a, const image_view<U>& b) noexcept {
  return static_cast<const void*>(a.data()) == static_cast<const void*>(b.data()) &&
         a.width() == b.width() && a.height() == b.height() && a.stride() == b.stride();
}

/// An owning image for tools, tests and set-up code: allocates once, at construction.
/// Per-frame code works on views of images made before the loop starts.
template <class T>
class image_buffer {
 public:
  image_buffer() = default;
  /// `stride_pixels` >= width lets tests build padded rows; 0 means packed.
  image_buffer(int width, int height, int stride_pixels = 0)
      : width_(width),
        height_(height),
        stride_px_(stride_pixels > 0 ? stride_pixels : width),
        pixels_(static_cast<std::size_t>(stride_px_) * static_cast<std::size_t>(height)) {
    QUADNAV_ENSURE(width >= 0 && height >= 0 && stride_px_ >= width, "bad image dimensions");
  }

  int width() const noexcept { return width_; }
  int height() const noexcept { return height_; }
  std::ptrdiff_t stride() const noexcept {
    return static_cast<std::ptrdiff_t>(stride_px_) * static_cast<std::ptrdiff_t>(sizeof(T));
  }
  T* data() noexcept { return pixels_.data(); }
  const T* data() const noexcept { return pixels_.data(); }
  image_view<T> view() noexcept { return image_view<T>(pixels_.data(), width_, height_, stride()); }
  image_view<const T> view() const noexcept {
    return image_view<const T>(pixels_.data(), width_, height_, stride());
  }
  image_view<const T> cview() const noexcept { return view(); }
  T& operator()(int x, int y) noexcept { return view()(x, y); }
  const T& operator()(int x, int y) const noexcept { return view()(x, y); }

 private:
  int width_ = 0;
  int height_ = 0;
  int stride_px_ = 0;
  std::vector<T> pixels_;
};

using gray8_image = image_buffer<std::uint8_t>;

}  // namespace quadnav
