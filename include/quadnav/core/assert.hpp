/// @file
/// Contract checks: an always-on `QUADNAV_ENSURE` with a replaceable failure handler, and a
/// debug-only `QUADNAV_ASSERT`.
///
/// Recoverable conditions (bad input from a sensor or a file) are values (`quadnav::status`);
/// these macros are for broken preconditions, where carrying on would corrupt state.
#pragma once

#include <cstdio>
#include <cstdlib>

#include "quadnav/config.hpp"

namespace quadnav {

/// Called when an ensure fails. Must not return (it may abort, reset the board, or longjmp).
using failure_handler_t = void (*)(const char* file, int line, const char* condition,
                                   const char* message);

namespace detail {

[[noreturn]] inline void default_failure_handler(const char* file, int line, const char* condition,
                                                 const char* message) {
  std::fprintf(stderr, "quadnav: %s:%d: check failed: %s: %s\n", file, line, condition, message);
  std::fflush(stderr);
  std::abort();
}

inline failure_handler_t& failure_handler_slot() noexcept {
  static failure_handler_t handler = &default_failure_handler;
  return handler;
}

[[noreturn]] inline void fail(const char* file, int line, const char* condition,
                              const char* message) {
  failure_handler_slot()(file, line, condition, message);
  // A handler that returns breaks the contract; stop here all the same.
  std::abort();
}

}  // namespace detail

/// Replaces the failure handler and returns the previous one. Not thread-safe: set it at start-up.
inline failure_handler_t set_failure_handler(failure_handler_t handler) noexcept {
  failure_handler_t previous = detail::failure_handler_slot();
  detail::failure_handler_slot() = handler != nullptr ? handler : &detail::default_failure_handler;
  return previous;
}

}  // namespace quadnav

/// Always-on precondition check: calls the failure handler with `msg` when `cond` is false.
#define QUADNAV_ENSURE(cond, msg)                                \
  do {                                                           \
    if (QUADNAV_UNLIKELY(!(cond))) {                             \
      ::quadnav::detail::fail(__FILE__, __LINE__, #cond, (msg)); \
    }                                                            \
  } while (false)

/// Debug-only check (compiled out under NDEBUG unless QUADNAV_ENABLE_ASSERTS is 1).
#if !defined(NDEBUG) || (defined(QUADNAV_ENABLE_ASSERTS) && QUADNAV_ENABLE_ASSERTS)
#define QUADNAV_ASSERT(cond, msg) QUADNAV_ENSURE(cond, msg)
#else
#define QUADNAV_ASSERT(cond, msg) static_cast<void>(sizeof(cond))
#endif
