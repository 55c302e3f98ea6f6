// quadnav-test: scalar-twin
// Histograms against a direct count; statistics against double-precision sums.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "quadnav/image/histogram.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::image;
using quadnav_test::guarded_image;

TEST_SUITE("image/histogram") {
  TEST_CASE_TEMPLATE_DEFINE("histogram equals a direct count", B, hist_equiv) {
    std::uint32_t seed = 5;
    for (const auto& sz : quadnav_test::awkward_sizes()) {
      for (int step : {1, 2, 3}) {
        INFO(sz.w << "x" << sz.h << " step " << step);
        guarded_image img(sz.w, sz.h);
        img.fill_random(seed++);
        std::vector<std::uint32_t> ref(256, 0);
        std::uint32_t n = 0;
        auto v = img.cview();
        for (int y = 0; y < sz.h; y += step)
          for (int x = 0; x < sz.w; ++x) {
            ++ref[v(x, y)];
            ++n;
          }
        histogram256 h{};
        histogram_scratch scratch;
        quadnav_test::alloc_counter allocs;
        REQUIRE(compute_histogram<B>(v, h, scratch, step).ok());
        CHECK(allocs.count() == 0);
        CHECK(h.count == n);
        bool same = true;
        for (int k = 0; k < 256; ++k) same = same && h.bins[k] == ref[static_cast<std::size_t>(k)];
        CHECK(same);
      }
    }
  }
  TEST_CASE_TEMPLATE_APPLY(hist_equiv, simd::all_backends);

  TEST_CASE("packed image and runs of one value") {
    std::vector<std::uint8_t> px(1000, 3);
    px[999] = 200;
    histogram256 h{};
    REQUIRE(compute_histogram(const_gray8_view(px.data(), 100, 10), h).ok());
    CHECK(h.bins[3] == 999);
    CHECK(h.bins[200] == 1);
    CHECK(h.count == 1000);
  }

  TEST_CASE("mean and standard deviation match double-precision sums") {
    guarded_image img(123, 45);
    img.fill_random(77);
    double s = 0, s2 = 0;
    auto v = img.cview();
    for (int y = 0; y < 45; ++y)
      for (int x = 0; x < 123; ++x) s += v(x, y);
    const double n = 123.0 * 45.0, m = s / n;
    for (int y = 0; y < 45; ++y)
      for (int x = 0; x < 123; ++x) s2 += (v(x, y) - m) * (v(x, y) - m);
    histogram256 h{};
    REQUIRE(compute_histogram(v, h).ok());
    CHECK(h.mean() == doctest::Approx(m).epsilon(1e-12));
    CHECK(h.stddev() == doctest::Approx(std::sqrt(s2 / n)).epsilon(1e-9));
    histogram256 flat{};
    std::vector<std::uint8_t> px(64, 9);
    REQUIRE(compute_histogram(const_gray8_view(px.data(), 8, 8), flat).ok());
    CHECK(flat.mean() == 9.0);
    CHECK(flat.stddev() == 0.0);
  }

  TEST_CASE("bad input is refused and the histogram is kept") {
    histogram256 h{};
    h.count = 42;
    std::uint8_t buf[16] = {};
    CHECK(compute_histogram(const_gray8_view(), h) == errc::empty_input);
    CHECK(compute_histogram(const_gray8_view(nullptr, 3, 3, 3), h) == errc::null_pointer);
    CHECK(compute_histogram(const_gray8_view(buf, 4, 4, 3), h) == errc::bad_stride);
    CHECK(compute_histogram(const_gray8_view(buf, 4, 4, 4), h, 0) == errc::invalid_argument);
    CHECK(h.count == 42);
  }
}
