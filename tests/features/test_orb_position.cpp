// quadnav-test: imgcodecs
// orb_params::position (docs/features.md, "The keypoint position on levels > 0"): the parabola
// vertex, the level-0 position error against a synthetic image whose blob centres are known,
// graf1 -> graf3 correspondences, every backend equal, no allocation per frame, descriptors
// unchanged across the rules.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "quadnav/features/detail/subpixel.hpp"
#include "quadnav/features/orb.hpp"
#include "test_support.hpp"

using namespace quadnav;
using features::orb_descriptor;
using features::orb_keypoint;
using features::position_rule;

namespace {

const_gray8_view view_of(const cv::Mat& m) {
  return const_gray8_view(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
}

cv::Mat euroc_frame(int i) {
  const std::string dir = quadnav_test::test_data("euroc/V1_01_easy_mini/mav0/cam0/data/");
  static const char* names[] = {"1403715274312143104.png", "1403715274362142976.png",
                                "1403715274412143104.png"};
  return cv::imread(dir + names[i], cv::IMREAD_GRAYSCALE);
}

// The vertex of the parabola through (-1, a), (0, b), (1, c) in double precision, 0 without a
// strict maximum, clamped to [-0.5, 0.5].
double vertex_reference(int a, int b, int c) {
  const double curv = static_cast<double>(a) - 2.0 * b + c;
  if (!(curv < 0.0)) return 0.0;
  const double t = 0.5 * (static_cast<double>(a) - c) / curv;
  return std::clamp(t, -0.5, 0.5);
}

struct blob {
  double x, y;  // centre in level-0 pixels (pixel centres at integers)
};

// Bright Gaussian blobs on a dark background at random sub-pixel centres on a jittered grid,
// each pixel the mean of 8x8 samples over its area (no aliasing of the centre). Sigmas span
// 1.3 to 4 px so that the blobs are FAST maxima on level 0 and on the levels above.
cv::Mat blob_image(int w, int h, unsigned seed, std::vector<blob>& truth) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-6.0, 6.0), sig(1.3, 4.0);
  const int step = 48;
  std::vector<double> sigma;
  truth.clear();
  for (int gy = step; gy + step <= h; gy += step)
    for (int gx = step; gx + step <= w; gx += step) {
      truth.push_back({gx + jitter(rng), gy + jitter(rng)});
      sigma.push_back(sig(rng));
    }
  cv::Mat img(h, w, CV_8UC1, cv::Scalar(30));
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const double s2 = 2.0 * sigma[i] * sigma[i];
    const int r = static_cast<int>(std::ceil(4.0 * sigma[i])) + 1;
    const int cx = static_cast<int>(std::lround(truth[i].x)),
              cy = static_cast<int>(std::lround(truth[i].y));
    for (int y = cy - r; y <= cy + r; ++y)
      for (int x = cx - r; x <= cx + r; ++x) {
        double acc = 0.0;
        for (int sy = 0; sy < 8; ++sy)
          for (int sx = 0; sx < 8; ++sx) {
            const double px = x - 0.5 + (sx + 0.5) / 8.0 - truth[i].x;
            const double py = y - 0.5 + (sy + 0.5) / 8.0 - truth[i].y;
            acc += std::exp(-(px * px + py * py) / s2);
          }
        const double v = 30.0 + 200.0 * acc / 64.0;
        std::uint8_t& p = img.at<std::uint8_t>(y, x);
        p = static_cast<std::uint8_t>(
            std::min(255.0, std::max(static_cast<double>(p), std::round(v))));
      }
  }
  return img;
}

struct run {
  std::vector<orb_keypoint> k;
  std::vector<orb_descriptor> d;
  std::vector<int> lx, ly;     // integer level positions
  std::vector<double> rx, ry;  // per level: level-0 size / level size
  std::vector<float> scale;    // per level: scale_factor^l as the extractor has it
};

