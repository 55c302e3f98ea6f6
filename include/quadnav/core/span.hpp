/// @file
/// A minimal non-owning contiguous range for C++17 (std::span arrives in C++20).
#pragma once

#include <cstddef>
#include <type_traits>

#include "quadnav/core/assert.hpp"

namespace quadnav {

/// A pointer and a length. Never owns, never allocates.
template <class T>
class span {
 public:
  using element_type = T;
  using value_type = std::remove_cv_t<T>;
  using size_type = std::size_t;
  using iterator = T*;

  constexpr span() noexcept = default;
  constexpr span(T* data, size_type size) noexcept : data_(data), size_(size) {}
  template <std::size_t N>
  constexpr span(T (&array)[N]) noexcept : data_(array), size_(N) {}  // NOLINT
  /// Any contiguous container with data() and size() (std::vector, std::array, static_vector).
  template <class C, class = decltype(std::declval<C&>().data()),
            class = std::enable_if_t<std::is_convertible_v<
                std::remove_pointer_t<decltype(std::declval<C&>().data())> (*)[], T (*)[]>>>
  constexpr span(C& c) noexcept : data_(c.data()), size_(c.size()) {}  // NOLINT

  constexpr T* data() const noexcept { return data_; }
  constexpr size_type size() const noexcept { return size_; }
  constexpr bool empty() const noexcept { return size_ == 0; }
  constexpr T* begin() const noexcept { return data_; }
  constexpr T* end() const noexcept { return data_ + size_; }
  constexpr T& operator[](size_type i) const noexcept {
    QUADNAV_ASSERT(i < size_, "span index out of range");
    return data_[i];
  }
  constexpr span first(size_type n) const noexcept {
    QUADNAV_ASSERT(n <= size_, "span::first beyond the end");
    return span(data_, n);
  }
  constexpr span subspan(size_type offset, size_type n) const noexcept {
    QUADNAV_ASSERT(offset + n <= size_, "span::subspan beyond the end");
    return span(data_ + offset, n);
  }

 private:
  T* data_ = nullptr;
  size_type size_ = 0;
};

}  // namespace quadnav
