// Helpers of the libFuzzer targets: an invariant check that aborts (libFuzzer then keeps the
// input as a crash), line counting as the readers count, and "<name>:<line>:" message checks.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <string_view>

#define QUADNAV_FUZZ_CHECK(cond)                                                              \
  do {                                                                                        \
    if (!(cond)) {                                                                            \
      std::fprintf(stderr, "fuzz invariant failed: %s (%s:%d)\n", #cond, __FILE__, __LINE__); \
      std::abort();                                                                           \
    }                                                                                         \
  } while (false)

namespace quadnav_fuzz {

inline std::string_view as_text(const std::uint8_t* data, std::size_t size) noexcept {
  return {reinterpret_cast<const char*>(data), size};
}

/// Lines as the readers count them: split at '\n', a last line without one counts.
inline std::size_t count_lines(std::string_view text) noexcept {
  std::size_t n = 0;
  for (char c : text) n += c == '\n' ? 1u : 0u;
  if (!text.empty() && text.back() != '\n') ++n;
  return n;
}

/// True when `msg` is "<name>:<N>:..." with 1 <= N <= max_line.
inline bool names_line(const char* msg, const std::string& name, std::size_t max_line) noexcept {
  if (std::strncmp(msg, name.c_str(), name.size()) != 0 || msg[name.size()] != ':') return false;
  const char* p = msg + name.size() + 1;
  std::size_t n = 0;
  int digits = 0;
  while (*p >= '0' && *p <= '9' && digits < 12) {
    n = n * 10u + static_cast<std::size_t>(*p++ - '0');
    ++digits;
  }
  return digits > 0 && *p == ':' && n >= 1 && n <= max_line;
}

/// True when `msg` is "<name>: <what>" (a whole-file message, no line).
inline bool names_file(const char* msg, const std::string& name) noexcept {
  return std::strncmp(msg, name.c_str(), name.size()) == 0 && msg[name.size()] == ':' &&
         msg[name.size() + 1] == ' ' && msg[name.size() + 2] != '\0';
}

}  // namespace quadnav_fuzz
