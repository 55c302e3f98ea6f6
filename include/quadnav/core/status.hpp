/// @file
/// Recoverable errors as values: `errc`, `status` and `expected<T>`.
///
/// Every fallible operation in quadnav returns one of these instead of throwing. A `status`
/// carries a code and a static, human-readable message naming what was wrong; it never
/// allocates. Functions that return a failed status leave their outputs and the object's state
/// as they were, unless their documentation says otherwise.
#pragma once

#include <cstdint>
#include <new>
#include <type_traits>
#include <utility>

#include "quadnav/core/assert.hpp"

namespace quadnav {

/// Error codes shared by every module.
enum class errc : std::uint8_t {
  ok = 0,
  invalid_argument,       ///< a parameter is out of its documented range
  empty_input,            ///< an image, buffer or file holds no data
  null_pointer,           ///< a required pointer is null
  bad_size,               ///< dimensions too small, too large or mismatched
  bad_stride,             ///< a row stride smaller than the row or not a multiple of the pixel
  unsupported_format,     ///< a pixel type, channel count or file format quadnav does not take
  not_finite,             ///< a NaN or infinity in a measurement
  out_of_order,           ///< a timestamp that does not increase
  time_gap,               ///< a gap between samples larger than allowed
  too_old,                ///< a delayed measurement older than the history holds
  not_initialized,        ///< the object needs an initialisation step first
  not_positive_definite,  ///< a covariance or innovation matrix failed its factorisation
  rejected_by_gate,       ///< a measurement failed its Mahalanobis gate
  capacity_exceeded,      ///< a fixed-capacity container is full
  parse_error,            ///< a malformed line or field in a file
  io_error,               ///< a file could not be opened, read or written
  not_converged,          ///< an iteration stopped before meeting its tolerance
};

/// The name of an error code, e.g. "bad_stride".
constexpr const char* to_string(errc code) noexcept {
  switch (code) {
    case errc::ok:
      return "ok";
    case errc::invalid_argument:
      return "invalid_argument";
    case errc::empty_input:
      return "empty_input";
    case errc::null_pointer:
      return "null_pointer";
    case errc::bad_size:
      return "bad_size";
    case errc::bad_stride:
      return "bad_stride";
    case errc::unsupported_format:
      return "unsupported_format";
    case errc::not_finite:
      return "not_finite";
    case errc::out_of_order:
      return "out_of_order";
    case errc::time_gap:
      return "time_gap";
    case errc::too_old:
      return "too_old";
    case errc::not_initialized:
      return "not_initialized";
    case errc::not_positive_definite:
      return "not_positive_definite";
    case errc::rejected_by_gate:
      return "rejected_by_gate";
    case errc::capacity_exceeded:
      return "capacity_exceeded";
    case errc::parse_error:
      return "parse_error";
    case errc::io_error:
      return "io_error";
    case errc::not_converged:
      return "not_converged";
  }
  return "unknown";
}

/// The outcome of an operation: a code plus a static message (never owned, never allocated).
class [[nodiscard]] status {
 public:
  constexpr status() noexcept = default;
  constexpr status(errc code, const char* message) noexcept : code_(code), message_(message) {}

  /// The success value.
  static constexpr status success() noexcept { return status{}; }

  constexpr bool ok() const noexcept { return code_ == errc::ok; }
  constexpr explicit operator bool() const noexcept { return ok(); }
  constexpr errc code() const noexcept { return code_; }
  /// A sentence saying what went wrong ("" on success).
  constexpr const char* message() const noexcept { return message_; }

  friend constexpr bool operator==(status a, errc b) noexcept { return a.code_ == b; }
  friend constexpr bool operator!=(status a, errc b) noexcept { return a.code_ != b; }

 private:
  errc code_ = errc::ok;
  const char* message_ = "";
};

/// A value or the status that explains its absence (a small `std::expected` for C++17).
template <class T>
class [[nodiscard]] expected {
  static_assert(!std::is_reference_v<T>, "expected<T&> is not supported");

 public:
  using value_type = T;

  /// Holds a value.
  constexpr expected(const T& value) noexcept(std::is_nothrow_copy_constructible_v<T>)
      : has_value_(true) {
    ::new (static_cast<void*>(&storage_.value)) T(value);
  }
  constexpr expected(T&& value) noexcept(std::is_nothrow_move_constructible_v<T>)
      : has_value_(true) {
    ::new (static_cast<void*>(&storage_.value)) T(std::move(value));
  }
  /// Holds an error; `s` must not be a success.
  expected(status s) noexcept
      : has_value_(false), error_(s) {  // NOLINT(google-explicit-constructor)
    QUADNAV_ENSURE(!s.ok(), "expected<T> built from a success status without a value");
  }
  expected(const expected& other) noexcept(std::is_nothrow_copy_constructible_v<T>)
      : has_value_(other.has_value_), error_(other.error_) {
    if (has_value_) ::new (static_cast<void*>(&storage_.value)) T(other.storage_.value);
  }
  expected(expected&& other) noexcept(std::is_nothrow_move_constructible_v<T>)
      : has_value_(other.has_value_), error_(other.error_) {
    if (has_value_) ::new (static_cast<void*>(&storage_.value)) T(std::move(other.storage_.value));
  }
  expected& operator=(const expected& other) {
    if (this != &other) {
      reset();
      has_value_ = other.has_value_;
      error_ = other.error_;
      if (has_value_) ::new (static_cast<void*>(&storage_.value)) T(other.storage_.value);
    }
    return *this;
  }
  expected& operator=(expected&& other) noexcept(std::is_nothrow_move_constructible_v<T>) {
    if (this != &other) {
      reset();
      has_value_ = other.has_value_;
      error_ = other.error_;
      if (has_value_)
        ::new (static_cast<void*>(&storage_.value)) T(std::move(other.storage_.value));
    }
    return *this;
  }
  ~expected() { reset(); }

  constexpr bool has_value() const noexcept { return has_value_; }
  constexpr explicit operator bool() const noexcept { return has_value_; }

  /// The value; calling it without one is a contract violation (QUADNAV_ENSURE).
  T& value() & {
    QUADNAV_ENSURE(has_value_, error_.message());
    return storage_.value;
  }
  const T& value() const& {
    QUADNAV_ENSURE(has_value_, error_.message());
    return storage_.value;
  }
  T&& value() && {
    QUADNAV_ENSURE(has_value_, error_.message());
    return std::move(storage_.value);
  }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

  /// The status: success when a value is held.
  constexpr status error() const noexcept { return has_value_ ? status::success() : error_; }

  template <class U>
  T value_or(U&& fallback) const& {
    return has_value_ ? storage_.value : static_cast<T>(std::forward<U>(fallback));
  }

 private:
  void reset() noexcept {
    if (has_value_) {
      storage_.value.~T();
      has_value_ = false;
    }
  }

  union storage_t {
    char none;
    T value;
    constexpr storage_t() noexcept : none(0) {}
    ~storage_t() {}
  } storage_;
  bool has_value_ = false;
  status error_{};
};

}  // namespace quadnav

/// Returns the status of `expr` from the enclosing function when it is not a success.
#define QUADNAV_TRY(expr)                            \
  do {                                               \
    ::quadnav::status quadnav_try_s_ = (expr);       \
    if (!quadnav_try_s_.ok()) return quadnav_try_s_; \
  } while (false)
