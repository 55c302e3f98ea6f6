// Shared test helpers: allocation counting, guarded images, seeded random fill, data paths.
#pragma once

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "quadnav/image/view.hpp"

namespace quadnav_test {

extern std::atomic<long long> g_allocations;

/// Counts global operator new calls made after its construction.
class alloc_counter {
 public:
  alloc_counter() noexcept : start_(g_allocations.load()) {}
  long long count() const noexcept { return g_allocations.load() - start_; }

 private:
  long long start_;
};

/// An 8-bit image with padding on every side filled with a known byte, to catch kernels that
/// read or write outside [0,width) x [0,height) or past a row's end into the stride.
class guarded_image {
 public:
  static constexpr int k_guard = 32;
  static constexpr std::uint8_t k_guard_byte = 0xA5;

  guarded_image(int width, int height, int extra_stride = 13)
      : width_(width),
        height_(height),
        stride_(width + extra_stride + 2 * k_guard),
        bytes_(static_cast<std::size_t>(stride_) * static_cast<std::size_t>(height + 2 * k_guard),
               k_guard_byte) {}

  quadnav::gray8_view view() noexcept {
    return quadnav::gray8_view(bytes_.data() + offset(), width_, height_, stride_);
  }
  quadnav::const_gray8_view cview() const noexcept {
    return quadnav::const_gray8_view(bytes_.data() + offset(), width_, height_, stride_);
  }
  void fill_random(std::uint32_t seed) {
    std::mt19937 rng(seed);
    auto v = view();
    for (int y = 0; y < height_; ++y)
      for (int x = 0; x < width_; ++x) v(x, y) = static_cast<std::uint8_t>(rng() & 0xFFu);
  }
  void fill(std::uint8_t value) {
    auto v = view();
    for (int y = 0; y < height_; ++y)
      for (int x = 0; x < width_; ++x) v(x, y) = value;
  }
  /// True when every byte outside the pixels still holds the guard byte.
  bool guards_intact() const {
    for (std::size_t i = 0; i < bytes_.size(); ++i) {
      const long long r = static_cast<long long>(i) / stride_ - k_guard;
      const long long c = static_cast<long long>(i) % stride_ - k_guard;
      const bool inside = r >= 0 && r < height_ && c >= 0 && c < width_;
      if (!inside && bytes_[i] != k_guard_byte) return false;
    }
    return true;
  }
  bool same_pixels(const guarded_image& other) const {
    if (other.width_ != width_ || other.height_ != height_) return false;
    auto a = cview();
    auto b = other.cview();
    for (int y = 0; y < height_; ++y)
      for (int x = 0; x < width_; ++x)
        if (a(x, y) != b(x, y)) return false;
    return true;
  }
  int width() const noexcept { return width_; }
  int height() const noexcept { return height_; }

 private:
  std::size_t offset() const noexcept {
    return static_cast<std::size_t>(k_guard) * static_cast<std::size_t>(stride_) + k_guard;
  }
  int width_, height_, stride_;
  std::vector<std::uint8_t> bytes_;
};

/// Sizes straddling the vector widths (15/16/17, 31/32/33, 63/64/65) plus odd frames.
struct size2 {
  int w, h;
};
inline const std::vector<size2>& awkward_sizes() {
  static const std::vector<size2> sizes = {{1, 1},   {15, 2},  {16, 1},    {17, 5},   {31, 3},
                                           {32, 4},  {33, 3},  {63, 2},    {64, 3},   {65, 7},
                                           {127, 2}, {129, 3}, {320, 240}, {329, 231}};
  return sizes;
}

inline bool file_exists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0;
}
/// A data root: the environment variable `env` when it is set and not empty, else the folder
/// the build configured.
inline std::string data_root(const char* env, const char* configured) {
  const char* v = std::getenv(env);
  return std::string(v != nullptr && *v != '\0' ? v : configured);
}
inline std::string test_data(const std::string& name) {
  return std::string(QUADNAV_TEST_DATA_DIR) + "/" + name;
}
inline std::string shared_data(const std::string& name) {
  return data_root("QUADNAV_SHARED_DATA_DIR", QUADNAV_SHARED_DATA_DIR) + "/" + name;
}
inline std::string opencv_doc_data(const std::string& name) {
  return data_root("QUADNAV_OPENCV_DOC_DATA_DIR", QUADNAV_OPENCV_DOC_DATA_DIR) + "/" + name;
}

/// Records that the running test case stopped early because `missing` is not there. When a run
/// has no failure and at least one such case, the test binary exits with
/// QUADNAV_TEST_SKIP_EXIT_CODE, which ctest reports as "Not Run (Skipped)" (test_main.cpp).
void note_skipped(const std::string& missing);

}  // namespace quadnav_test

/// Skips the rest of a test case, saying why, when an optional data file is missing; the binary
/// then reports itself skipped rather than passed (see note_skipped).
#define QUADNAV_REQUIRE_DATA(path)                             \
  do {                                                         \
    if (!quadnav_test::file_exists(path)) {                    \
      MESSAGE("skipped: optional data not found: " << (path)); \
      quadnav_test::note_skipped(path);                        \
      return;                                                  \
    }                                                          \
  } while (false)
