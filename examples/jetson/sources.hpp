// Sensor sources of the Jetson example: small interfaces so that the 20 Hz loop does not care
// whether frames come from a camera driver (v4l2_source.hpp) or a recorded EuRoC-format folder
// (replay_source.hpp). Sources own their frame buffers, allocated when they open; `next` hands
// out views into them that stay valid until the following call.
#pragma once

#include <cstdint>

#include "quadnav/core/status.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav_jetson {

/// A stereo pair: exposure time and the left/right 8-bit images (views into the source).
struct stereo_frame {
  std::int64_t t_ns = 0;
  quadnav::const_gray8_view left;
  quadnav::const_gray8_view right;
};

/// A camera: `next` blocks until the next stereo pair (or returns errc::empty_input at the end
/// of a recording). Implementations pre-allocate their buffers in their constructor or open().
class camera_source {
 public:
  virtual ~camera_source() = default;
  virtual quadnav::status next(stereo_frame& out) noexcept = 0;
  virtual int width() const noexcept = 0;
  virtual int height() const noexcept = 0;
  virtual const char* name() const noexcept = 0;
};

/// An IMU: `next` returns samples in time order; `errc::empty_input` when none is pending.
class imu_source {
 public:
  virtual ~imu_source() = default;
  /// The next sample with t_ns <= `until_ns`, or errc::empty_input if there is none (yet).
  virtual quadnav::status next(std::int64_t until_ns,
                               quadnav::imu::imu_sample<double>& out) noexcept = 0;
};

}  // namespace quadnav_jetson
