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

// Sub-pixel row offset of a match: the 9x9 patch around the (rounded) left point is compared by
// SSD with right patches at integer shifts within +-2 px of the (rounded) right point; a
// parabola through the best score and its vertical neighbours gives the sub-pixel row.
// ORB's level-0 keypoints sit on integer pixels, so the raw keypoint rows alone could not show
// an offset below 1 px. Returns false near borders or when the minimum is on the window's edge.
bool refined_row_offset(const cv::Mat& L, const cv::Mat& R, cv::Point2f a, cv::Point2f b,
                        double& dy) {
  const int h = 4, s = 2;
  const int ax = static_cast<int>(std::lround(a.x)), ay = static_cast<int>(std::lround(a.y));
  const int bx = static_cast<int>(std::lround(b.x)), by = static_cast<int>(std::lround(b.y));
  if (ax < h || ay < h || ax + h >= L.cols || ay + h >= L.rows) return false;
  if (bx < h + s || by < h + s + 1 || bx + h + s >= R.cols || by + h + s + 1 >= R.rows) return false;
  double ssd[2 * s + 3][2 * s + 1];
  for (int oy = -s - 1; oy <= s + 1; ++oy) {
    for (int ox = -s; ox <= s; ++ox) {
      double acc = 0.0;
      for (int y = -h; y <= h; ++y)
        for (int x = -h; x <= h; ++x) {
          const double d = static_cast<double>(L.at<std::uint8_t>(ay + y, ax + x)) -
                           static_cast<double>(R.at<std::uint8_t>(by + oy + y, bx + ox + x));
          acc += d * d;
        }
      ssd[oy + s + 1][ox + s] = acc;
    }
  }
  int best_y = 0, best_x = 0;
  for (int oy = -s; oy <= s; ++oy)
    for (int ox = -s; ox <= s; ++ox)
      if (ssd[oy + s + 1][ox + s] < ssd[best_y + s + 1][best_x + s]) best_y = oy, best_x = ox;
  if (std::abs(best_y) == s || std::abs(best_x) == s) return false;
  const double m = ssd[best_y + s][best_x + s], c = ssd[best_y + s + 1][best_x + s],
               p = ssd[best_y + s + 2][best_x + s];
  const double den = m - 2 * c + p;
  if (!(den > 0)) return false;
  const double sub = best_y + 0.5 * (m - p) / den;
  dy = static_cast<double>(ay) - (static_cast<double>(by) + sub);
  return true;
}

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
      double d = 0.0;
      if (refined_row_offset(l, r, a, b, d)) dy.push_back(std::abs(d));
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
  const const_gray8_view in(src.ptr<std::uint8_t>(), src.cols, src.rows,
                            static_cast<std::ptrdiff_t>(src.step));
  const gray8_view o(out.ptr<std::uint8_t>(), out.cols, out.rows,
                     static_cast<std::ptrdiff_t>(out.step));
  REQUIRE(image::remap(t, in, o).ok());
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
    cv::Mat l = cv::imread(p.left, cv::IMREAD_GRAYSCALE), r = cv::imread(p.right, cv::IMREAD_GRAYSCALE);
    REQUIRE(!l.empty());
    REQUIRE(!r.empty());
    raw.emplace_back(l, r);
    rectified.emplace_back(remap_image(*t0, l), remap_image(*t1, r));
  }
  const row_stats before = match_rows(raw, false);
  const row_stats after = match_rows(rectified, true);
  MESSAGE(std::string(label) << ": " << raw.size() << " pairs; median |row offset| of ORB matches: raw "
                << before.median_abs_dy << " px (" << before.matches << " matches), rectified "
                << after.median_abs_dy << " px (" << after.matches << " matches)");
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
