// quadnav-test: scalar-twin
// LUT apply: every backend equals the scalar one exactly on awkward sizes and strides, in place
// and out of place, without touching guard bytes or allocating; bad views are refused.
#include <doctest/doctest.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "quadnav/image/lut.hpp"
#include "quadnav/simd/backend.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::image;
using quadnav_test::guarded_image;

namespace {
lut8 random_table(std::uint32_t seed) {
  std::mt19937 rng(seed);
  lut8 t{};
  for (int i = 0; i < 256; ++i) t.v[i] = static_cast<std::uint8_t>(rng() & 0xFFu);
  return t;
}
}  // namespace

TEST_SUITE("image/lut") {
  TEST_CASE("scalar LUT is a plain table lookup") {
    lut8 rev{};
    for (int i = 0; i < 256; ++i) rev.v[i] = static_cast<std::uint8_t>(255 - i);
    guarded_image a(37, 5), b(37, 5);
    a.fill_random(3);
    REQUIRE(apply_lut<simd::scalar_t>(a.cview(), b.view(), rev).ok());
    for (int y = 0; y < 5; ++y)
      for (int x = 0; x < 37; ++x) CHECK(b.cview()(x, y) == 255 - a.cview()(x, y));
    CHECK(b.guards_intact());
    CHECK(lut8::identity().is_monotonic());
    CHECK_FALSE(rev.is_monotonic());
  }

  TEST_CASE_TEMPLATE_DEFINE("LUT backend equals scalar", B, lut_equiv) {
    INFO("backend " << std::string(B::name));
    std::uint32_t seed = 11;
    for (const auto& sz : quadnav_test::awkward_sizes()) {
      for (int extra : {0, 13}) {
        INFO(sz.w << "x" << sz.h << " extra stride " << extra);
        const lut8 t = random_table(seed++);
        guarded_image src(sz.w, sz.h, extra), ref(sz.w, sz.h, extra), out(sz.w, sz.h, extra);
        src.fill_random(seed++);
        REQUIRE(apply_lut<simd::scalar_t>(src.cview(), ref.view(), t).ok());
        quadnav_test::alloc_counter allocs;
        REQUIRE(apply_lut<B>(src.cview(), out.view(), t).ok());
        CHECK(allocs.count() == 0);
        CHECK(out.same_pixels(ref));
        CHECK(out.guards_intact());
        CHECK(src.guards_intact());
        // In place gives the same pixels.
        REQUIRE(apply_lut<B>(src.cview(), src.view(), t).ok());
        CHECK(src.same_pixels(ref));
        CHECK(src.guards_intact());
      }
    }
  }
  TEST_CASE_TEMPLATE_APPLY(lut_equiv, simd::all_backends);

  TEST_CASE_TEMPLATE_DEFINE("LUT backend covers every byte value and packed images", B, lut_all) {
    // A packed 256 x 3 image holding every value in every lane position.
    std::vector<std::uint8_t> px(256 * 3), out(256 * 3, 0);
    for (int i = 0; i < 256 * 3; ++i)
      px[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>((i * 7 + i / 256) & 0xFF);
    const lut8 t = random_table(99);
    REQUIRE(
        apply_lut<B>(const_gray8_view(px.data(), 256, 3), gray8_view(out.data(), 256, 3), t).ok());
    for (std::size_t i = 0; i < px.size(); ++i) CHECK(out[i] == t.v[px[i]]);
  }
  TEST_CASE_TEMPLATE_APPLY(lut_all, simd::all_backends);

  TEST_CASE("bad views are refused and nothing is written") {
    guarded_image a(20, 4), b(20, 4), c(21, 4);
    a.fill_random(1);
    b.fill(7);
    const lut8 t = random_table(5);
    std::uint8_t buf[64] = {};
    CHECK(apply_lut(const_gray8_view(), b.view(), t) == errc::empty_input);
    CHECK(apply_lut(const_gray8_view(nullptr, 4, 4, 4), b.view(), t) == errc::null_pointer);
    CHECK(apply_lut(const_gray8_view(buf, 8, 4, 7), gray8_view(buf, 8, 4, 8), t) ==
          errc::bad_stride);
    CHECK(apply_lut(a.cview(), c.view(), t) == errc::bad_size);
    CHECK(apply_lut(a.cview(), gray8_view(nullptr, 20, 4, 20), t) == errc::null_pointer);
    // Partial overlap: the output starts one byte into the input.
    gray8_view av = a.view();
    gray8_view shifted(av.data() + 1, 19, 4, av.stride());
    CHECK(apply_lut(const_gray8_view(av.sub(0, 0, 19, 4)), shifted, t) == errc::invalid_argument);
    guarded_image b7(20, 4);
    b7.fill(7);
    CHECK(b.same_pixels(b7));
    CHECK(b.guards_intact());
  }
}
