// quadnav-test: imgcodecs, labels=slow
// Stereo matching on real EuRoC pairs rectified by quadnav, against an independent 2-D SSD
// refinement; no allocation per frame. Marked slow: a minute under qemu (well under a second
// natively).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/euroc_folder.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/features/orb.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/image/remap.hpp"
#include "quadnav/vo/stereo_match.hpp"
#include "test_support.hpp"

using namespace quadnav;
using quadnav::features::orb_descriptor;
using quadnav::features::orb_keypoint;

namespace {

std::string euroc_mini() { return quadnav_test::test_data("euroc/V1_01_easy_mini/mav0"); }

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

// Independent sub-pixel disparity at level 0: 9x9 SSD along the row, parabola through the best.
bool ssd_disparity(const cv::Mat& L, const cv::Mat& R, double ul, double vl, double ur, double& d) {
  const int h = 4, s = 3;
  const int ax = static_cast<int>(std::lround(ul)), ay = static_cast<int>(std::lround(vl));
  const int bx = static_cast<int>(std::lround(ur));
  if (ax < h || ay < h || ax + h >= L.cols || ay + h >= L.rows) return false;
  if (bx - h - s < 0 || bx + h + s >= R.cols) return false;
  double ssd[2 * s + 1];
  for (int o = -s; o <= s; ++o) {
    double acc = 0;
    for (int y = -h; y <= h; ++y)
      for (int x = -h; x <= h; ++x) {
        const double e = static_cast<double>(L.at<std::uint8_t>(ay + y, ax + x)) -
                         static_cast<double>(R.at<std::uint8_t>(ay + y, bx + o + x));
        acc += e * e;
      }
    ssd[o + s] = acc;
  }
  int b = 0;
  for (int i = 1; i < 2 * s + 1; ++i)
    if (ssd[i] < ssd[b]) b = i;
  if (b == 0 || b == 2 * s) return false;
  const double den = ssd[b - 1] - 2 * ssd[b] + ssd[b + 1];
  if (!(den > 0)) return false;
  const double xr = bx + (b - s) + 0.5 * (ssd[b - 1] - ssd[b + 1]) / den;
  d = ax - xr;
  return true;
}

}  // namespace

TEST_SUITE("vo/stereo_match_euroc") {
  TEST_CASE("real EuRoC pairs rectified by quadnav: matches agree with an independent 2-D SSD") {
    auto calib = camera::read_euroc_stereo(euroc_mini());
    REQUIRE(calib.has_value());
    auto rect = camera::stereo_rectify(*calib);
    REQUIRE(rect.has_value());
    auto t0 = camera::make_rectify_table(*rect, calib->cam0, 0);
    auto t1 = camera::make_rectify_table(*rect, calib->cam1, 1);
    REQUIRE(t0.has_value());
    REQUIRE(t1.has_value());
    auto pairs = camera::list_euroc_stereo_pairs(euroc_mini());
    REQUIRE(pairs.has_value());
    const vo::stereo_rig rig{static_cast<float>(rect->f), static_cast<float>(rect->cx),
                             static_cast<float>(rect->cy), static_cast<float>(rect->baseline)};
    frame_features fl(1000), fr(1000);
    vo::stereo_matcher matcher(fl.kp.size());
    std::vector<vo::stereo_match> out(fl.kp.size());
    cv::Mat rl(rect->height, rect->width, CV_8UC1), rr(rect->height, rect->width, CV_8UC1);
    std::vector<double> diff, diff0, depth;
    std::size_t matched = 0, total = 0;
    long long allocs_in_match = 0;
    for (std::size_t k = 0; k < pairs->size(); k += 4) {
      const cv::Mat l = cv::imread((*pairs)[k].left, cv::IMREAD_GRAYSCALE);
      const cv::Mat r = cv::imread((*pairs)[k].right, cv::IMREAD_GRAYSCALE);
      REQUIRE(image::remap(*t0, quadnav::view_of(l), quadnav::view_of(rl)).ok());
      REQUIRE(image::remap(*t1, quadnav::view_of(r), quadnav::view_of(rr)).ok());
      fl.extract(rl);
      fr.extract(rr);
      quadnav_test::alloc_counter allocs;
      auto n = matcher.match(rig, fl.keys(), fl.descs(), fr.keys(), fr.descs(),
                             vo::pyramid_ref::of(fl.orb), vo::pyramid_ref::of(fr.orb), out);
      allocs_in_match += allocs.count();
      REQUIRE(n.has_value());
      matched += *n;
      total += fl.n;
      for (std::size_t i = 0; i < fl.n; ++i) {
        if (!out[i].valid()) continue;
        depth.push_back(static_cast<double>(out[i].depth));
        double d = 0;
        if (ssd_disparity(rl, rr, static_cast<double>(fl.kp[i].x), static_cast<double>(fl.kp[i].y),
                          static_cast<double>(out[i].u_right), d)) {
          diff.push_back(std::abs(d - static_cast<double>(out[i].disparity)));
          if (fl.kp[i].octave == 0) diff0.push_back(diff.back());
        }
      }
    }
    const double med_diff = median(diff), med_diff0 = median(diff0), med_depth = median(depth);
    std::size_t close = 0;
    for (double x : diff) close += x < 0.5 ? 1 : 0;
    MESSAGE("EuRoC V1_01 mini, 5 rectified pairs: "
            << matched << " of " << total
            << " left keypoints matched; median |disparity - independent SSD disparity| "
            << med_diff << " px ("
            << 100.0 * static_cast<double>(close) / static_cast<double>(diff.size())
            << "% within 0.5 px), on octave 0 alone " << med_diff0 << " px over " << diff0.size()
            << "; median depth " << med_depth << " m");
    CHECK(allocs_in_match == 0);
    CHECK(static_cast<double>(matched) > 0.3 * static_cast<double>(total));
    // Both estimators carry noise on real pairs (they differ in window, score and pyramid level);
    // on the shifted photo above, where the truth is known, the matcher's median error is 0.05 px.
    CHECK(med_diff < 0.3);
    CHECK(med_diff0 < 0.25);
    CHECK(static_cast<double>(close) > 0.65 * static_cast<double>(diff.size()));
    CHECK(med_depth > 1.0);  // the Vicon room: walls and floor a few metres away
    CHECK(med_depth < 8.0);
  }
}
