/// @file
/// Stereo extraction: the left and right frames extracted concurrently, the right one on a
/// worker thread started at construction (std::thread plus a condition variable; nothing is
/// allocated per frame after the first frame of a size, or after prepare()).
#pragma once

#include <condition_variable>
#include <cstddef>
#include <mutex>
#include <thread>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/features/orb.hpp"

namespace quadnav::features {

/// The outputs of the last stereo pair (owned, sized at construction).
struct stereo_orb_outputs {
  std::vector<orb_keypoint> left_keypoints, right_keypoints;
  std::vector<orb_descriptor> left_descriptors, right_descriptors;
  std::size_t left_count = 0, right_count = 0;
};

/// Two extractors with the same policies and parameters; see orb_extractor for the policies.
template <class Enhancement = image::no_enhancement,
          class PyramidKernel = image::bilinear_kernel<kernel_backend_t<features::best_backend>>,
          class Detector = simd_fast<features::best_backend>>
class stereo_orb_extractor {
 public:
  using extractor_type = orb_extractor<Enhancement, PyramidKernel, Detector>;

  /// Allocates the outputs and starts the worker thread.
  explicit stereo_orb_extractor(const orb_params& p = {}) : left_(p), right_(p) {
    const std::size_t cap = extractor_type::max_keypoints_for(p);
    out_.left_keypoints.resize(cap);
    out_.right_keypoints.resize(cap);
    out_.left_descriptors.resize(cap);
    out_.right_descriptors.resize(cap);
    worker_ = std::thread([this] { work(); });
  }
  stereo_orb_extractor(const stereo_orb_extractor&) = delete;
  stereo_orb_extractor& operator=(const stereo_orb_extractor&) = delete;
  ~stereo_orb_extractor() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_.notify_all();
    worker_.join();
  }

  /// Allocates both extractors for `width` x `height` frames (otherwise the first pair does).
  status prepare(int width, int height) {
    QUADNAV_TRY(left_.prepare(width, height));
    return right_.prepare(width, height);
  }

  /// Extracts `left` here and `right` on the worker, and waits for both. The frames must stay
  /// valid until it returns. Returns the first error of the two (left first).
  status extract(const_gray8_view left, const_gray8_view right) noexcept {
    {
      std::lock_guard<std::mutex> lock(m_);
      right_image_ = right;
      pending_ = true;
      done_ = false;
    }
    cv_.notify_all();
    auto l = left_.extract(left, out_.left_keypoints, out_.left_descriptors);
    {
      std::unique_lock<std::mutex> lock(m_);
      cv_.wait(lock, [this] { return done_; });
    }
    if (!l.has_value()) return l.error();
    out_.left_count = *l;
    if (!right_status_.ok()) return right_status_;
    out_.right_count = right_count_;
    return status::success();
  }

  const stereo_orb_outputs& outputs() const noexcept { return out_; }
  extractor_type& left() noexcept { return left_; }
  extractor_type& right() noexcept { return right_; }

 private:
  void work() {
    std::unique_lock<std::mutex> lock(m_);
    for (;;) {
      cv_.wait(lock, [this] { return pending_ || stop_; });
      if (stop_) return;
      pending_ = false;
      const const_gray8_view img = right_image_;
      lock.unlock();
      auto r = right_.extract(img, out_.right_keypoints, out_.right_descriptors);
      lock.lock();
      right_status_ = r.error();
      right_count_ = r.value_or(0);
      done_ = true;
      cv_.notify_all();
    }
  }

  extractor_type left_, right_;
  stereo_orb_outputs out_;
  std::mutex m_;
  std::condition_variable cv_;
  bool pending_ = false, done_ = false, stop_ = false;
  const_gray8_view right_image_;
  status right_status_{};
  std::size_t right_count_ = 0;
  std::thread worker_;
};

}  // namespace quadnav::features