run extract_with(const cv::Mat& im, position_rule rule, int nfeatures = 1000) {
  features::orb_params p;
  p.nfeatures = nfeatures;
  p.position = rule;
  features::orb_extractor<> orb(p);
  run r;
  r.k.resize(orb.max_keypoints_for(p));
  r.d.resize(r.k.size());
  auto n = orb.extract(view_of(im), r.k, r.d);
  REQUIRE(n.has_value());
  r.k.resize(*n);
  r.d.resize(*n);
  for (int l = 0; l < orb.levels(); ++l) {
    r.rx.push_back(static_cast<double>(im.cols) / orb.level(l).width());
    r.ry.push_back(static_cast<double>(im.rows) / orb.level(l).height());
    r.scale.push_back(orb.scale(l));
  }
  for (std::size_t i = 0; i < *n; ++i) {
    int x = 0, y = 0;
    orb.level_position(i, x, y);
    r.lx.push_back(x);
    r.ly.push_back(y);
  }
  return r;
}

// Mean distance of the one-to-one correspondences within 3 px between image-1 keypoints
// projected by h and image-2 keypoints (greedy, nearest first).
double mean_correspondence_error(const std::vector<orb_keypoint>& k1,
                                 const std::vector<orb_keypoint>& k2, const cv::Mat& h,
                                 int& count) {
  struct cand {
    double d;
    std::size_t i, j;
  };
  std::vector<cand> close;
  for (std::size_t i = 0; i < k1.size(); ++i) {
    const double x = static_cast<double>(k1[i].x), y = static_cast<double>(k1[i].y);
    const double w = h.at<double>(2, 0) * x + h.at<double>(2, 1) * y + h.at<double>(2, 2);
    const double px = (h.at<double>(0, 0) * x + h.at<double>(0, 1) * y + h.at<double>(0, 2)) / w;
    const double py = (h.at<double>(1, 0) * x + h.at<double>(1, 1) * y + h.at<double>(1, 2)) / w;
    for (std::size_t j = 0; j < k2.size(); ++j) {
      const double d =
          std::hypot(px - static_cast<double>(k2[j].x), py - static_cast<double>(k2[j].y));
      if (d <= 3.0) close.push_back({d, i, j});
    }
  }
  std::sort(close.begin(), close.end(), [](const cand& a, const cand& b) {
    return a.d < b.d || (a.d == b.d && (a.i < b.i || (a.i == b.i && a.j < b.j)));
  });
  std::vector<char> u1(k1.size(), 0), u2(k2.size(), 0);
  double sum = 0.0;
  count = 0;
  for (const auto& c : close) {
    if (u1[c.i] || u2[c.j]) continue;
    u1[c.i] = u2[c.j] = 1;
    sum += c.d;
    ++count;
  }
  return count ? sum / count : 0.0;
}

}  // namespace

