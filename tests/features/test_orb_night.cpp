// quadnav-test: imgcodecs
// quadnav-test: labels=slow
// With and without AGC on night frames: darkened graf1 -> graf3 (the night sensor model of
// image/sensor_model.hpp) and real low-light photos (LOL samples) matched against a warped copy.
#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "quadnav/features/opencv.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/image/sensor_model.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {

cv::Point2d project(const cv::Mat& h, cv::Point2f pf) {
  const double x = static_cast<double>(pf.x), y = static_cast<double>(pf.y);
  const double u = h.at<double>(0, 0) * x + h.at<double>(0, 1) * y + h.at<double>(0, 2);
  const double v = h.at<double>(1, 0) * x + h.at<double>(1, 1) * y + h.at<double>(1, 2);
  const double w = h.at<double>(2, 0) * x + h.at<double>(2, 1) * y + h.at<double>(2, 2);
  return {u / w, v / w};
}

// Ratio-test (0.8) matches and the share within 5 px of the homography.
template <class Extractor>
std::pair<int, double> precision(Extractor& orb, const cv::Mat& a, const cv::Mat& b, const cv::Mat& h) {
  std::vector<cv::KeyPoint> k1, k2;
  cv::Mat d1, d2;
  std::vector<features::orb_keypoint> kb;
  std::vector<features::orb_descriptor> db;
  REQUIRE(features::extract_cv(orb, a, cv::Mat(), k1, d1, kb, db).ok());
  REQUIRE(features::extract_cv(orb, b, cv::Mat(), k2, d2, kb, db).ok());
  if (d1.empty() || d2.empty()) return {0, 0.0};
  cv::BFMatcher bf(cv::NORM_HAMMING);
  std::vector<std::vector<cv::DMatch>> knn;
  bf.knnMatch(d1, d2, knn, 2);
  int good = 0, correct = 0;
  for (const auto& m : knn) {
    if (m.size() < 2 || m[0].distance >= 0.8f * m[1].distance) continue;
    ++good;
    const cv::Point2d p = project(h, k1[static_cast<std::size_t>(m[0].queryIdx)].pt);
    const cv::Point2f q = k2[static_cast<std::size_t>(m[0].trainIdx)].pt;
    correct += std::hypot(p.x - static_cast<double>(q.x), p.y - static_cast<double>(q.y)) <= 5.0 ? 1 : 0;
  }
  return {correct, good ? static_cast<double>(correct) / good : 0.0};
}

cv::Mat darken(const cv::Mat& clean, double exposure, std::uint32_t seed) {
  image::night_sensor_params p;
  p.exposure = exposure;
  p.seed = seed;
  image::night_sensor sensor(p);
  cv::Mat out(clean.size(), CV_8UC1);
  const const_gray8_view in(clean.data, clean.cols, clean.rows, static_cast<std::ptrdiff_t>(clean.step));
  const gray8_view o(out.data, out.cols, out.rows, static_cast<std::ptrdiff_t>(out.step));
  REQUIRE(sensor.render(in, o).ok());
  return out;
}

}  // namespace

TEST_SUITE("features.night") {
  TEST_CASE("darkened graf1 -> graf3: AGC gives more correct matches") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("graf1.png"));
    const cv::Mat a = cv::imread(quadnav_test::opencv_doc_data("graf1.png"), cv::IMREAD_GRAYSCALE);
    const cv::Mat b = cv::imread(quadnav_test::opencv_doc_data("graf3.png"), cv::IMREAD_GRAYSCALE);
    cv::FileStorage fs(quadnav_test::opencv_doc_data("H1to3p.xml"), cv::FileStorage::READ);
    cv::Mat h;
    fs.getFirstTopLevelNode() >> h;
    int plain_total = 0, agc_total = 0;
    for (double exposure : {0.05, 0.1}) {
      const cv::Mat da = darken(a, exposure, 1), db = darken(b, exposure, 2);
      features::orb_extractor<> plain;
      features::orb_extractor<image::truncated_agc> agc;
      const auto p = precision(plain, da, db, h);
      const auto q = precision(agc, da, db, h);
      MESSAGE("exposure " << exposure << ": correct matches / precision without AGC " << p.first
              << " / " << p.second << ", with truncated AGC " << q.first << " / " << q.second);
      plain_total += p.first;
      agc_total += q.first;
    }
    CHECK(agc_total > plain_total);
  }

  TEST_CASE("real low-light photos against a warped copy: with and without AGC") {
    int plain_total = 0, agc_total = 0;
    for (const char* name : {"1.png", "22.png", "780.png"}) {
      const cv::Mat im = cv::imread(quadnav_test::test_data(std::string("lowlight/") + name), cv::IMREAD_GRAYSCALE);
      REQUIRE(!im.empty());
      // A known homography: 10 degrees of rotation and 0.9 scale about the centre.
      const cv::Mat r = cv::getRotationMatrix2D(cv::Point2f(static_cast<float>(im.cols) / 2, static_cast<float>(im.rows) / 2), 10.0, 0.9);
      cv::Mat h = cv::Mat::eye(3, 3, CV_64F);
      r.copyTo(h.rowRange(0, 2));
      cv::Mat warped;
      cv::warpPerspective(im, warped, h, im.size());
      features::orb_extractor<> plain;
      features::orb_extractor<image::truncated_agc> agc;
      const auto p = precision(plain, im, warped, h);
      const auto q = precision(agc, im, warped, h);
      MESSAGE(std::string(name) << ": correct matches / precision without AGC " << p.first << " / " << p.second
              << ", with truncated AGC " << q.first << " / " << q.second);
      plain_total += p.first;
      agc_total += q.first;
    }
    CHECK(agc_total >= plain_total);
  }
}
