// A V4L2 camera source for real cameras (Linux only): memory-mapped streaming capture of a
// stereo camera that delivers both images side by side in one frame (as the Go1's and many USB
// stereo cameras do), in GREY or YUYV (the Y plane is taken). All buffers are mapped or
// allocated in open(); next() dequeues a driver buffer, copies the two halves into the
// source's own buffers and re-queues it, without allocating.
//
// It is compiled only where <linux/videodev2.h> exists (QUADNAV_JETSON_HAS_V4L2).
#pragma once

#if defined(__linux__) && defined(__has_include)
#if __has_include(<linux/videodev2.h>)
#define QUADNAV_JETSON_HAS_V4L2 1
#endif
#endif

#if defined(QUADNAV_JETSON_HAS_V4L2)

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include "sources.hpp"

namespace quadnav_jetson {

class v4l2_stereo_source final : public camera_source {
 public:
  v4l2_stereo_source() = default;
  v4l2_stereo_source(const v4l2_stereo_source&) = delete;
  v4l2_stereo_source& operator=(const v4l2_stereo_source&) = delete;
  ~v4l2_stereo_source() override { close_device(); }

  /// Opens `device` (e.g. /dev/video0) for side-by-side frames of `full_width` x `height`
  /// (each eye full_width / 2 wide) at `fps`, in GREY or else YUYV. Allocates and maps.
  quadnav::status open(const std::string& device, int full_width, int height, int fps) {
    if (full_width <= 0 || height <= 0 || full_width % 2 != 0) {
      return quadnav::status(quadnav::errc::invalid_argument,
                             "v4l2: need an even width and a height");
    }
    fd_ = ::open(device.c_str(), O_RDWR | O_NONBLOCK);
    if (fd_ < 0) return quadnav::status(quadnav::errc::io_error, "v4l2: cannot open the device");
    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    fmt.fmt.pix.width = static_cast<std::uint32_t>(full_width);
    fmt.fmt.pix.height = static_cast<std::uint32_t>(height);
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    fmt.fmt.pix.pixelformat = V4L2_PIX_FMT_GREY;
    if (xioctl(VIDIOC_S_FMT, &fmt) < 0 || fmt.fmt.pix.pixelformat != V4L2_PIX_FMT_GREY) {
      fmt.fmt.pix.pixelformat = V4L2_PIX_FMT_YUYV;
      if (xioctl(VIDIOC_S_FMT, &fmt) < 0 || fmt.fmt.pix.pixelformat != V4L2_PIX_FMT_YUYV) {
        return quadnav::status(quadnav::errc::unsupported_format, "v4l2: neither GREY nor YUYV");
      }
    }
    if (static_cast<int>(fmt.fmt.pix.width) != full_width ||
        static_cast<int>(fmt.fmt.pix.height) != height) {
      return quadnav::status(quadnav::errc::bad_size, "v4l2: the driver chose another frame size");
    }
    yuyv_ = fmt.fmt.pix.pixelformat == V4L2_PIX_FMT_YUYV;
    bytes_per_line_ = fmt.fmt.pix.bytesperline;
    v4l2_streamparm parm{};
    parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    parm.parm.capture.timeperframe.numerator = 1;
    parm.parm.capture.timeperframe.denominator = static_cast<std::uint32_t>(fps);
    static_cast<void>(xioctl(VIDIOC_S_PARM, &parm));  // best effort: not every driver has it
    v4l2_requestbuffers req{};
    req.count = 4;
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (xioctl(VIDIOC_REQBUFS, &req) < 0 || req.count < 2) {
      return quadnav::status(quadnav::errc::io_error, "v4l2: no mmap buffers");
    }
    for (std::uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = i;
      if (xioctl(VIDIOC_QUERYBUF, &b) < 0)
        return quadnav::status(quadnav::errc::io_error, "v4l2: QUERYBUF");
      void* p = ::mmap(nullptr, b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, b.m.offset);
      if (p == MAP_FAILED) return quadnav::status(quadnav::errc::io_error, "v4l2: mmap");
      maps_.push_back({p, b.length});
      if (xioctl(VIDIOC_QBUF, &b) < 0)
        return quadnav::status(quadnav::errc::io_error, "v4l2: QBUF");
    }
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(VIDIOC_STREAMON, &type) < 0)
      return quadnav::status(quadnav::errc::io_error, "v4l2: STREAMON");
    streaming_ = true;
    width_ = full_width / 2;
    height_ = height;
    const std::size_t eye = static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_);
    left_.assign(eye, 0);
    right_.assign(eye, 0);
    return quadnav::status::success();
  }

  quadnav::status next(stereo_frame& out) noexcept override {
    if (fd_ < 0) return quadnav::status(quadnav::errc::not_initialized, "v4l2: not open");
    pollfd pfd{fd_, POLLIN, 0};
    const int r = ::poll(&pfd, 1, 1000);
    if (r <= 0) return quadnav::status(quadnav::errc::io_error, "v4l2: no frame within 1 s");
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    if (xioctl(VIDIOC_DQBUF, &b) < 0)
      return quadnav::status(quadnav::errc::io_error, "v4l2: DQBUF");
    const auto* src = static_cast<const std::uint8_t*>(maps_[b.index].ptr);
    const int step = yuyv_ ? 2 : 1;  // YUYV: Y at every other byte
    for (int y = 0; y < height_; ++y) {
      const std::uint8_t* row = src + static_cast<std::size_t>(y) * bytes_per_line_;
      std::uint8_t* l =
          left_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width_);
      std::uint8_t* rr =
          right_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width_);
      for (int x = 0; x < width_; ++x) {
        l[x] = row[x * step];
        rr[x] = row[(x + width_) * step];
      }
    }
    out.t_ns = static_cast<std::int64_t>(b.timestamp.tv_sec) * 1000000000LL +
               static_cast<std::int64_t>(b.timestamp.tv_usec) * 1000LL;
    if (xioctl(VIDIOC_QBUF, &b) < 0) return quadnav::status(quadnav::errc::io_error, "v4l2: QBUF");
    out.left = quadnav::const_gray8_view(left_.data(), width_, height_);
    out.right = quadnav::const_gray8_view(right_.data(), width_, height_);
    return quadnav::status::success();
  }
  int width() const noexcept override { return width_; }
  int height() const noexcept override { return height_; }
  const char* name() const noexcept override { return "V4L2 side-by-side stereo"; }

 private:
  struct mapping {
    void* ptr;
    std::size_t length;
  };
  int xioctl(unsigned long request, void* arg) noexcept {
    int r;
    do {
      r = ::ioctl(fd_, request, arg);
    } while (r < 0 && errno == EINTR);
    return r;
  }
  void close_device() noexcept {
    if (fd_ < 0) return;
    if (streaming_) {
      v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      static_cast<void>(xioctl(VIDIOC_STREAMOFF, &type));
    }
    for (const mapping& m : maps_) ::munmap(m.ptr, m.length);
    ::close(fd_);
    fd_ = -1;
  }

  int fd_ = -1;
  bool streaming_ = false, yuyv_ = false;
  std::size_t bytes_per_line_ = 0;
  std::vector<mapping> maps_;
  std::vector<std::uint8_t> left_, right_;
  int width_ = 0, height_ = 0;
};

}  // namespace quadnav_jetson

#endif  // QUADNAV_JETSON_HAS_V4L2
