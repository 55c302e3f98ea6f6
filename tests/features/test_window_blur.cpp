// quadnav-test: scalar-twin
// The extractor's window blur (features/detail/blur_avx512.hpp) against the scalar full blur of
// image/blur.hpp: every features backend, awkward widths, spans at both borders and of every
// length the rBRIEF windows give, guard bytes around the output.
#include <doctest/doctest.h>

#include <cstdint>
#include <random>
#include <vector>

#include "quadnav/features/backend.hpp"
#include "quadnav/features/detail/blur_avx512.hpp"
#include "quadnav/image/blur.hpp"
#include "test_support.hpp"

using namespace quadnav;

TEST_SUITE("features.window_blur") {
  TEST_CASE_TEMPLATE_DEFINE("window blur spans equal the scalar full blur", B, window_backends) {
    const quadnav_test::size2 sizes[] = {{4, 4},    {7, 5},    {31, 9},   {37, 40},
                                         {63, 8},   {64, 7},   {65, 11},  {100, 9},
                                         {127, 12}, {129, 10}, {200, 13}, {329, 31}};
    std::mt19937 rng(5);
    for (const auto& s : sizes) {
      quadnav_test::guarded_image src(s.w, s.h), ref(s.w, s.h), got(s.w, s.h);
      src.fill_random(static_cast<std::uint32_t>(s.w * 7 + s.h));
      image::gaussian7_blur full;
      full.prepare(s.w);
      REQUIRE(full.run<simd::scalar_t>(src.cview(), ref.view()).ok());
      features::detail::window_blur wb;
      wb.prepare(s.w);
      for (int trial = 0; trial < 40; ++trial) {
        // Spans of 1 .. w pixels, a third of them touching a border.
        int a = static_cast<int>(rng() % static_cast<unsigned>(s.w));
        int len = 1 + static_cast<int>(rng() % static_cast<unsigned>(s.w));
        if (trial % 3 == 1) a = 0;
        int b = std::min(s.w, a + len);
        if (trial % 3 == 2) b = s.w;
        if (b <= a) continue;
        const int y = static_cast<int>(rng() % static_cast<unsigned>(s.h));
        auto out = got.view();
        for (int x = 0; x < s.w; ++x) out(x, y) = 0xA5;
        wb.row_span<B>(src.cview(), out, y, a, b);
        const auto r = ref.cview();
        int bad = 0;
        for (int x = 0; x < s.w; ++x) {
          const int want = x >= a && x < b ? r(x, y) : 0xA5;
          bad += out(x, y) != want ? 1 : 0;
        }
        CHECK_MESSAGE(bad == 0, "size " << s.w << "x" << s.h << " row " << y << " span [" << a
                                        << ", " << b << ")");
        CHECK(got.guards_intact());
      }
    }
  }
  TEST_CASE_TEMPLATE_APPLY(window_backends, features::all_backends);
}
