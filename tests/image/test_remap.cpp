// quadnav-test: scalar-twin
// Table remap: every backend equals the scalar kernel exactly; the scalar kernel agrees with a
// double-precision bilinear reference to within the 1/64-pixel quantisation; no allocation.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <tuple>
#include <vector>

#include "quadnav/image/remap.hpp"
#include "quadnav/simd/backend.hpp"
#include "test_support.hpp"

using namespace quadnav;
using quadnav::image::remap_table;

namespace {

// A random smooth warp (rotation, scale, shift, a little radial term) that sends part of the
// output outside the source, plus random NaN holes.
remap_table random_table(int dw, int dh, int sw, int sh, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  const double a = 0.3 * U(rng), s = 1.0 + 0.2 * U(rng), k = 1e-4 * U(rng);
  const double tx = 0.5 * sw + 3.0 * U(rng), ty = 0.5 * sh + 3.0 * U(rng);
  std::uint32_t hole = seed * 2654435761u;
  auto t = remap_table::build(dw, dh, sw, sh, [&](int u, int v, double& x, double& y) {
    hole = hole * 1664525u + 1013904223u;
    if ((hole >> 28) == 0) return false;  // about 1 in 16 pixels has no source
    const double du = u - 0.5 * dw, dv = v - 0.5 * dh;
    const double r2 = du * du + dv * dv;
    x = tx + s * (std::cos(a) * du - std::sin(a) * dv) * (1.0 + k * r2);
    y = ty + s * (std::sin(a) * du + std::cos(a) * dv) * (1.0 + k * r2);
    return true;
  });
  REQUIRE(t.has_value());
  return std::move(*t);
}

double bilinear(const_gray8_view src, double x, double y) {
  const int x0 = std::min(static_cast<int>(std::floor(x)), src.width() - 2);
  const int y0 = std::min(static_cast<int>(std::floor(y)), src.height() - 2);
  const double fx = x - x0, fy = y - y0;
  return (1 - fy) * ((1 - fx) * src(x0, y0) + fx * src(x0 + 1, y0)) +
         fy * ((1 - fx) * src(x0, y0 + 1) + fx * src(x0 + 1, y0 + 1));
}

}  // namespace

