// Replay of a recorded EuRoC/ASL folder (mav0/cam0, mav0/cam1, mav0/imu0): the camera and IMU
// sources of the Jetson example on recorded data. Opening reads the csv indexes (with
// camera::list_euroc_stereo_pairs: the pairs both cameras list, whose files exist) and the IMU
// (set-up time: this allocates). Each frame is decoded with OpenCV imgcodecs (the only use of
// imgcodecs in the example; the decoder allocates inside OpenCV, which a camera driver source
// does not) and copied into the source's pre-allocated buffers.
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "quadnav/camera/euroc_folder.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "sources.hpp"

namespace quadnav_jetson {

class euroc_replay final : public camera_source, public imu_source {
 public:
  /// Opens `folder` (the one holding mav0/). Reads cam0/cam1 data.csv, pairs frames by
  /// timestamp, reads imu0/data.csv, and decodes the first pair to learn the frame size.
  quadnav::status open(const std::string& folder) {
    const std::string mav = folder + "/mav0";
    // The library's EuRoC index reader: a malformed row names its file and line (diagnostic()).
    auto pairs = quadnav::camera::list_euroc_stereo_pairs(mav, &report_, &diagnostic_);
    if (!pairs.has_value()) return pairs.error();
    pairs_ = std::move(*pairs);
    const std::string imu_path = mav + "/imu0/data.csv";
    QUADNAV_TRY(quadnav::imu::read_euroc_imu_csv(imu_path.c_str(), imu_));
    cv::Mat first = cv::imread(pairs_[0].left, cv::IMREAD_GRAYSCALE);
    if (first.empty())
      return quadnav::status(quadnav::errc::io_error, "cannot decode the first frame");
    width_ = first.cols;
    height_ = first.rows;
    const std::size_t bytes = static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_);
    left_buf_.assign(bytes, 0);
    right_buf_.assign(bytes, 0);
    return quadnav::status::success();
  }

  std::size_t frame_count() const noexcept { return pairs_.size(); }
  std::size_t imu_count() const noexcept { return imu_.size(); }
  std::int64_t first_frame_ns() const noexcept {
    return pairs_.empty() ? 0 : pairs_[0].timestamp_ns;
  }

  quadnav::status next(stereo_frame& out) noexcept override {
    if (frame_ >= pairs_.size())
      return quadnav::status(quadnav::errc::empty_input, "end of the recording");
    const quadnav::camera::euroc_stereo_pair& p = pairs_[frame_];
    QUADNAV_TRY(decode(p.left, left_buf_));
    QUADNAV_TRY(decode(p.right, right_buf_));
    ++frame_;
    out.t_ns = p.timestamp_ns;
    out.left = quadnav::const_gray8_view(left_buf_.data(), width_, height_);
    out.right = quadnav::const_gray8_view(right_buf_.data(), width_, height_);
    return quadnav::status::success();
  }
  quadnav::status next(std::int64_t until_ns,
                       quadnav::imu::imu_sample<double>& out) noexcept override {
    if (imu_next_ >= imu_.size() || imu_[imu_next_].t_ns > until_ns) {
      return quadnav::status(quadnav::errc::empty_input, "no IMU sample pending");
    }
    out = imu_[imu_next_++];
    return quadnav::status::success();
  }
  /// After a failed `open`: which file and line, or why (empty when the status says it all).
  const std::string& diagnostic() const noexcept { return diagnostic_; }
  /// What the index reader left out (frames listed by one camera only, absent files).
  const quadnav::camera::euroc_pair_report& pairing() const noexcept { return report_; }
  int width() const noexcept override { return width_; }
  int height() const noexcept override { return height_; }
  const char* name() const noexcept override { return "EuRoC replay"; }

 private:
  quadnav::status decode(const std::string& path, std::vector<std::uint8_t>& dst) noexcept {
    cv::Mat m = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (m.empty()) return quadnav::status(quadnav::errc::io_error, "cannot decode a frame");
    if (m.cols != width_ || m.rows != height_) {
      return quadnav::status(quadnav::errc::bad_size, "a frame differs in size from the first");
    }
    for (int y = 0; y < height_; ++y) {
      std::memcpy(dst.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width_),
                  m.ptr<std::uint8_t>(y), static_cast<std::size_t>(width_));
    }
    return quadnav::status::success();
  }

  std::vector<quadnav::camera::euroc_stereo_pair> pairs_;
  quadnav::camera::euroc_pair_report report_{};
  std::string diagnostic_;
  std::vector<quadnav::imu::imu_sample<double>> imu_;
  std::vector<std::uint8_t> left_buf_, right_buf_;
  int width_ = 0, height_ = 0;
  std::size_t frame_ = 0, imu_next_ = 0;
};

}  // namespace quadnav_jetson
