/// @file
/// A vector with its capacity in the type and its storage inline (ETL's `etl::vector` idea):
/// no heap, ever. `push_back` on a full vector returns false instead of growing.
#pragma once

#include <cstddef>
#include <new>
#include <type_traits>
#include <utility>

#include "quadnav/core/assert.hpp"
#include "quadnav/core/span.hpp"

namespace quadnav {

/// Up to `Capacity` elements of `T`, stored inline.
template <class T, std::size_t Capacity>
class static_vector {
  static_assert(Capacity > 0, "static_vector needs a capacity");

 public:
  using value_type = T;
  using size_type = std::size_t;
  using iterator = T*;
  using const_iterator = const T*;

  static_vector() noexcept = default;
  static_vector(const static_vector& other) noexcept(std::is_nothrow_copy_constructible_v<T>) {
    for (const T& v : other) emplace_back_unchecked(v);
  }
  static_vector& operator=(const static_vector& other) {
    if (this != &other) {
      clear();
      for (const T& v : other) emplace_back_unchecked(v);
    }
    return *this;
  }
  ~static_vector() { clear(); }

  static constexpr size_type capacity() noexcept { return Capacity; }
  size_type size() const noexcept { return size_; }
  bool empty() const noexcept { return size_ == 0; }
  bool full() const noexcept { return size_ == Capacity; }

  T* data() noexcept { return std::launder(reinterpret_cast<T*>(storage_)); }
  const T* data() const noexcept { return std::launder(reinterpret_cast<const T*>(storage_)); }
  T* begin() noexcept { return data(); }
  T* end() noexcept { return data() + size_; }
  const T* begin() const noexcept { return data(); }
  const T* end() const noexcept { return data() + size_; }

  T& operator[](size_type i) noexcept {
    QUADNAV_ASSERT(i < size_, "static_vector index out of range");
    return data()[i];
  }
  const T& operator[](size_type i) const noexcept {
    QUADNAV_ASSERT(i < size_, "static_vector index out of range");
    return data()[i];
  }
  T& back() noexcept { return (*this)[size_ - 1]; }
  const T& back() const noexcept { return (*this)[size_ - 1]; }

  /// Appends; returns false (and changes nothing) when full.
  template <class... Args>
  [[nodiscard]] bool emplace_back(Args&&... args) noexcept(
      std::is_nothrow_constructible_v<T, Args...>) {
    if (size_ == Capacity) return false;
    emplace_back_unchecked(std::forward<Args>(args)...);
    return true;
  }
  [[nodiscard]] bool push_back(const T& v) noexcept(std::is_nothrow_copy_constructible_v<T>) {
    return emplace_back(v);
  }
  void pop_back() noexcept {
    QUADNAV_ASSERT(size_ > 0, "pop_back on an empty static_vector");
    data()[--size_].~T();
  }
  /// Shrinks to `n` elements (n <= size()).
  void truncate(size_type n) noexcept {
    while (size_ > n) pop_back();
  }
  void clear() noexcept { truncate(0); }

  span<T> as_span() noexcept { return span<T>(data(), size_); }
  span<const T> as_span() const noexcept { return span<const T>(data(), size_); }

 private:
  template <class... Args>
  void emplace_back_unchecked(Args&&... args) {
    ::new (static_cast<void*>(data() + size_)) T(std::forward<Args>(args)...);
    ++size_;
  }

  alignas(T) unsigned char storage_[sizeof(T) * Capacity];
  size_type size_ = 0;
};

}  // namespace quadnav
