// quadnav-test: imgcodecs
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <cstring>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "quadnav/features/detail/anms.hpp"
#include "quadnav/features/orb.hpp"
#include "test_support.hpp"

using namespace quadnav;
using features::orb_descriptor;
using features::orb_keypoint;

namespace {

const_gray8_view view_of(const cv::Mat& m) {
  return const_gray8_view(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
}

cv::Mat euroc_frame(int i, const char* cam = "cam0") {
  const std::string dir =
      quadnav_test::test_data(std::string("euroc/V1_01_easy_mini/mav0/") + cam + "/data/");
  static const char* names[] = {"1403715274312143104.png", "1403715274362142976.png",
                                "1403715274412143104.png"};
  return cv::imread(dir + names[i], cv::IMREAD_GRAYSCALE);
}

// Brown et al.'s ANMS by brute force in double precision: every corner's radius is the distance
// to the nearest corner j with score_i < robust score_j (infinite when there is none); the `pool`
// strongest corners (ties to the earlier index) enter, the k largest radii win (ties to the
// stronger, then the earlier). Returns the chosen indices sorted.
std::vector<int> anms_reference(const std::vector<features::detail::candidate>& c, int pool, int k,
                                double robust) {
  const int n = static_cast<int>(c.size());
  std::vector<int> by_score(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) by_score[static_cast<std::size_t>(i)] = i;
  std::stable_sort(by_score.begin(), by_score.end(), [&](int a, int b) {
    return c[static_cast<std::size_t>(a)].score > c[static_cast<std::size_t>(b)].score;
  });
  const int m = pool > 0 ? std::min(pool, n) : n;
  by_score.resize(static_cast<std::size_t>(m));
  std::vector<double> r(static_cast<std::size_t>(m), std::numeric_limits<double>::infinity());
  for (int a = 0; a < m; ++a)
    for (int b = 0; b < m; ++b) {
      const auto& ci = c[static_cast<std::size_t>(by_score[static_cast<std::size_t>(a)])];
      const auto& cj = c[static_cast<std::size_t>(by_score[static_cast<std::size_t>(b)])];
      if (!(static_cast<double>(ci.score) < robust * static_cast<double>(cj.score))) continue;
      r[static_cast<std::size_t>(a)] =
          std::min(r[static_cast<std::size_t>(a)],
                   std::hypot(static_cast<double>(ci.x - cj.x), static_cast<double>(ci.y - cj.y)));
    }
  std::vector<int> pos(static_cast<std::size_t>(m));
  for (int i = 0; i < m; ++i) pos[static_cast<std::size_t>(i)] = i;
  std::stable_sort(pos.begin(), pos.end(), [&](int a, int b) {
    return r[static_cast<std::size_t>(a)] > r[static_cast<std::size_t>(b)];
  });
  std::vector<int> out;
  for (int i = 0; i < std::min(k, m); ++i)
    out.push_back(by_score[static_cast<std::size_t>(pos[static_cast<std::size_t>(i)])]);
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST_SUITE("features.orb") {
  TEST_CASE("ANMS: the grid search chooses the brute-force reference's corners") {
    std::mt19937 rng(11);
    for (int trial = 0; trial < 40; ++trial) {
      const int w = 40 + static_cast<int>(rng() % 700), h = 40 + static_cast<int>(rng() % 500);
      const int n = 1 + static_cast<int>(rng() % 900);
      // Few distinct scores on some trials (many ties), clusters on others.
      const int levels = trial % 3 == 0 ? 4 : 249;  // scores in [7, 255]
      std::vector<features::detail::candidate> c(static_cast<std::size_t>(n));
      for (auto& q : c) {
        q.x = static_cast<int>(rng() % static_cast<unsigned>(trial % 4 == 1 ? std::min(w, 30) : w));
        q.y = static_cast<int>(rng() % static_cast<unsigned>(h));
        q.score =
            7 + static_cast<int>(rng() % static_cast<unsigned>(levels)) * (levels == 4 ? 20 : 1);
        q.rank = q.score;
      }
      std::vector<int> idx(static_cast<std::size_t>(n));
      for (int i = 0; i < n; ++i) idx[static_cast<std::size_t>(i)] = i;
      const float robust = trial % 2 == 0 ? 0.9f : 1.0f;
      const int k = 1 + static_cast<int>(rng() % static_cast<unsigned>(n));
      const int pool = trial % 5 == 0 ? k + static_cast<int>(rng() % 50) : 0;
      features::detail::anms a;
      a.reserve(static_cast<std::size_t>(n), w, h);
      std::vector<int> out(static_cast<std::size_t>(n), -1);
      const int got = a.select(c.data(), idx.data(), n, pool, k, w, h, robust, out.data());
      out.resize(static_cast<std::size_t>(got));
      std::sort(out.begin(), out.end());
      // The reference in double: robust 0.9f against 0.9 could differ only for scores s, t with
      // s = 0.9 t, which the float test resolves the same way for scores below 256.
      const std::vector<int> ref = anms_reference(c, pool, k, static_cast<double>(robust));
      INFO("trial " << trial << " n " << n << " k " << k << " pool " << pool);
      CHECK(out == ref);
    }
  }

  TEST_CASE(
      "ANMS spread rule: per-level budgets, deterministic, no allocation, other rules unchanged") {
    cv::Mat a = euroc_frame(0), b = euroc_frame(2);
    features::orb_params p;  // the default: ANMS share 0.4 among the strongest 2 budgets
    REQUIRE(p.spread_by == features::spread_rule::anms);
    features::orb_extractor<> orb(p);
    REQUIRE(orb.prepare(a.cols, a.rows).ok());
    std::vector<orb_keypoint> k1(orb.max_keypoints()), k2(k1.size());
    std::vector<orb_descriptor> d1(k1.size()), d2(k1.size());
    auto n1 = orb.extract(view_of(a), k1, d1);
    REQUIRE(n1.has_value());
    CHECK(*n1 == 1000);
    std::vector<int> per_level(8, 0);
    for (std::size_t i = 0; i < *n1; ++i) ++per_level[static_cast<std::size_t>(k1[i].octave)];
    for (int l = 0; l < 8; ++l)
      CHECK(per_level[static_cast<std::size_t>(l)] == orb.level_budget(l));
    {
      quadnav_test::alloc_counter allocs;
      for (int i = 0; i < 3; ++i) CHECK(orb.extract(view_of(i % 2 ? a : b), k2, d2).has_value());
      CHECK(allocs.count() == 0);
    }
    auto n2 = orb.extract(view_of(a), k2, d2);
    REQUIRE(n2.has_value());
    REQUIRE(*n1 == *n2);
    CHECK(std::memcmp(k1.data(), k2.data(), *n1 * sizeof(orb_keypoint)) == 0);
    CHECK(std::memcmp(d1.data(), d2.data(), *n1 * sizeof(orb_descriptor)) == 0);
    // The ANMS share differs from the quadtree's and from ANMS among all corners.
    features::orb_params q = p;
    q.spread_by = features::spread_rule::quadtree;
    features::orb_extractor<> tree(q);
    std::vector<orb_keypoint> k3(k1.size());
    auto n3 = tree.extract(view_of(a), k3, {});
    REQUIRE(n3.has_value());
    CHECK(*n3 == *n1);
    CHECK(std::memcmp(k1.data(), k3.data(), *n1 * sizeof(orb_keypoint)) != 0);
    q = p;
    q.anms_pool = 0.0f;
    features::orb_extractor<> all(q);
    auto n5 = all.extract(view_of(a), k3, {});
    REQUIRE(n5.has_value());
    CHECK(*n5 == *n1);
    CHECK(std::memcmp(k1.data(), k3.data(), *n1 * sizeof(orb_keypoint)) != 0);
    // ANMS alone (spread 1) also fills each level's budget; every kept corner is a detected one.
    p.spread = 1.0f;
    features::orb_extractor<> alone(p);
    auto n4 = alone.extract(view_of(a), k3, {});
    REQUIRE(n4.has_value());
    CHECK(*n4 == 1000);
  }

  TEST_CASE("ANMS parameters out of range are refused") {
    gray8_image frame(752, 480);
    std::vector<orb_keypoint> kps(
        features::orb_extractor<>::max_keypoints_for(features::orb_params{}));
    for (int bad = 0; bad < 4; ++bad) {
      features::orb_params p;
      p.spread_by = features::spread_rule::anms;
      if (bad == 0) p.anms_robust = 0.0f;
      if (bad == 1) p.anms_robust = 1.5f;
      if (bad == 2) p.anms_pool = 0.5f;
      if (bad == 3) p.anms_pool = std::numeric_limits<float>::quiet_NaN();
      features::orb_extractor<> orb(p);
      CHECK(orb.extract(frame.cview(), kps, {}).error() == errc::invalid_argument);
    }
  }

  TEST_CASE_TEMPLATE_DEFINE("patch moments: backends equal scalar", B, moment_backends) {
    quadnav_test::guarded_image img(97, 71);
    img.fill_random(11);
    int umax[17];
    features::detail::circular_patch(15, umax);
    const features::detail::moment_weights w(umax);
    for (int y = 16; y < 71 - 16; y += 3)
      for (int x = 16; x < 97 - 17; x += 5) {
        int a10 = 0, a01 = 0, b10 = 0, b01 = 0;
        const std::uint8_t* c = img.cview().row(y) + x;
        features::detail::patch_moments(c, img.cview().stride(), umax, 15, a10, a01);
        features::detail::patch_moments_simd<B>(c, img.cview().stride(), w, umax, b10, b01);
        CHECK(a10 == b10);
        CHECK(a01 == b01);
      }
  }
  TEST_CASE_TEMPLATE_APPLY(moment_backends, simd::all_backends);

  TEST_CASE(
      "angle: equal to cv::fastAtan2 of the moments and within 0.3 deg of a double reference") {
    cv::Mat im = euroc_frame(0);
    REQUIRE(!im.empty());
    features::orb_extractor<> orb;
    std::vector<orb_keypoint> kps(features::orb_extractor<>::max_keypoints_for(orb.params()));
    auto n = orb.extract(view_of(im), kps, {});
    REQUIRE(n.has_value());
    REQUIRE(*n > 900);
    int umax[17];
    features::detail::circular_patch(15, umax);
    double worst = 0;
    for (std::size_t i = 0; i < *n; ++i) {
      int x = 0, y = 0;
      orb.level_position(i, x, y);
      const auto lv = orb.level(kps[i].octave);
      // Double-precision reference: centroid over the disc of radius 15 (umax rows).
      double m10 = 0, m01 = 0;
      for (int v = -15; v <= 15; ++v)
        for (int u = -umax[std::abs(v)]; u <= umax[std::abs(v)]; ++u) {
          const double p = lv(x + u, y + v);
          m10 += u * p;
          m01 += v * p;
        }
      double ref = std::atan2(m01, m10) * 180.0 / 3.14159265358979323846;
      if (ref < 0) ref += 360.0;
      double d = std::fabs(ref - static_cast<double>(kps[i].angle));
      d = std::min(d, 360.0 - d);
      worst = std::max(worst, d);
      CHECK(kps[i].angle == cv::fastAtan2(static_cast<float>(m01), static_cast<float>(m10)));
      CHECK(kps[i].angle >= 0.0f);
      CHECK(kps[i].angle < 360.0f);
    }
    MESSAGE("largest angle error against double atan2: " << worst << " deg");
    CHECK(worst < 0.3);
  }

  TEST_CASE("rBRIEF bits equal cv::ORB::compute for the same keypoint, angle and blurred level") {
    cv::Mat im = euroc_frame(1);
    REQUIRE(!im.empty());
    features::orb_extractor<> orb;
    std::vector<orb_keypoint> kps(features::orb_extractor<>::max_keypoints_for(orb.params()));
    auto n = orb.extract(view_of(im), kps, {});
    REQUIRE(n.has_value());
    auto cv_orb = cv::ORB::create(5000, 1.2f, 1, 19, 0, 2, cv::ORB::FAST_SCORE, 31, 20);
    std::size_t compared = 0, equal = 0;
    for (int l = 0; l < orb.levels(); ++l) {
      const auto lv = orb.level(l);
      cv::Mat level(lv.height(), lv.width(), CV_8UC1, const_cast<std::uint8_t*>(lv.data()),
                    static_cast<std::size_t>(lv.stride()));
      level = level.clone();
      // OpenCV ORB pads the level (reflect-101) and blurs it in place as a region of the padded
      // image (7x7, sigma 2); that path can differ by one grey level from a blur of the bare
      // image, so the reference blur is made the same way.
      cv::Mat padded;
      cv::copyMakeBorder(level, padded, 32, 32, 32, 32, cv::BORDER_REFLECT_101);
      cv::Mat blurred = padded(cv::Rect(32, 32, level.cols, level.rows));
      cv::GaussianBlur(blurred, blurred, cv::Size(7, 7), 2, 2, cv::BORDER_REFLECT_101);
      std::vector<cv::KeyPoint> cvk;
      std::vector<std::size_t> idx;
      for (std::size_t i = 0; i < *n; ++i) {
        if (kps[i].octave != l) continue;
        int x = 0, y = 0;
        orb.level_position(i, x, y);
        cvk.emplace_back(static_cast<float>(x), static_cast<float>(y), 31.f, kps[i].angle,
                         kps[i].response, 0);
        cvk.back().class_id = static_cast<int>(i);
      }
      cv::Mat desc;
      cv_orb->compute(level, cvk, desc);
      for (std::size_t k = 0; k < cvk.size(); ++k) {
        const std::size_t i = static_cast<std::size_t>(cvk[k].class_id);
        int x = 0, y = 0;
        orb.level_position(i, x, y);
        // Every compiled backend of the pattern rotation, scalar included.
        orb_descriptor ours{}, scalar{};
        const std::uint8_t* centre = blurred.ptr<std::uint8_t>(y) + x;
        const auto step = static_cast<std::ptrdiff_t>(blurred.step);
        features::detail::rbrief_describe<simd::best_backend>(centre, step, kps[i].angle,
                                                              ours.bytes);
        features::detail::rbrief_describe<simd::scalar_t>(centre, step, kps[i].angle, scalar.bytes);
#if QUADNAV_HAS_SSE
        orb_descriptor sse{};
        features::detail::rbrief_describe<simd::sse_t>(centre, step, kps[i].angle, sse.bytes);
        CHECK(std::memcmp(sse.bytes, scalar.bytes, 32) == 0);
#endif
        CHECK(std::memcmp(ours.bytes, scalar.bytes, 32) == 0);
        ++compared;
        equal +=
            std::memcmp(ours.bytes, desc.ptr<std::uint8_t>(static_cast<int>(k)), 32) == 0 ? 1u : 0u;
      }
    }
    MESSAGE("descriptors compared: " << compared << ", bit-identical: " << equal);
    CHECK(compared > 800);
    CHECK(equal == compared);
  }

  TEST_CASE("keypoints: count, levels, borders, sizes as ORB-SLAM defines them") {
    cv::Mat im = euroc_frame(0);
    REQUIRE(!im.empty());
    features::orb_extractor<> orb;
    std::vector<orb_keypoint> kps(features::orb_extractor<>::max_keypoints_for(orb.params()));
    std::vector<orb_descriptor> desc(kps.size());
    auto n = orb.extract(view_of(im), kps, desc);
    REQUIRE(n.has_value());
    CHECK(*n >= 950);
    CHECK(*n <= orb.max_keypoints());
    int per_level[8] = {};
    for (std::size_t i = 0; i < *n; ++i) {
      const auto& k = kps[i];
      REQUIRE(k.octave >= 0);
      REQUIRE(k.octave < 8);
      ++per_level[k.octave];
      const float s = orb.scale(k.octave);
      CHECK(k.size == doctest::Approx(31.0 * std::pow(1.2, k.octave)).epsilon(1e-5));
      int x = 0, y = 0;
      orb.level_position(i, x, y);
      CHECK(x >= 19);
      CHECK(y >= 19);
      CHECK(x < orb.level(k.octave).width() - 19);
      CHECK(y < orb.level(k.octave).height() - 19);
      CHECK(k.x == static_cast<float>(x) * (k.octave == 0 ? 1.0f : s));
      CHECK(k.response >= 7.0f);
    }
    // Budgets: the geometric series, each level near its share.
    for (int l = 0; l < 8; ++l) {
      CHECK(per_level[l] <= orb.level_budget(l) + 3);
      CHECK(per_level[l] >= orb.level_budget(l) * 8 / 10);
    }
    CHECK(orb.level_budget(0) == 217);  // 1000 (1 - 1/1.2) / (1 - 1.2^-8), rounded
  }

  TEST_CASE_TEMPLATE_DEFINE("the whole extractor: every backend gives the scalar output", B,
                            orb_backends) {
    // FAST and the 3x3 maxima run on backend B here; the pyramid, blur, moments and rBRIEF on
    // B as well, or on AVX2 for B = AVX-512 (features::kernel_backend_t).
    using ext = features::orb_extractor<image::no_enhancement,
                                        image::bilinear_kernel<features::kernel_backend_t<B>>,
                                        features::simd_fast<B>>;
    using ref_ext =
        features::orb_extractor<image::no_enhancement, image::bilinear_kernel<simd::scalar_t>,
                                features::simd_fast<simd::scalar_t>>;
    // Under every keypoint position rule (the sub-pixel one reads the level's score map).
    for (features::position_rule rule :
         {features::position_rule::level_corner, features::position_rule::pixel_centre,
          features::position_rule::pixel_centre_subpixel}) {
      for (int i = 0; i < 2; ++i) {
        CAPTURE(static_cast<int>(rule));
        cv::Mat a = euroc_frame(i);
        REQUIRE(!a.empty());
        // An awkward width (not a multiple of 16 or 32 on any level).
        if (i == 1) a = a(cv::Rect(3, 5, 701, 459)).clone();
        features::orb_params p;
        p.position = rule;
        ext got(p);
        ref_ext ref(p);
        std::vector<orb_keypoint> k1(ref.max_keypoints_for(ref.params())), k2(k1.size());
        std::vector<orb_descriptor> d1(k1.size()), d2(k1.size());
        auto n1 = ref.extract(view_of(a), k1, d1);
        auto n2 = got.extract(view_of(a), k2, d2);
        REQUIRE(n1.has_value());
        REQUIRE(n2.has_value());
        REQUIRE(*n1 == *n2);
        CHECK(*n1 > 900);
        CHECK(std::memcmp(k1.data(), k2.data(), *n1 * sizeof(orb_keypoint)) == 0);
        CHECK(std::memcmp(d1.data(), d2.data(), *n1 * sizeof(orb_descriptor)) == 0);
      }
    }
  }
  TEST_CASE_TEMPLATE_APPLY(orb_backends, features::all_backends);

  TEST_CASE("descriptors from the windowed blur equal rBRIEF on the fully blurred level") {
    // The extractor blurs only the 37x37 windows that rBRIEF reads; the reference blurs every
    // level completely. Both retention rules and a mask (which reorders nothing but drops
    // keypoints) are covered.
    cv::Mat a = euroc_frame(2);
    REQUIRE(!a.empty());
    cv::Mat mask(a.size(), CV_8UC1, cv::Scalar(255));
    mask.rowRange(a.rows / 3, a.rows / 2).setTo(0);
    for (float over : {1.0f, 2.0f}) {
      for (bool masked : {false, true}) {
        features::orb_params p;
        p.oversample = over;
        features::orb_extractor<> orb(p);
        std::vector<orb_keypoint> kps(orb.max_keypoints_for(p));
        std::vector<orb_descriptor> desc(kps.size());
        auto n = masked ? orb.extract(view_of(a), view_of(mask), kps, desc)
                        : orb.extract(view_of(a), kps, desc);
        REQUIRE(n.has_value());
        REQUIRE(*n > 500);
        image::gaussian7_blur blur;
        blur.prepare(a.cols);
        std::vector<gray8_image> full;
        for (int l = 0; l < orb.levels(); ++l) {
          const auto lv = orb.level(l);
          full.emplace_back(lv.width(), lv.height());
          REQUIRE(blur.run(lv, full.back().view()).ok());
        }
        std::size_t same = 0;
        for (std::size_t i = 0; i < *n; ++i) {
          int x = 0, y = 0;
          orb.level_position(i, x, y);
          const auto bl = full[static_cast<std::size_t>(kps[i].octave)].cview();
          orb_descriptor d{};
          features::detail::rbrief_describe(bl.row(y) + x, bl.stride(), kps[i].angle, d.bytes);
          same += std::memcmp(d.bytes, desc[i].bytes, 32) == 0 ? 1u : 0u;
        }
        CHECK(same == *n);
      }
    }
  }

  TEST_CASE("zero heap allocations per frame after warm-up") {
    cv::Mat a = euroc_frame(0), b = euroc_frame(2);
    features::orb_extractor<> orb;
    REQUIRE(orb.prepare(a.cols, a.rows).ok());
    std::vector<orb_keypoint> kps(orb.max_keypoints());
    std::vector<orb_descriptor> desc(orb.max_keypoints());
    REQUIRE(orb.extract(view_of(a), kps, desc).has_value());
    quadnav_test::alloc_counter allocs;
    for (int i = 0; i < 3; ++i) {
      auto n = orb.extract(view_of(i % 2 ? a : b), kps, desc);
      CHECK(n.has_value());
    }
    CHECK(allocs.count() == 0);
  }

  TEST_CASE("deterministic: the same frame twice gives the same output") {
    cv::Mat a = euroc_frame(0);
    features::orb_extractor<> orb;
    std::vector<orb_keypoint> k1(orb.max_keypoints_for(orb.params())), k2(k1.size());
    std::vector<orb_descriptor> d1(k1.size()), d2(k1.size());
    auto n1 = orb.extract(view_of(a), k1, d1);
    auto n2 = orb.extract(view_of(a), k2, d2);
    REQUIRE(n1.has_value());
    REQUIRE(*n1 == *n2);
    CHECK(std::memcmp(k1.data(), k2.data(), *n1 * sizeof(orb_keypoint)) == 0);
    CHECK(std::memcmp(d1.data(), d2.data(), *n1 * sizeof(orb_descriptor)) == 0);
  }

  TEST_CASE("the mask drops keypoints on zero pixels") {
    cv::Mat a = euroc_frame(0);
    cv::Mat mask(a.size(), CV_8UC1, cv::Scalar(255));
    mask.colRange(0, a.cols / 2).setTo(0);
    features::orb_extractor<> orb;
    std::vector<orb_keypoint> kps(orb.max_keypoints_for(orb.params()));
    std::vector<orb_descriptor> desc(kps.size());
    auto n = orb.extract(view_of(a), view_of(mask), kps, desc);
    REQUIRE(n.has_value());
    CHECK(*n > 200);
    for (std::size_t i = 0; i < *n; ++i) CHECK(kps[i].x >= static_cast<float>(a.cols / 2) - 0.5f);
  }

  TEST_CASE("bad input gets a clear error and leaves the outputs untouched") {
    features::orb_extractor<> orb;
    std::vector<orb_keypoint> kps(orb.max_keypoints_for(orb.params()));
    std::vector<orb_descriptor> desc(kps.size());
    kps[0].x = -1.0f;
    gray8_image tiny(100, 80);
    CHECK(orb.extract(tiny.cview(), kps, desc).error() == errc::bad_size);
    CHECK(orb.extract(const_gray8_view(), kps, desc).error() == errc::empty_input);
    gray8_image frame(752, 480);
    gray8_image wrong_mask(100, 100);
    CHECK(orb.extract(frame.cview(), wrong_mask.cview(), kps, desc).error() == errc::bad_size);
    std::vector<orb_keypoint> few(10);
    CHECK(orb.extract(frame.cview(), few, desc).error() == errc::capacity_exceeded);
    const std::uint8_t dummy[16] = {};
    CHECK(orb.extract(const_gray8_view(dummy, 752, 480, 100), kps, desc).error() ==
          errc::bad_stride);
    CHECK(kps[0].x == -1.0f);
    features::orb_params p;
    p.scale_factor = 3.0f;
    features::orb_extractor<> bad(p);
    CHECK(bad.extract(frame.cview(), kps, desc).error() == errc::invalid_argument);
    p = features::orb_params{};
    p.min_threshold = 30;
    features::orb_extractor<> bad2(p);
    CHECK(bad2.extract(frame.cview(), kps, desc).error() == errc::invalid_argument);
    // A blank frame is valid and has no corners.
    auto n = orb.extract(frame.cview(), kps, desc);
    REQUIRE(n.has_value());
    CHECK(*n == 0);
  }

  TEST_CASE("cv::FAST as the detector policy gives the same keypoints") {
    cv::Mat a = euroc_frame(1);
    features::orb_extractor<> ours;
    features::orb_extractor<image::no_enhancement, image::bilinear_kernel<>, features::opencv_fast>
        ref;
    std::vector<orb_keypoint> k1(ours.max_keypoints_for(ours.params())), k2(k1.size());
    auto n1 = ours.extract(view_of(a), k1, {});
    auto n2 = ref.extract(view_of(a), k2, {});
    REQUIRE(n1.has_value());
    REQUIRE(n2.has_value());
    REQUIRE(*n1 == *n2);
    CHECK(std::memcmp(k1.data(), k2.data(), *n1 * sizeof(orb_keypoint)) == 0);
  }
}
