// quadnav-test: scalar-twin
// quadnav-test: imgcodecs
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>

#include <opencv2/imgproc.hpp>

#include "quadnav/image/blur.hpp"
#include "quadnav/image/pyramid.hpp"
#include "quadnav/image/resize.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {
cv::Mat as_mat(const quadnav_test::guarded_image& g) {
  auto v = g.cview();
  return cv::Mat(v.height(), v.width(), CV_8UC1, const_cast<std::uint8_t*>(v.data()),
                 static_cast<std::size_t>(v.stride()));
}
}  // namespace

TEST_SUITE("image.pyramid") {
  TEST_CASE_TEMPLATE_DEFINE("bilinear resize: backends equal scalar (awkward sizes, guards)", B,
                            resize_backends) {
    for (const auto& s : quadnav_test::awkward_sizes()) {
      if (s.w < 3 || s.h < 3) continue;
      for (double f : {1.2, 1.44, 1.7}) {
        const int dw = std::max(2, static_cast<int>(std::lround(s.w / f)));
        const int dh = std::max(2, static_cast<int>(std::lround(s.h / f)));
        image::bilinear_resizer r;
        if (!r.prepare(s.w, s.h, dw, dh).ok()) continue;
        quadnav_test::guarded_image src(s.w, s.h), ref(dw, dh), got(dw, dh);
        src.fill_random(static_cast<std::uint32_t>(s.w * 7 + s.h));
        REQUIRE(r.run<simd::scalar_t>(src.cview(), ref.view()).ok());
        REQUIRE(r.run<B>(src.cview(), got.view()).ok());
        CHECK(got.same_pixels(ref));
        CHECK(got.guards_intact());
      }
    }
  }
  TEST_CASE_TEMPLATE_APPLY(resize_backends, simd::all_backends);

  TEST_CASE_TEMPLATE_DEFINE("7x7 Gaussian: backends equal scalar (awkward sizes, guards)", B,
                            blur_backends) {
    for (const auto& s : quadnav_test::awkward_sizes()) {
      if (s.w < 4 || s.h < 4) continue;
      quadnav_test::guarded_image src(s.w, s.h), ref(s.w, s.h), got(s.w, s.h);
      src.fill_random(static_cast<std::uint32_t>(s.w + 3 * s.h));
      image::gaussian7_blur blur;
      blur.prepare(s.w);
      REQUIRE(blur.run<simd::scalar_t>(src.cview(), ref.view()).ok());
      REQUIRE(blur.run<B>(src.cview(), got.view()).ok());
      CHECK(got.same_pixels(ref));
      CHECK(got.guards_intact());
    }
  }
  TEST_CASE_TEMPLATE_APPLY(blur_backends, simd::all_backends);

  TEST_CASE_TEMPLATE_DEFINE("7x7 Gaussian: row spans equal the whole-image blur (all backends)", B,
                            span_backends) {
    for (const auto& s : quadnav_test::awkward_sizes()) {
      if (s.w < 4 || s.h < 4) continue;
      quadnav_test::guarded_image src(s.w, s.h), ref(s.w, s.h), got(s.w, s.h);
      src.fill_random(static_cast<std::uint32_t>(5 * s.w + s.h));
      image::gaussian7_blur blur;
      blur.prepare(s.w);
      REQUIRE(blur.run<simd::scalar_t>(src.cview(), ref.view()).ok());
      // Spans that start and end at the borders, inside, one pixel wide, and the whole row;
      // the output outside the spans stays as it was (guard bytes and unwritten pixels).
      std::uint32_t seed = static_cast<std::uint32_t>(s.w * 131 + s.h);
      for (int y = 0; y < s.h; ++y) {
        for (int k = 0; k < 4; ++k) {
          seed = seed * 1664525u + 1013904223u;
          int a = static_cast<int>((seed >> 8) % static_cast<std::uint32_t>(s.w));
          seed = seed * 1664525u + 1013904223u;
          int b = a + 1 + static_cast<int>((seed >> 8) % static_cast<std::uint32_t>(s.w - a));
          if (k == 0) a = 0;
          if (k == 1) b = s.w;
          if (k == 2) b = a + 1;
          blur.row_span<B>(src.cview(), got.view(), y, a, b);
          bool equal = true;
          for (int x = a; x < b; ++x) equal = equal && got.cview()(x, y) == ref.cview()(x, y);
          REQUIRE(equal);
        }
      }
      CHECK(got.guards_intact());
      quadnav_test::guarded_image none(s.w, s.h);
      for (int y = 0; y < s.h; ++y) blur.row_span<B>(src.cview(), none.view(), y, 0, s.w);
      CHECK(none.same_pixels(ref));
    }
  }
  TEST_CASE_TEMPLATE_APPLY(span_backends, simd::all_backends);

  TEST_CASE("resize against a double-precision bilinear reference and cv::resize") {
    quadnav_test::guarded_image src(331, 229);
    src.fill_random(5);
    // Smooth the noise so that the interpolation, not the noise, is compared.
    cv::Mat m = as_mat(src);
    cv::GaussianBlur(m, m, cv::Size(5, 5), 1.5);
    const int dw = 276, dh = 191;
    image::bilinear_resizer r;
    REQUIRE(r.prepare(331, 229, dw, dh).ok());
    quadnav_test::guarded_image out(dw, dh);
    REQUIRE(r.run(src.cview(), out.view()).ok());
    const double sx = 331.0 / dw, sy = 229.0 / dh;
    int worst = 0;
    for (int y = 0; y < dh; ++y)
      for (int x = 0; x < dw; ++x) {
        double fx = (x + 0.5) * sx - 0.5, fy = (y + 0.5) * sy - 0.5;
        fx = std::min(std::max(fx, 0.0), 330.0);
        fy = std::min(std::max(fy, 0.0), 228.0);
        const int x0 = std::min(static_cast<int>(fx), 329),
                  y0 = std::min(static_cast<int>(fy), 227);
        const double ax = fx - x0, ay = fy - y0;
        auto p = [&](int xx, int yy) { return static_cast<double>(src.cview()(xx, yy)); };
        const double v = (1 - ay) * ((1 - ax) * p(x0, y0) + ax * p(x0 + 1, y0)) +
                         ay * ((1 - ax) * p(x0, y0 + 1) + ax * p(x0 + 1, y0 + 1));
        worst = std::max(worst, std::abs(static_cast<int>(out.cview()(x, y)) -
                                         static_cast<int>(std::lround(v))));
      }
    CHECK(worst <= 2);
    cv::Mat cvout;
    cv::resize(m, cvout, cv::Size(dw, dh), 0, 0, cv::INTER_LINEAR);
    CHECK(cv::norm(cvout, as_mat(out), cv::NORM_INF) <= 2.0);
  }

  TEST_CASE("blur within one grey level of cv::GaussianBlur(7x7, sigma 2, reflect-101)") {
    quadnav_test::guarded_image src(157, 93), out(157, 93);
    src.fill_random(9);
    image::gaussian7_blur blur;
    blur.prepare(157);
    REQUIRE(blur.run(src.cview(), out.view()).ok());
    cv::Mat ref;
    cv::GaussianBlur(as_mat(src), ref, cv::Size(7, 7), 2, 2, cv::BORDER_REFLECT_101);
    CHECK(cv::norm(ref, as_mat(out), cv::NORM_INF) <= 1.0);
  }

  TEST_CASE("pyramid: ORB-SLAM level sizes, no allocation per build, bad input") {
    image::pyramid<> pyr;
    REQUIRE(pyr.prepare(752, 480, 8, 1.2f).ok());
    CHECK(pyr.level(1).width() == 627);
    CHECK(pyr.level(1).height() == 400);
    CHECK(pyr.level(7).width() == 210);
    CHECK(pyr.level(7).height() == 134);
    quadnav_test::alloc_counter allocs;
    CHECK(pyr.build().ok());
    CHECK(allocs.count() == 0);
    CHECK(pyr.prepare(20, 16, 8, 1.2f, 8) == errc::bad_size);
    CHECK(pyr.prepare(752, 480, 8, 2.5f) == errc::invalid_argument);
    image::bilinear_resizer r;
    quadnav_test::guarded_image a(10, 10), b(8, 8);
    CHECK(r.run(a.cview(), b.view()) == errc::not_initialized);
    REQUIRE(r.prepare(10, 10, 8, 8).ok());
    quadnav_test::guarded_image c(9, 9);
    CHECK(r.run(c.cview(), b.view()) == errc::bad_size);
    CHECK(r.prepare(10, 10, 12, 12) == errc::invalid_argument);
  }
}
