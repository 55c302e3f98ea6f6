// Per-stage latency statistics of the Jetson example: each stage keeps its samples in a buffer
// sized before the loop starts (no allocation while running); the summary (median, p99, max)
// is computed once at the end.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <vector>

namespace quadnav_jetson {

class stage_stats {
 public:
  stage_stats(const char* name, std::size_t capacity) : name_(name) { ms_.reserve(capacity); }
  /// Records one duration (dropped when the buffer is full: never reallocates).
  void add(double ms) noexcept {
    if (ms_.size() < ms_.capacity()) ms_.push_back(ms);
  }
  const char* name() const noexcept { return name_; }
  std::size_t count() const noexcept { return ms_.size(); }
  struct summary {
    double median = 0, p99 = 0, max = 0, mean = 0;
  };
  /// Median and p99 by the nearest-rank method. Allocates (end of run only).
  summary summarise() const {
    summary s;
    if (ms_.empty()) return s;
    std::vector<double> v = ms_;
    std::sort(v.begin(), v.end());
    auto rank = [&](double q) {
      const std::size_t k = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
      return v[k == 0 ? 0 : k - 1];
    };
    s.median = v.size() % 2 == 1 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
    s.p99 = rank(0.99);
    s.max = v.back();
    double sum = 0;
    for (double x : v) sum += x;
    s.mean = sum / static_cast<double>(v.size());
    return s;
  }

 private:
  const char* name_;
  std::vector<double> ms_;
};

/// Times a scope into a stage.
class stage_timer {
 public:
  explicit stage_timer(stage_stats& s) noexcept : s_(s), t0_(std::chrono::steady_clock::now()) {}
  ~stage_timer() {
    s_.add(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0_).count());
  }
  stage_timer(const stage_timer&) = delete;
  stage_timer& operator=(const stage_timer&) = delete;

 private:
  stage_stats& s_;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace quadnav_jetson
