// quadnav-test: scalar-twin
// quadnav-test: imgcodecs
#include <doctest/doctest.h>

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "quadnav/features/backend.hpp"
#include "quadnav/features/detail/maxima.hpp"
#include "quadnav/features/fast.hpp"
#include "quadnav/simd/backend.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {

// Independent reference: the definition, with signed differences and a brute-force threshold
// search (the largest t for which 9 contiguous circle pixels all differ by more than t).
int reference_score(const_gray8_view img, int x, int y) {
  int best = -1;
  for (int t = 0; t < 255; ++t) {
    bool corner = false;
    for (int s = 0; s < 16 && !corner; ++s) {
      bool bright = true, dark = true;
      for (int j = 0; j < 9; ++j) {
        const int k = (s + j) % 16;
        const int q =
            img(x + features::detail::fast_circle[k][0], y + features::detail::fast_circle[k][1]);
        const int c = img(x, y);
        bright = bright && q > c + t;
        dark = dark && q < c - t;
      }
      corner = bright || dark;
    }
    if (!corner) break;
    best = t;
  }
  return best;
}

cv::Mat as_mat(const quadnav_test::guarded_image& g) {
  auto v = g.cview();
  return cv::Mat(v.height(), v.width(), CV_8UC1, const_cast<std::uint8_t*>(v.data()),
                 static_cast<std::size_t>(v.stride()));
}

// A blocky random image: flat patches with corners, so that scores spread over the whole range.
void fill_blocky(quadnav_test::guarded_image& g, std::uint32_t seed) {
  std::mt19937 rng(seed);
  auto v = g.view();
  std::vector<int> cells(static_cast<std::size_t>((v.width() / 3 + 1) * (v.height() / 3 + 1)));
  for (auto& c : cells) c = static_cast<int>(rng() % 256u);
  for (int y = 0; y < v.height(); ++y)
    for (int x = 0; x < v.width(); ++x) {
      const int c = cells[static_cast<std::size_t>((y / 3) * (v.width() / 3 + 1) + x / 3)];
      v(x, y) = static_cast<std::uint8_t>((c + static_cast<int>(rng() % 9u)) & 0xFF);
    }
}

// The 16-arc score of every pixel with no early exit: for each start s of an arc of 9 and each
// polarity, the smallest difference to the centre clipped at 0, and the largest of those minima
// over arcs; output rule as the library's (score when it exceeds `threshold`, minus 1, else 0).
void full_arc_row(const std::uint8_t* c, std::ptrdiff_t stride, int n, int threshold,
                  std::uint8_t* out) {
  std::ptrdiff_t off[16];
  features::detail::fast_offsets(stride, off);
  for (int x = 0; x < n; ++x) {
    const int v = c[x];
    int best = 0;
    for (int s = 0; s < 16; ++s) {
      int bright = 255, dark = 255;
      for (int j = 0; j < 9; ++j) {
        const int diff = static_cast<int>(c[x + off[(s + j) % 16]]) - v;
        bright = std::min(bright, std::max(diff, 0));
        dark = std::min(dark, std::max(-diff, 0));
      }
      best = std::max({best, bright, dark});
    }
    out[x] = static_cast<std::uint8_t>(best > threshold ? best - 1 : 0);
  }
}

}  // namespace

