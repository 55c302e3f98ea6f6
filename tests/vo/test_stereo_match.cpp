// quadnav-test: imgcodecs
// Stereo matching of ORB features on rectified rows: triangulation covariance against Monte
// Carlo, sub-pixel disparities on a real photo shifted by a known fractional disparity, bad
// input. The real EuRoC pairs are in test_stereo_match_euroc.cpp.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "quadnav/features/orb.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/vo/stereo_match.hpp"
#include "test_support.hpp"

using namespace quadnav;
using quadnav::features::orb_descriptor;
using quadnav::features::orb_keypoint;

namespace {

std::string euroc_mini() { return quadnav_test::test_data("euroc/V1_01_easy_mini/mav0"); }

// The image shifted left by `d` pixels (right(x, y) = left(x + d, y)), double bilinear, 0 outside.
cv::Mat shifted(const cv::Mat& src, double d) {
  cv::Mat out(src.rows, src.cols, CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < src.rows; ++y)
    for (int x = 0; x < src.cols; ++x) {
      const double xs = x + d;
      const int x0 = static_cast<int>(std::floor(xs));
      if (x0 < 0 || x0 + 1 >= src.cols) continue;
      const double a = xs - x0;
      const double v = (1 - a) * src.at<std::uint8_t>(y, x0) + a * src.at<std::uint8_t>(y, x0 + 1);
      out.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(std::lround(v));
    }
  return out;
}

struct frame_features {
  features::orb_extractor<> orb;
  std::vector<orb_keypoint> kp;
  std::vector<orb_descriptor> desc;
  std::size_t n = 0;
  explicit frame_features(int nfeatures) : orb(params(nfeatures)) {
    kp.resize(features::orb_extractor<>::max_keypoints_for(params(nfeatures)));
    desc.resize(kp.size());
  }
  static features::orb_params params(int n) {
    features::orb_params p;
    p.nfeatures = n;
    return p;
  }
  void extract(const cv::Mat& im) {
    auto r = orb.extract(quadnav::view_of(im), kp, desc);
    REQUIRE(r.has_value());
    n = *r;
  }
  span<const orb_keypoint> keys() const { return span<const orb_keypoint>(kp.data(), n); }
  span<const orb_descriptor> descs() const { return span<const orb_descriptor>(desc.data(), n); }
};

double median(std::vector<double> v) {
  REQUIRE(!v.empty());
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

TEST_SUITE("vo/stereo_match") {
  TEST_CASE("triangulation and its covariance agree with Monte Carlo") {
    const vo::stereo_rig rig{431.7f, 364.4f, 254.2f, 0.110f};
    std::mt19937 rng(1);
    for (const auto& c :
         {std::array<double, 3>{500.0, 100.0, 460.0}, std::array<double, 3>{120.0, 400.0, 111.0},
          std::array<double, 3>{364.0, 254.0, 356.5}}) {
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      const double sigma = 0.3;
      REQUIRE(vo::triangulate<double>(rig, c[0], c[1], c[2], sigma, p, &cov));
      // Z = f b / d, X and Y by similar triangles.
      const double d = c[0] - c[2];
      CHECK(p.z() == doctest::Approx(double(rig.f) * double(rig.baseline) / d));
      CHECK(p.x() == doctest::Approx((c[0] - double(rig.cx)) * p.z() / double(rig.f)));
      CHECK(p.y() == doctest::Approx((c[1] - double(rig.cy)) * p.z() / double(rig.f)));
      // Small noise: the empirical covariance matches the first-order one within 5 %.
      std::normal_distribution<double> N(0.0, sigma * 0.05);
      Eigen::Matrix3d acc = Eigen::Matrix3d::Zero();
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      const int n = 20000;
      std::vector<Eigen::Vector3d> s(n);
      for (int i = 0; i < n; ++i) {
        Eigen::Vector3d q = Eigen::Vector3d::Zero();
        REQUIRE(vo::triangulate<double>(rig, c[0] + N(rng), c[1] + N(rng), c[2] + N(rng), 0.0, q));
        s[static_cast<std::size_t>(i)] = q;
        mean += q / n;
      }
      for (const auto& q : s) acc += (q - mean) * (q - mean).transpose() / (n - 1);
      const Eigen::Matrix3d expect = cov * 0.05 * 0.05;
      for (int i = 0; i < 3; ++i) {
        CHECK(acc(i, i) == doctest::Approx(expect(i, i)).epsilon(0.05));
      }
      CHECK(
          acc(0, 2) ==
          doctest::Approx(expect(0, 2)).epsilon(0.1).scale(std::sqrt(expect(0, 0) * expect(2, 2))));
      // sigma_Z ~ sqrt(2) sigma Z^2 / (f b).
      CHECK(std::sqrt(cov(2, 2)) == doctest::Approx(std::sqrt(2.0) * sigma * p.z() * p.z() /
                                                    (double(rig.f) * double(rig.baseline))));
    }
    Eigen::Vector3d q = Eigen::Vector3d::Zero();
    CHECK_FALSE(vo::triangulate<double>(rig, 100.0, 100.0, 100.0, 1.0, q));
    CHECK_FALSE(vo::triangulate<double>(rig, 100.0, 100.0, 101.0, 1.0, q));
  }

  TEST_CASE("a real photo shifted by a known sub-pixel disparity") {
    const cv::Mat left =
        cv::imread(euroc_mini() + "/cam0/data/1403715274312143104.png", cv::IMREAD_GRAYSCALE);
    REQUIRE(!left.empty());
    const vo::stereo_rig rig{430.0f, 376.0f, 240.0f, 0.11f};
    frame_features fl(1000), fr(1000);
    fl.extract(left);
    vo::stereo_matcher matcher(fl.kp.size());
    std::vector<vo::stereo_match> out(fl.kp.size());
    for (double D : {3.6, 14.37, 40.81}) {
      CAPTURE(D);
      const cv::Mat right = shifted(left, D);
      fr.extract(right);
      auto n = matcher.match(rig, fl.keys(), fl.descs(), fr.keys(), fr.descs(),
                             vo::pyramid_ref::of(fl.orb), vo::pyramid_ref::of(fr.orb), out);
      REQUIRE(n.has_value());
      std::vector<double> err;
      int within = 0;
      for (std::size_t i = 0; i < fl.n; ++i) {
        if (!out[i].valid()) continue;
        const double e = std::abs(static_cast<double>(out[i].disparity) - D);
        err.push_back(e);
        within += e < 0.5 ? 1 : 0;
        CHECK(out[i].depth == doctest::Approx(double(rig.f) * double(rig.baseline) /
                                              static_cast<double>(out[i].disparity))
                                  .epsilon(1e-4));
        CHECK(out[i].depth_sigma > 0.0f);
      }
      MESSAGE("shift " << D << " px: " << *n << " of " << fl.n
                       << " left keypoints matched, median |disparity error| " << median(err)
                       << " px, " << 100.0 * within / static_cast<double>(err.size())
                       << "% within 0.5 px");
      CHECK(*n == err.size());
      CHECK(*n > fl.n / 2);
      CHECK(median(err) < 0.15);
      CHECK(within > 0.9 * static_cast<double>(err.size()));
    }
  }

  TEST_CASE("bad input is refused and leaves the output untouched") {
    const cv::Mat left =
        cv::imread(euroc_mini() + "/cam0/data/1403715274312143104.png", cv::IMREAD_GRAYSCALE);
    REQUIRE(!left.empty());
    frame_features fl(300);
    fl.extract(left);
    const vo::stereo_rig rig{430.0f, 376.0f, 240.0f, 0.11f};
    const auto lp = vo::pyramid_ref::of(fl.orb);
    std::vector<vo::stereo_match> out(fl.kp.size());
    out[0].right = 1234;
    vo::stereo_matcher small(10);
    CHECK(small.match(rig, fl.keys(), fl.descs(), fl.keys(), fl.descs(), lp, lp, out).error() ==
          errc::capacity_exceeded);
    vo::stereo_matcher m(fl.kp.size());
    CHECK(m.match(vo::stereo_rig{0.0f, 1.0f, 1.0f, 0.1f}, fl.keys(), fl.descs(), fl.keys(),
                  fl.descs(), lp, lp, out)
              .error() == errc::invalid_argument);
    CHECK(
        m.match(rig, fl.keys(), fl.descs().first(1), fl.keys(), fl.descs(), lp, lp, out).error() ==
        errc::bad_size);
    CHECK(m.match(rig, fl.keys(), fl.descs(), fl.keys(), fl.descs(), lp, lp,
                  span<vo::stereo_match>(out.data(), 1))
              .error() == errc::bad_size);
    vo::pyramid_ref shallow = lp;
    shallow.levels = 1;
    bool has_upper = false;
    for (const auto& k : fl.keys()) has_upper |= k.octave > 0;
    REQUIRE(has_upper);
    CHECK(
        m.match(rig, fl.keys(), fl.descs(), fl.keys(), fl.descs(), shallow, shallow, out).error() ==
        errc::invalid_argument);
    std::vector<orb_keypoint> bad(fl.kp.begin(), fl.kp.begin() + 3);
    bad[1].x = NAN;
    CHECK(m.match(rig, span<const orb_keypoint>(bad.data(), 3), fl.descs(), fl.keys(), fl.descs(),
                  lp, lp, out)
              .error() == errc::not_finite);
    CHECK(out[0].right == 1234);
    // Identical images: every match has (near) zero disparity, kept as "far" (0.01 px).
    auto n = m.match(rig, fl.keys(), fl.descs(), fl.keys(), fl.descs(), lp, lp, out);
    REQUIRE(n.has_value());
    CHECK(*n > fl.n / 2);
    for (std::size_t i = 0; i < fl.n; ++i)
      if (out[i].valid()) CHECK(out[i].disparity < 0.6f);
  }
}
