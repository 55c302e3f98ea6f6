// Views of cv::Mat (image/opencv.hpp): the view sees the matrix's own pixels with its step,
// ROIs included; anything that is not a 2-D single-channel matrix of the asked type is empty.
#include <doctest/doctest.h>

#include <cstdint>

#include <opencv2/core.hpp>

#include "quadnav/image/histogram.hpp"
#include "quadnav/image/opencv.hpp"

using namespace quadnav;

TEST_SUITE("image/opencv") {
  TEST_CASE("a gray matrix is seen in place, with its step") {
    cv::Mat m(7, 13, CV_8UC1);
    for (int y = 0; y < m.rows; ++y)
      for (int x = 0; x < m.cols; ++x)
        m.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(17 * y + x);
    const cv::Mat& cm = m;
    const const_gray8_view v = view_of(cm);
    REQUIRE(v.validate().ok());
    CHECK(v.width() == 13);
    CHECK(v.height() == 7);
    CHECK(v.stride() == static_cast<std::ptrdiff_t>(m.step));
    CHECK(v.data() == m.data);
    for (int y = 0; y < m.rows; ++y)
      for (int x = 0; x < m.cols; ++x) CHECK(v(x, y) == m.at<std::uint8_t>(y, x));

    // writes through the mutable view land in the matrix
    gray8_view w = view_of(m);
    w(4, 3) = 250;
    CHECK(m.at<std::uint8_t>(3, 4) == 250);
  }

  TEST_CASE("a ROI keeps the parent's step and origin") {
    cv::Mat parent(20, 30, CV_8UC1, cv::Scalar(0));
    cv::Mat roi = parent(cv::Rect(5, 4, 11, 6));
    roi.setTo(cv::Scalar(9));
    const const_gray8_view v = view_of(static_cast<const cv::Mat&>(roi));
    REQUIRE(v.validate().ok());
    CHECK(v.width() == 11);
    CHECK(v.height() == 6);
    CHECK(v.stride() == 30);
    CHECK(v.data() == parent.ptr<std::uint8_t>(4) + 5);
    // a kernel reading the view sees only the ROI (66 pixels of value 9)
    image::histogram256 h{};
    REQUIRE(image::compute_histogram(v, h).ok());
    CHECK(h.bins[9] == 66u);
    CHECK(h.count == 66u);
    CHECK(h.bins[0] == 0u);
  }

  TEST_CASE("float matrices give float views") {
    cv::Mat f(3, 4, CV_32FC1, cv::Scalar(1.5));
    CHECK(is_image_of<float>(f));
    CHECK_FALSE(is_image_of(f));
    const auto v = view_of<float>(f);
    REQUIRE_FALSE(v.empty());
    CHECK(v(3, 2) == 1.5f);
    CHECK(v.stride() == 16);
  }

  TEST_CASE("wrong type, channels, dimensions or an empty matrix give an empty view") {
    const cv::Mat empty;
    const cv::Mat color(4, 4, CV_8UC3, cv::Scalar(1, 2, 3));
    const cv::Mat shorts(4, 4, CV_16UC1, cv::Scalar(7));
    const int sizes[3] = {2, 3, 4};
    const cv::Mat cube(3, sizes, CV_8UC1, cv::Scalar(0));
    for (const cv::Mat* m : {&empty, &color, &shorts, &cube}) {
      CHECK_FALSE(is_image_of(*m));
      CHECK(view_of(*m).empty());
    }
    CHECK(view_of<float>(cv::Mat(2, 2, CV_8UC1)).empty());
    // and the kernels refuse the empty view with a status, not a crash
    image::histogram256 h{};
    CHECK(image::compute_histogram(view_of(color), h) == errc::empty_input);
  }
}