TEST_SUITE("image/remap") {
  TEST_CASE_TEMPLATE_DEFINE("remap backend equals scalar exactly", B, remap_equiv) {
    std::uint32_t seed = 7;
    const std::vector<quadnav_test::size2> src_sizes = {{2, 2},  {3, 5},   {4, 4},
                                                        {17, 9}, {64, 33}, {329, 231}};
    for (const auto& ss : src_sizes) {
      for (const auto& ds : quadnav_test::awkward_sizes()) {
        const remap_table t = random_table(ds.w, ds.h, ss.w, ss.h, ++seed);
        quadnav_test::guarded_image src(ss.w, ss.h, static_cast<int>(seed % 5));
        src.fill_random(seed);
        quadnav_test::guarded_image ref(ds.w, ds.h), out(ds.w, ds.h, 3);
        REQUIRE(image::remap<simd::scalar_t>(t, src.cview(), ref.view()).ok());
        quadnav_test::alloc_counter allocs;
        const status s = image::remap<B>(t, src.cview(), out.view());
        CHECK(allocs.count() == 0);
        REQUIRE(s.ok());
        CHECK(out.same_pixels(ref));
        CHECK(out.guards_intact());
        CHECK(src.guards_intact());
      }
    }
  }
  TEST_CASE_TEMPLATE_APPLY(remap_equiv, simd::all_backends);

  TEST_CASE_TEMPLATE_DEFINE("remap edge blocks: the last column and row, extreme weights", B,
                            remap_edges) {
    // Every position on the 1/64 grid of a small source, so that every weight and the
    // right/bottom borders (x = w-1, y = h-1) occur; also a packed source (no stride slack), where
    // a 4-byte load past the last pixel would leave the buffer.
    for (int sw : {2, 3, 4, 5, 19}) {
      const int sh = 3;
      std::vector<std::uint8_t> packed(static_cast<std::size_t>(sw * sh));
      std::mt19937 rng(static_cast<std::uint32_t>(sw));
      for (auto& p : packed) p = static_cast<std::uint8_t>(rng() & 0xFF);
      const const_gray8_view src(packed.data(), sw, sh);
      const int n = (sw - 1) * image::remap_subpixel + 1;
      auto t = remap_table::build(n, sh, sw, sh, [&](int u, int v, double& x, double& y) {
        x = static_cast<double>(u) / image::remap_subpixel;
        y = v;
        return true;
      });
      REQUIRE(t.has_value());
      CHECK(t->valid_count() == static_cast<std::size_t>(n * sh));
      std::vector<std::uint8_t> ref(static_cast<std::size_t>(n * sh)), out(ref.size());
      REQUIRE(image::remap<simd::scalar_t>(*t, src, gray8_view(ref.data(), n, sh)).ok());
      REQUIRE(image::remap<B>(*t, src, gray8_view(out.data(), n, sh)).ok());
      CHECK(out == ref);
      // Exact grid positions reproduce the source pixels.
      for (int v = 0; v < sh; ++v)
        for (int x = 0; x < sw; ++x)
          CHECK(ref[static_cast<std::size_t>(v * n + x * image::remap_subpixel)] == src(x, v));
    }
  }
  TEST_CASE_TEMPLATE_APPLY(remap_edges, simd::all_backends);

  TEST_CASE("scalar remap agrees with a double-precision bilinear reference") {
    const int sw = 97, sh = 61, dw = 83, dh = 59;
    quadnav_test::guarded_image src(sw, sh);
    src.fill_random(3);
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    std::vector<double> xs(static_cast<std::size_t>(dw * dh)), ys(xs.size());
    for (std::size_t i = 0; i < xs.size(); ++i) {
      xs[i] = U(rng) * (sw + 6) - 3.0;  // some outside
      ys[i] = U(rng) * (sh + 6) - 3.0;
    }
    auto t = remap_table::build(dw, dh, sw, sh, [&](int u, int v, double& x, double& y) {
      const std::size_t k = static_cast<std::size_t>(v * dw + u);
      x = xs[k];
      y = ys[k];
      return true;
    });
    REQUIRE(t.has_value());
    quadnav_test::guarded_image out(dw, dh);
    REQUIRE(image::remap<simd::scalar_t>(*t, src.cview(), out.view()).ok());
    int inside = 0, outside = 0;
    double worst = 0.0;
    for (int v = 0; v < dh; ++v) {
      for (int u = 0; u < dw; ++u) {
        const std::size_t k = static_cast<std::size_t>(v * dw + u);
        const double qx = std::nearbyint(xs[k] * 64) / 64, qy = std::nearbyint(ys[k] * 64) / 64;
        const bool in = qx >= 0 && qy >= 0 && qx <= sw - 1 && qy <= sh - 1;
        if (!in) {
          CHECK(out.cview()(u, v) == 0);
          ++outside;
          continue;
        }
        ++inside;
        // At the quantised position the integer blend is the exact bilinear value, rounded.
        const double ref = bilinear(src.cview(), qx, qy);
        worst = std::max(worst, std::abs(ref - out.cview()(u, v)));
      }
    }
    CHECK(inside > 1000);
    CHECK(outside > 100);
    CHECK(worst <= 0.5 + 1e-9);
  }

  TEST_CASE("remap reports bad input and leaves the output untouched") {
    auto t = remap_table::build(8, 6, 10, 7, [](int u, int v, double& x, double& y) {
      x = u;
      y = v;
      return true;
    });
    REQUIRE(t.has_value());
    std::vector<std::uint8_t> s(70, 9), d(48, 42), small(20, 0);
    const const_gray8_view src(s.data(), 10, 7);
    CHECK(image::remap(remap_table(), src, gray8_view(d.data(), 8, 6)) == errc::not_initialized);
    CHECK(image::remap(*t, const_gray8_view(s.data(), 9, 7), gray8_view(d.data(), 8, 6)) ==
          errc::bad_size);
    CHECK(image::remap(*t, src, gray8_view(d.data(), 8, 5)) == errc::bad_size);
    CHECK(image::remap(*t, const_gray8_view(s.data(), 10, 7, 9), gray8_view(d.data(), 8, 6)) ==
          errc::bad_stride);
    CHECK(image::remap(*t, const_gray8_view(nullptr, 10, 7), gray8_view(d.data(), 8, 6)) ==
          errc::null_pointer);
    CHECK(image::remap(*t, src, gray8_view(s.data(), 8, 6)) == errc::invalid_argument);
    for (auto b : d) CHECK(b == 42);
    CHECK(remap_table::build(8, 6, 1, 7, [](int, int, double&, double&) { return true; }).error() ==
          errc::bad_size);
    CHECK(remap_table::build(0, 6, 4, 7, [](int, int, double&, double&) { return true; }).error() ==
          errc::bad_size);
    CHECK(remap_table::from_maps(nullptr, nullptr, 4, 4, 4, 4).error() == errc::null_pointer);
    // NaN map entries are holes.
    std::vector<float> mx(16, 1.5f), my(16, std::nanf(""));
    my[3] = 2.0f;
    auto tm = remap_table::from_maps(mx.data(), my.data(), 4, 4, 4, 4);
    REQUIRE(tm.has_value());
    CHECK(tm->valid_count() == 1);
  }
}
