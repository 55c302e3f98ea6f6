// quadnav-test: imgcodecs, labels=slow
// Rectification on the real EuRoC stereo pairs: quadnav's tables and remap, then OpenCV ORB +
// BFMatcher (cross-check) between the rectified left and right images; matched features must
// lie on the same row (median |row offset| < 0.5 px, each match refined to sub-pixel rows).
// Marked slow: it takes minutes under qemu (a couple of seconds natively).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/euroc_folder.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/image/remap.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::camera;

namespace {

std::string euroc_mini() { return quadnav_test::test_data("euroc/V1_01_easy_mini/mav0"); }

struct row_stats {
  double median_abs_dy = 1e9;
  std::size_t matches = 0;
};

// ORB + brute-force Hamming with cross check; matches with distance <= 40 and |dy| < 30 px
// (a loose gate against gross mismatches) are refined to sub-pixel rows.
row_stats match_rows(const std::vector<std::pair<cv::Mat, cv::Mat>>& pairs, bool rectified) {
  cv::Ptr<cv::ORB> orb = cv::ORB::create(1000);
  cv::BFMatcher bf(cv::NORM_HAMMING, true);
  std::vector<double> dy;
  for (const auto& [l, r] : pairs) {
    std::vector<cv::KeyPoint> kl, kr;
    cv::Mat dl, dr;
    orb->detectAndCompute(l, cv::noArray(), kl, dl);
    orb->detectAndCompute(r, cv::noArray(), kr, dr);
    if (dl.empty() || dr.empty()) continue;
    std::vector<cv::DMatch> m;
    bf.match(dl, dr, m);
    for (const auto& x : m) {
      const cv::Point2f a = kl[static_cast<std::size_t>(x.queryIdx)].pt;
      const cv::Point2f b = kr[static_cast<std::size_t>(x.trainIdx)].pt;
      const double disp = static_cast<double>(a.x - b.x);
      if (x.distance > 40.0f || std::abs(static_cast<double>(a.y - b.y)) > 30.0) continue;
      if (rectified && (disp < -1.0 || disp > 150.0)) continue;
      if (const auto off = quadnav::camera::refined_row_offset(
              view_of(l), view_of(r), static_cast<double>(a.x), static_cast<double>(a.y),
              static_cast<double>(b.x), static_cast<double>(b.y)))
        dy.push_back(std::abs(*off));
    }
  }
  row_stats st;
  st.matches = dy.size();
  if (!dy.empty()) {
    std::nth_element(dy.begin(), dy.begin() + static_cast<std::ptrdiff_t>(dy.size() / 2), dy.end());
    st.median_abs_dy = dy[dy.size() / 2];
  }
  return st;
}

cv::Mat remap_image(const image::remap_table& t, const cv::Mat& src) {
  cv::Mat out(t.dst_height(), t.dst_width(), CV_8UC1);
  REQUIRE(image::remap(t, view_of(src), view_of(out)).ok());
  return out;
}

void check_real_pairs(const std::string& mav0, std::size_t step, const char* label) {
  auto calib = read_euroc_stereo(mav0);
  REQUIRE(calib.has_value());
  auto rect = stereo_rectify(*calib);
  REQUIRE(rect.has_value());
  auto t0 = make_rectify_table(*rect, calib->cam0, 0);
  auto t1 = make_rectify_table(*rect, calib->cam1, 1);
  REQUIRE(t0.has_value());
  REQUIRE(t1.has_value());
  auto list = list_euroc_stereo_pairs(mav0);
  REQUIRE(list.has_value());
  std::vector<std::pair<cv::Mat, cv::Mat>> raw, rectified;
  for (std::size_t i = 0; i < list->size(); i += step) {
    const auto& p = (*list)[i];
    cv::Mat l = cv::imread(p.left, cv::IMREAD_GRAYSCALE),
            r = cv::imread(p.right, cv::IMREAD_GRAYSCALE);
    REQUIRE(!l.empty());
    REQUIRE(!r.empty());
    raw.emplace_back(l, r);
    rectified.emplace_back(remap_image(*t0, l), remap_image(*t1, r));
  }
  const row_stats before = match_rows(raw, false);
  const row_stats after = match_rows(rectified, true);
  MESSAGE(std::string(label) << ": " << raw.size()
                             << " pairs; median |row offset| of ORB matches: raw "
                             << before.median_abs_dy << " px (" << before.matches
                             << " matches), rectified " << after.median_abs_dy << " px ("
                             << after.matches << " matches)");
  CHECK(after.matches >= 100 * raw.size());
  CHECK(after.median_abs_dy < 0.5);
  CHECK(after.median_abs_dy < before.median_abs_dy);
}

}  // namespace

TEST_SUITE("camera/rectify_euroc") {
  TEST_CASE("real EuRoC stereo (shipped V1_01 mini): matched rows agree after rectification") {
    check_real_pairs(euroc_mini(), 1, "V1_01_easy_mini");
  }

  TEST_CASE("real EuRoC stereo (shared V1_01 micro, every 8th pair)") {
    const std::string mav0 = quadnav_test::shared_data("euroc/V1_01_easy_micro/mav0");
    QUADNAV_REQUIRE_DATA(mav0 + "/cam0/sensor.yaml");
    check_real_pairs(mav0, 8, "V1_01_easy_micro");
  }
}