TEST_SUITE("features.fast") {
  TEST_CASE("scalar row equals the full 16-arc score on patterned images") {
    const int w = 83, h = 37;
    std::vector<quadnav_test::guarded_image> images;
    auto add = [&]() -> quadnav_test::guarded_image& {
      images.emplace_back(w, h);
      return images.back();
    };
    add().fill_random(11);
    add().fill_random(12);
    fill_blocky(add(), 13);
    for (const int value : {0, 1, 128, 254, 255}) add().fill(static_cast<std::uint8_t>(value));
    // Saturated patterns: values only at the ends of the range, where v +- threshold leaves it.
    std::mt19937 rng(5);
    const std::uint8_t ends[] = {0, 1, 254, 255};
    for (int pattern = 0; pattern < 4; ++pattern) {
      auto v = add().view();
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          std::uint8_t q = 0;
          switch (pattern) {
            case 0:
              q = rng() % 2u != 0 ? 255 : 0;
              break;  // random black and white
            case 1:
              q = ends[rng() % 4u];
              break;  // random among 0, 1, 254, 255
            case 2:
              q = ((x / 2 + y / 2) % 2) != 0 ? 255 : 0;
              break;  // 2x2 checkerboard
            default:
              q = (x % 7 == 3 && y % 7 == 3) ? 0 : 255;  // isolated dark dots
          }
          v(x, y) = q;
        }
    }
    {
      // Lone bright and dark centres on saturated backgrounds, and half-planes at every angle
      // step: corners of score 254 (output 253 or 0 near the top threshold).
      auto v = add().view();
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const bool dot = x % 9 == 4 && y % 9 == 4;
          v(x, y) = static_cast<std::uint8_t>(x < w / 2 ? (dot ? 255 : 0) : (dot ? 0 : 255));
        }
      auto u = add().view();
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          u(x, y) = static_cast<std::uint8_t>((x * 3 + y * (x / 20)) % 23 < 11 ? 0 : 255);
    }
    int nonzero_at_1 = 0;
    for (const auto& img : images) {
      for (const int threshold : {1, 2, 7, 20, 100, 254}) {
        const auto v = img.cview();
        std::vector<std::uint8_t> want(static_cast<std::size_t>(w)),
            got(static_cast<std::size_t>(w));
        for (int y = 3; y < h - 3; ++y) {
          full_arc_row(v.row(y) + 3, v.stride(), w - 6, threshold, want.data());
          features::detail::fast9_row_scalar(v.row(y) + 3, v.stride(), 0, w - 6, threshold,
                                             got.data());
          REQUIRE(got == want);
          if (threshold == 1)
            for (const std::uint8_t g : got) nonzero_at_1 += g != 0;
        }
      }
    }
    CHECK(nonzero_at_1 > 500);  // the images do have corners
  }

  TEST_CASE("scalar row equals the full 16-arc score at every threshold, from any start") {
    // Widths whose scored rows (width - 6) are not multiples of 16 or 32 and cross the row's
    // 64-pixel blocks; rows start at several offsets (begin > 0); thresholds 1..254.
    int nonzero = 0;
    for (const int w : {29, 77, 139}) {
      const int h = 13;
      std::vector<quadnav_test::guarded_image> images;
      auto add = [&]() -> quadnav_test::guarded_image& {
        images.emplace_back(w, h);
        return images.back();
      };
      add().fill_random(static_cast<std::uint32_t>(w));
      fill_blocky(add(), static_cast<std::uint32_t>(w + 1));
      add().fill(77);
      {
        auto g = add().view();  // gradients: a ramp, a steep diagonal and a wrapping ramp
        auto d = add().view();
        auto r = add().view();
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w; ++x) {
            g(x, y) = static_cast<std::uint8_t>(std::min(255, x * 2 + y));
            d(x, y) = static_cast<std::uint8_t>(std::clamp((x - y) * 40 + 128, 0, 255));
            r(x, y) = static_cast<std::uint8_t>((x * 37 + y * 11) & 0xFF);
          }
      }
      {
        std::mt19937 rng(static_cast<std::uint32_t>(w * 7));
        auto s = add().view();  // saturated: 0 and 255 only
        auto k = add().view();  // 1x1 checkerboard of 0 and 255 with random dots
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w; ++x) {
            s(x, y) = rng() % 3u == 0 ? 0 : 255;
            k(x, y) = static_cast<std::uint8_t>(((x + y) % 2 != 0) != (rng() % 11u == 0) ? 255 : 0);
          }
      }
      const int n = w - 6;
      std::vector<std::uint8_t> want(static_cast<std::size_t>(n)), got(static_cast<std::size_t>(n));
      for (const auto& img : images) {
        const auto v = img.cview();
        for (int threshold = 1; threshold <= 254; ++threshold)
          for (int y = 3; y < h - 3; ++y) {
            full_arc_row(v.row(y) + 3, v.stride(), n, threshold, want.data());
            for (const int begin : {0, 1, 5}) {
              std::fill(got.begin(), got.end(), std::uint8_t{0xA5});
              features::detail::fast9_row_scalar(v.row(y) + 3, v.stride(), begin, n, threshold,
                                                 got.data());
              for (int x = 0; x < begin; ++x) REQUIRE(got[static_cast<std::size_t>(x)] == 0xA5);
              for (int x = begin; x < n; ++x)
                REQUIRE(got[static_cast<std::size_t>(x)] == want[static_cast<std::size_t>(x)]);
            }
            for (const std::uint8_t g : want) nonzero += g != 0;
          }
      }
    }
    CHECK(nonzero > 1000);
  }

  TEST_CASE("arc-of-9 starts on the 16-bit ring equal a direct search") {
    for (unsigned m = 0; m < 65536u; ++m) {
      unsigned want = 0;
      for (int i = 0; i < 16; ++i) {
        bool all = true;
        for (int j = 0; j < 9; ++j) all = all && ((m >> ((i + j) % 16)) & 1u) != 0;
        want |= static_cast<unsigned>(all) << i;
      }
      REQUIRE(features::detail::fast_arc9_starts(m) == want);
    }
  }

  TEST_CASE("scalar FAST-9 score equals the brute-force definition") {
    quadnav_test::guarded_image img(64, 40);
    fill_blocky(img, 7);
    quadnav_test::guarded_image scores(64, 40);
    REQUIRE(features::fast9_score_map<simd::scalar_t>(img.cview(), 1, scores.view()).ok());
    int corners = 0;
    for (int y = 3; y < 37; ++y)
      for (int x = 3; x < 61; ++x) {
        const int ref = reference_score(img.cview(), x, y);
        const int got = scores.cview()(x, y);
        if (ref >= 1) {
          ++corners;
          CHECK(got == ref);
        } else {
          CHECK(got == 0);
        }
      }
    CHECK(corners > 50);
    CHECK(scores.guards_intact());
  }

  TEST_CASE_TEMPLATE_DEFINE("FAST-9 backends equal scalar on awkward sizes", B, fast_backends) {
    // The shared awkward sizes plus rows of 64-lane boundaries: 63, 64, 65, 127, 128, 129, 194
    // scored pixels (width - 6).
    std::vector<quadnav_test::size2> sizes = quadnav_test::awkward_sizes();
    for (const quadnav_test::size2 s :
         {quadnav_test::size2{69, 8}, {70, 8}, {71, 9}, {133, 8}, {134, 7}, {135, 10}, {200, 9}})
      sizes.push_back(s);
    for (const auto& s : sizes) {
      if (s.w < 7 || s.h < 7) continue;
      for (int threshold : {1, 7, 20, 60}) {
        quadnav_test::guarded_image img(s.w, s.h);
        if (threshold == 1)
          img.fill_random(static_cast<std::uint32_t>(s.w * 31 + s.h));
        else
          fill_blocky(img, static_cast<std::uint32_t>(s.w + threshold));
        quadnav_test::guarded_image ref(s.w, s.h), got(s.w, s.h);
        REQUIRE(features::fast9_score_map<simd::scalar_t>(img.cview(), threshold, ref.view()).ok());
        REQUIRE(features::fast9_score_map<B>(img.cview(), threshold, got.view()).ok());
        CHECK(got.same_pixels(ref));
        CHECK(got.guards_intact());
      }
    }
  }

  TEST_CASE_TEMPLATE_APPLY(fast_backends, features::all_backends);

  TEST_CASE_TEMPLATE_DEFINE("3x3 maxima scan: backends find exactly the brute-force maxima", B,
                            maxima_backends) {
    const quadnav_test::size2 sizes[] = {{9, 9},   {17, 12}, {33, 10},  {40, 9},
                                         {65, 11}, {66, 9},  {67, 10},  {70, 12},
                                         {129, 9}, {131, 9}, {200, 14}, {329, 31}};
    for (const auto& s : sizes) {
      quadnav_test::guarded_image img(s.w, s.h), sc(s.w, s.h);
      fill_blocky(img, static_cast<std::uint32_t>(s.w * 3 + s.h));
      REQUIRE(features::fast9_score_map<simd::scalar_t>(img.cview(), 7, sc.view()).ok());
      // Also plateaus (equal neighbours are not maxima) and isolated values next to zeros.
      if (s.w > 20) sc.view()(10, 4) = sc.view()(11, 4) = 200;
      for (const bool sparse : {false, true}) {
        if (sparse) {  // mostly zero rows with isolated scores, as at higher thresholds
          auto sv = sc.view();
          for (int y = 0; y < s.h; ++y)
            for (int x = 0; x < s.w; ++x)
              if ((x * 7 + y * 3) % 11 != 0) sv(x, y) = 0;
        }
        const auto v = sc.cview();
        for (int y = 1; y + 1 < s.h; ++y) {
          for (int x0 : {1, 2}) {
            for (int x1 : {s.w - 1, s.w - 2}) {
              if (x1 <= x0) continue;
              std::vector<int> got, want;
              features::detail::scan_maxima_row<B>(v.row(y - 1), v.row(y), v.row(y + 1), x0, x1,
                                                   [&](int x) { got.push_back(x); });
              for (int x = x0; x < x1; ++x) {
                const int c = v(x, y);
                bool m = c != 0;
                for (int dy = -1; dy <= 1; ++dy)
                  for (int dx = -1; dx <= 1; ++dx)
                    if ((dx != 0 || dy != 0) && v(x + dx, y + dy) >= c) m = false;
                if (m) want.push_back(x);
              }
              REQUIRE(got == want);
            }
          }
        }
      }
    }
  }
  TEST_CASE_TEMPLATE_APPLY(maxima_backends, features::all_backends);

  TEST_CASE("corners and scores equal cv::FAST (TYPE_9_16)") {
    for (int threshold : {7, 20}) {
      quadnav_test::guarded_image img(203, 117);
      fill_blocky(img, static_cast<std::uint32_t>(threshold));
      quadnav_test::guarded_image scores(203, 117);
      REQUIRE(features::fast9_score_map(img.cview(), threshold, scores.view()).ok());
      std::vector<cv::KeyPoint> kps;
      cv::FAST(as_mat(img), kps, threshold, false, cv::FastFeatureDetector::TYPE_9_16);
      REQUIRE(kps.size() > 100);
      int ours = 0;
      for (int y = 0; y < 117; ++y)
        for (int x = 0; x < 203; ++x) ours += scores.cview()(x, y) != 0 ? 1 : 0;
      CHECK(ours == static_cast<int>(kps.size()));
      // cv::FAST reports scores only with its non-maximum suppression on.
      std::vector<cv::KeyPoint> maxima;
      cv::FAST(as_mat(img), maxima, threshold, true, cv::FastFeatureDetector::TYPE_9_16);
      REQUIRE(maxima.size() > 20);
      for (const auto& k : maxima) {
        const int x = static_cast<int>(k.pt.x), y = static_cast<int>(k.pt.y);
        CHECK(static_cast<int>(scores.cview()(x, y)) == static_cast<int>(k.response));
      }
    }
  }

  TEST_CASE("real image: the score map equals cv::FAST on graf1") {
    const std::string path = quadnav_test::opencv_doc_data("graf1.png");
    QUADNAV_REQUIRE_DATA(path);
    cv::Mat im = cv::imread(path, cv::IMREAD_GRAYSCALE);
    REQUIRE(!im.empty());
    const_gray8_view v(im.data, im.cols, im.rows, static_cast<std::ptrdiff_t>(im.step));
    gray8_image scores(im.cols, im.rows);
    REQUIRE(features::fast9_score_map(v, 20, scores.view()).ok());
    std::vector<cv::KeyPoint> kps;
    cv::FAST(im, kps, 20, false);
    std::vector<cv::KeyPoint> maxima;
    cv::FAST(im, maxima, 20, true);
    REQUIRE(maxima.size() > 500);
    std::size_t ours = 0;
    for (int y = 0; y < im.rows; ++y)
      for (int x = 0; x < im.cols; ++x) ours += scores(x, y) != 0 ? 1u : 0u;
    CHECK(ours == kps.size());
    int mismatches = 0;
    for (const auto& k : maxima)
      mismatches +=
          scores(static_cast<int>(k.pt.x), static_cast<int>(k.pt.y)) != static_cast<int>(k.response)
              ? 1
              : 0;
    CHECK(mismatches == 0);
  }

  TEST_CASE("bad input gets a clear error") {
    gray8_image small(6, 6), out(6, 6), other(8, 8);
    CHECK(features::fast9_score_map(small.cview(), 20, out.view()) == errc::bad_size);
    CHECK(features::fast9_score_map(other.cview(), 20, out.view()) == errc::bad_size);
    CHECK(features::fast9_score_map(other.cview(), 0, other.view()) == errc::invalid_argument);
    CHECK(features::fast9_score_map(const_gray8_view(), 20, out.view()) == errc::empty_input);
  }
}