TEST_SUITE("features.orb_position") {
  TEST_CASE("parabola_peak: the double-precision vertex on random triples, and the edge cases") {
    using features::detail::parabola_peak;
    std::mt19937 rng(11);
    std::uniform_int_distribution<int> v(0, 3 * 255);  // the 3x3 sums reach 765
    int peaks = 0, clamped = 0;
    for (int i = 0; i < 200000; ++i) {
      const int a = v(rng), b = v(rng), c = v(rng);
      const double ref = vertex_reference(a, b, c);
      const float got = parabola_peak(a, b, c);
      REQUIRE(std::fabs(static_cast<double>(got) - ref) <= 1e-6);
      peaks += a - 2 * b + c < 0 ? 1 : 0;
      clamped += std::fabs(ref) == 0.5 ? 1 : 0;
    }
    CHECK(peaks > 50000);  // both branches and the clamp are exercised
    CHECK(clamped > 1000);
    // Flat, or rising / falling through 0 (no curvature or an upward one): no offset.
    CHECK(parabola_peak(5, 5, 5) == 0.0f);
    CHECK(parabola_peak(1, 2, 3) == 0.0f);
    CHECK(parabola_peak(3, 2, 1) == 0.0f);
    CHECK(parabola_peak(1, 3, 6) == 0.0f);
    CHECK(parabola_peak(9, 2, 9) == 0.0f);
    CHECK(parabola_peak(0, 0, 0) == 0.0f);
    // Symmetric peak: 0; the vertex leans to the larger neighbour.
    CHECK(parabola_peak(3, 9, 3) == 0.0f);
    CHECK(static_cast<double>(parabola_peak(0, 8, 4)) == doctest::Approx(1.0 / 6.0));
    CHECK(static_cast<double>(parabola_peak(4, 8, 0)) == doctest::Approx(-1.0 / 6.0));
    // A neighbour equal to the centre: the vertex is halfway, the bound.
    CHECK(parabola_peak(10, 10, 0) == -0.5f);
    CHECK(parabola_peak(0, 10, 10) == 0.5f);
    // Beyond the bound (the centre is not the maximum): clamped.
    CHECK(parabola_peak(100, 60, 0) == -0.5f);
    CHECK(parabola_peak(0, 60, 100) == 0.5f);
  }

  TEST_CASE("score_peak_offset: column sums across x, row sums across y") {
    // 3x3 neighbourhood in a map of stride 5 (the peak at row 1, column 1).
    const std::uint8_t map[3 * 5] = {1, 2, 0, 9, 9,  //
                                     4, 8, 2, 9, 9,  //
                                     1, 6, 2, 9, 9};
    float dx = 0.0f, dy = 0.0f;
    features::detail::score_peak_offset(map + 5 + 1, 5, dx, dy);
    // Columns 6, 16, 4; rows 3, 14, 9.
    CHECK(static_cast<double>(dx) == doctest::Approx(vertex_reference(6, 16, 4)));
    CHECK(static_cast<double>(dy) == doctest::Approx(vertex_reference(3, 14, 9)));
    CHECK(dx < 0.0f);
    CHECK(dy > 0.0f);
    CHECK(features::detail::level_to_base(0.0f, 1.0f) == 0.0f);
    CHECK(static_cast<double>(features::detail::level_to_base(10.0f, 1.44f)) ==
          doctest::Approx(10.5 * 1.44 - 0.5).epsilon(1e-6));
  }

  TEST_CASE(
      "synthetic blobs: the sub-pixel rule is closer to the true centres; pixel_centre on levels > "
      "0") {
    // Per mode: the mean distance to the true centre of level-0 keypoints and of levels > 0, and
    // the mean signed x and y error on levels > 0 in units of 0.5 (s - 1), level_corner's bias.
    double err0[3] = {0, 0, 0}, errup[3] = {0, 0, 0}, bias_up[3] = {0, 0, 0};
    // The same for the best any integer level position could do: the level pixel nearest to the
    // true centre, mapped by pixel_centre's rule.
    double grid0 = 0, gridup = 0;
    long n0 = 0, nup = 0;
    const position_rule rules[3] = {position_rule::level_corner, position_rule::pixel_centre,
                                    position_rule::pixel_centre_subpixel};
    for (unsigned seed : {1u, 2u, 3u}) {
      std::vector<blob> truth;
      const cv::Mat im = blob_image(816, 624, seed, truth);
      run r[3];
      for (int m = 0; m < 3; ++m) r[m] = extract_with(im, rules[m]);
      REQUIRE(r[0].k.size() == r[1].k.size());
      REQUIRE(r[0].k.size() == r[2].k.size());
      for (std::size_t i = 0; i < r[0].k.size(); ++i) {
        const int l = r[0].k[i].octave;
        const double s = std::pow(1.2, l);
        // The nearest blob to the pixel-centre position; kept only within one level pixel of the
        // centre (the FAST maximum at the blob), which drops keypoints on the blobs' flanks.
        const orb_keypoint& pc = r[1].k[i];
        double best = 1e9;
        std::size_t bi = 0;
        for (std::size_t b = 0; b < truth.size(); ++b) {
          const double d = std::hypot(static_cast<double>(pc.x) - truth[b].x,
                                      static_cast<double>(pc.y) - truth[b].y);
          if (d < best) best = d, bi = b;
        }
        if (best > s) continue;
        {
          const double rx = r[0].rx[static_cast<std::size_t>(l)],
                       ry = r[0].ry[static_cast<std::size_t>(l)];
          const double gx = (std::round((truth[bi].x + 0.5) / rx - 0.5) + 0.5) * rx - 0.5;
          const double gy = (std::round((truth[bi].y + 0.5) / ry - 0.5) + 0.5) * ry - 0.5;
          (l == 0 ? grid0 : gridup) += std::hypot(gx - truth[bi].x, gy - truth[bi].y);
        }
        for (int m = 0; m < 3; ++m) {
          const double ex = static_cast<double>(r[m].k[i].x) - truth[bi].x;
          const double ey = static_cast<double>(r[m].k[i].y) - truth[bi].y;
          if (l == 0) {
            err0[m] += std::hypot(ex, ey);
          } else {
            errup[m] += std::hypot(ex, ey);
            bias_up[m] += 0.5 * (ex + ey) / (0.5 * (s - 1.0));
          }
        }
        (l == 0 ? n0 : nup) += 1;
      }
    }
    for (int m = 0; m < 3; ++m) {
      err0[m] /= static_cast<double>(std::max(1L, n0));
      errup[m] /= static_cast<double>(std::max(1L, nup));
      bias_up[m] /= static_cast<double>(std::max(1L, nup));
    }
    grid0 /= static_cast<double>(std::max(1L, n0));
    gridup /= static_cast<double>(std::max(1L, nup));
    MESSAGE("blob keypoints: level 0 "
            << n0 << ", levels > 0 " << nup
            << "\n  mean error level 0 (corner / centre / subpixel): " << err0[0] << " / "
            << err0[1] << " / " << err0[2] << "\n  mean error levels > 0:                          "
            << errup[0] << " / " << errup[1] << " / " << errup[2]
            << "\n  nearest level pixel, level 0 / levels > 0:      " << grid0 << " / " << gridup
            << "\n  mean signed error / 0.5 (s - 1), levels > 0:     " << bias_up[0] << " / "
            << bias_up[1] << " / " << bias_up[2]);
    REQUIRE(n0 >= 100);
    REQUIRE(nup >= 100);
    // Level 0: level_corner and pixel_centre agree exactly. No integer position beats the
    // nearest pixel (about 0.383 px for uniformly placed centres, the mean distance to a unit
    // square's centre); the FAST maximum is not always that pixel. The sub-pixel rule must beat
    // the nearest pixel itself, i.e. every integer rule, by a quarter at least.
    CHECK(err0[0] == err0[1]);
    CHECK(grid0 > 0.30);
    CHECK(grid0 < 0.46);
    CHECK(err0[0] >= grid0);
    CHECK(err0[2] < err0[0]);
    CHECK(err0[2] < 0.75 * grid0);
    // Levels > 0: level_corner carries the -0.5 (s - 1) shift per axis (about -1 in these units,
    // the quantisation is zero-mean), pixel_centre does not, so its mean distance is smaller.
    CHECK(bias_up[0] < -0.7);
    CHECK(bias_up[0] > -1.3);
    CHECK(std::fabs(bias_up[1]) < 0.3);
    CHECK(errup[1] < errup[0]);
    CHECK(errup[1] >= gridup);
    CHECK(errup[2] < errup[1]);
    CHECK(errup[2] < 0.75 * gridup);
  }

  TEST_CASE("descriptors, angles, responses, levels do not depend on the position rule") {
    const cv::Mat a = euroc_frame(0);
    REQUIRE(!a.empty());
    const run r0 = extract_with(a, position_rule::level_corner);
    for (position_rule rule : {position_rule::pixel_centre, position_rule::pixel_centre_subpixel}) {
      const run r = extract_with(a, rule);
      REQUIRE(r.k.size() == r0.k.size());
      REQUIRE(r0.k.size() > 900);
      std::size_t moved = 0;
      for (std::size_t i = 0; i < r.k.size(); ++i) {
        CHECK(r.lx[i] == r0.lx[i]);
        CHECK(r.ly[i] == r0.ly[i]);
        CHECK(r.k[i].angle == r0.k[i].angle);
        CHECK(r.k[i].response == r0.k[i].response);
        CHECK(r.k[i].size == r0.k[i].size);
        CHECK(r.k[i].octave == r0.k[i].octave);
        CHECK(std::memcmp(r.d[i].bytes, r0.d[i].bytes, sizeof(r.d[i].bytes)) == 0);
        // The level_corner position is x s, bit for bit (the default is unchanged); the others
        // map the level pixel's centre with the size ratio r, pixel_centre exactly, the sub-pixel
        // rule within half a level pixel.
        const auto lv = static_cast<std::size_t>(r.k[i].octave);
        const float s = r0.scale[lv];
        CHECK(r0.k[i].x ==
              (lv == 0 ? static_cast<float>(r0.lx[i]) : static_cast<float>(r0.lx[i]) * s));
        CHECK(r0.k[i].y ==
              (lv == 0 ? static_cast<float>(r0.ly[i]) : static_cast<float>(r0.ly[i]) * s));
        const float cx = features::detail::level_to_base(static_cast<float>(r.lx[i]),
                                                         static_cast<float>(r.rx[lv]));
        const float cy = features::detail::level_to_base(static_cast<float>(r.ly[i]),
                                                         static_cast<float>(r.ry[lv]));
        if (rule == position_rule::pixel_centre) {
          CHECK(r.k[i].x == cx);
          CHECK(r.k[i].y == cy);
        } else {
          CHECK(std::fabs(r.k[i].x - cx) <= 0.5f * static_cast<float>(r.rx[lv]) + 1e-3f);
          CHECK(std::fabs(r.k[i].y - cy) <= 0.5f * static_cast<float>(r.ry[lv]) + 1e-3f);
        }
        moved += (r.k[i].x != r0.k[i].x || r.k[i].y != r0.k[i].y) ? 1u : 0u;
      }
      CHECK(moved > r.k.size() / 2);  // the rule does act
    }
  }

  TEST_CASE("graf1 -> graf3: the sub-pixel rule lowers the mean correspondence error") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("graf1.png"));
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("H1to3p.xml"));
    const cv::Mat a = cv::imread(quadnav_test::opencv_doc_data("graf1.png"), cv::IMREAD_GRAYSCALE);
    const cv::Mat b = cv::imread(quadnav_test::opencv_doc_data("graf3.png"), cv::IMREAD_GRAYSCALE);
    cv::FileStorage fs(quadnav_test::opencv_doc_data("H1to3p.xml"), cv::FileStorage::READ);
    cv::Mat h;
    fs.getFirstTopLevelNode() >> h;
    REQUIRE(!a.empty());
    REQUIRE(!b.empty());
    REQUIRE(h.rows == 3);
    double err[3] = {0, 0, 0};
    int count[3] = {0, 0, 0};
    const position_rule rules[3] = {position_rule::level_corner, position_rule::pixel_centre,
                                    position_rule::pixel_centre_subpixel};
    for (int m = 0; m < 3; ++m) {
      const run r1 = extract_with(a, rules[m]), r2 = extract_with(b, rules[m]);
      err[m] = mean_correspondence_error(r1.k, r2.k, h, count[m]);
    }
    MESSAGE("graf n=1000 mean correspondence error (count), corner / centre / subpixel: "
            << err[0] << " (" << count[0] << ") / " << err[1] << " (" << count[1] << ") / "
            << err[2] << " (" << count[2] << ")");
    REQUIRE(count[0] > 200);
    REQUIRE(count[2] > 200);
    CHECK(err[2] < err[0]);
  }

  // Every backend gives the scalar output under each rule: the whole-extractor backend test in
  // test_orb.cpp runs all three rules.

  TEST_CASE("the new rules: zero heap allocations per frame after warm-up") {
    const cv::Mat a = euroc_frame(0), b = euroc_frame(2);
    REQUIRE(!a.empty());
    REQUIRE(!b.empty());
    for (position_rule rule : {position_rule::pixel_centre, position_rule::pixel_centre_subpixel}) {
      features::orb_params p;
      p.position = rule;
      features::orb_extractor<> orb(p);
      REQUIRE(orb.prepare(a.cols, a.rows).ok());
      std::vector<orb_keypoint> kps(orb.max_keypoints());
      std::vector<orb_descriptor> desc(orb.max_keypoints());
      REQUIRE(orb.extract(view_of(a), kps, desc).has_value());
      quadnav_test::alloc_counter allocs;
      for (int i = 0; i < 3; ++i) CHECK(orb.extract(view_of(i % 2 ? a : b), kps, desc).has_value());
      CHECK(allocs.count() == 0);
    }
  }

  TEST_CASE("a position value outside the enum is refused") {
    features::orb_params p;
    p.position = static_cast<position_rule>(7);
    CHECK(!features::orb_extractor<>::check_params(p).ok());
    p.position = position_rule::pixel_centre_subpixel;
    CHECK(features::orb_extractor<>::check_params(p).ok());
  }
}
