// quadnav-test: imgcodecs
// quadnav-test: labels=slow
// With and without AGC on night frames: darkened graf1 -> graf3 (the night sensor model of
// image/sensor_model.hpp) and real low-light photos (LOL samples) matched against a warped copy.
// The matcher and the two precision figures are in night_matching.hpp (shared with
// `quadnav night`).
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
#include "../image/night_eval.hpp"
#include "night_matching.hpp"
#include "test_support.hpp"

using namespace quadnav;

using quadnav_eval::darken;

TEST_SUITE("features.night") {
  TEST_CASE("darkened graf1 -> graf3: AGC gives more correct matches") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("graf1.png"));
    const cv::Mat a = cv::imread(quadnav_test::opencv_doc_data("graf1.png"), cv::IMREAD_GRAYSCALE);
    const cv::Mat b = cv::imread(quadnav_test::opencv_doc_data("graf3.png"), cv::IMREAD_GRAYSCALE);
    cv::FileStorage fs(quadnav_test::opencv_doc_data("H1to3p.xml"), cv::FileStorage::READ);
    cv::Mat h;
    fs.getFirstTopLevelNode() >> h;
    int plain_total = 0, agc_total = 0, plain_matches = 0, agc_matches = 0;
    for (double exposure : {0.05, 0.1}) {
      const cv::Mat da = darken(a, exposure, 1), db = darken(b, exposure, 2);
      features::orb_extractor<> plain;
      features::orb_extractor<image::truncated_agc> agc;
      quadnav_eval::match_ranking rp, rq;
      REQUIRE(quadnav_eval::rank_matches(plain, da, db, h, rp).ok());
      REQUIRE(quadnav_eval::rank_matches(agc, da, db, h, rq).ok());
      const auto p = quadnav_eval::at_ratio(rp), q = quadnav_eval::at_ratio(rq);
      MESSAGE("exposure " << exposure << ": correct matches / precision without AGC " << p.correct
              << " / " << p.precision() << ", with truncated AGC " << q.correct << " / "
              << q.precision() << "; with AGC at the unenhanced correct count: "
              << quadnav_eval::precision_at_correct(rq, p.correct));
      plain_total += p.correct;
      agc_total += q.correct;
      plain_matches += p.matches;
      agc_matches += q.matches;
    }
    CHECK(agc_total > plain_total);
    // Precision at the ratio test, pooled over both exposures.
    CHECK(static_cast<double>(agc_total) / agc_matches >
          static_cast<double>(plain_total) / plain_matches);
  }

  TEST_CASE("real low-light photos against a warped copy: with and without AGC") {
    int plain_total = 0, agc_total = 0, plain_matches = 0, agc_matches = 0, agc_to_plain = 0;
    for (const char* name : {"1.png", "22.png", "780.png"}) {
      const cv::Mat im = cv::imread(quadnav_test::test_data(std::string("lowlight/") + name), cv::IMREAD_GRAYSCALE);
      REQUIRE(!im.empty());
      cv::Mat h;
      const cv::Mat warped = quadnav_eval::warped_copy(im, h);
      features::orb_extractor<> plain;
      features::orb_extractor<image::truncated_agc> agc;
      quadnav_eval::match_ranking rp, rq;
      REQUIRE(quadnav_eval::rank_matches(plain, im, warped, h, rp).ok());
      REQUIRE(quadnav_eval::rank_matches(agc, im, warped, h, rq).ok());
      const auto p = quadnav_eval::at_ratio(rp), q = quadnav_eval::at_ratio(rq);
      const int n = quadnav_eval::matches_for_correct(rq, p.correct);
      MESSAGE(std::string(name) << ": correct matches / precision without AGC " << p.correct << " / "
              << p.precision() << ", with truncated AGC " << q.correct << " / " << q.precision()
              << "; with AGC at the unenhanced correct count: "
              << quadnav_eval::precision_at_correct(rq, p.correct));
      REQUIRE(n > 0);  // AGC's ranking holds at least as many correct matches
      plain_total += p.correct;
      agc_total += q.correct;
      plain_matches += p.matches;
      agc_matches += q.matches;
      agc_to_plain += n;
    }
    CHECK(agc_total >= plain_total);
    // At the ratio test AGC's precision is 0.005-0.02 lower on these pairs (docs/features.md):
    // its extra candidates come from the dark, noisy parts of the frame. At equal recall (AGC's
    // best-ranked matches, as many correct ones as without AGC, pooled over the photos) it is
    // the higher.
    const double plain_precision = static_cast<double>(plain_total) / plain_matches;
    const double agc_equal_recall = static_cast<double>(plain_total) / agc_to_plain;
    MESSAGE("pooled: precision without AGC " << plain_precision << ", with AGC at the ratio test "
            << static_cast<double>(agc_total) / agc_matches << ", with AGC at equal recall "
            << agc_equal_recall);
    CHECK(agc_equal_recall > plain_precision);
  }
  // The single warp above is one sample of view change. The sweep (night_matching.hpp: 14
  // rotations x scales, fixed before it was first run) pools each photo's pairs under one ratio
  // threshold, and compares the two extractors at both operating points: AGC at the unenhanced
  // extractor's ratio-test recall, and the unenhanced extractor at AGC's. At the fixed ratio
  // AGC's precision is the lower on 22.png and 780.png; at equal recall it is the higher, in
  // both directions, on each photo.
  TEST_CASE("real low-light photos under 14 view changes: at equal recall AGC's precision is the higher") {
    quadnav_eval::match_ranking all_plain, all_agc;
    for (const char* name : {"1.png", "22.png", "780.png"}) {
      const cv::Mat im = cv::imread(quadnav_test::test_data(std::string("lowlight/") + name), cv::IMREAD_GRAYSCALE);
      REQUIRE(!im.empty());
      features::orb_extractor<> plain;
      features::orb_extractor<image::truncated_agc> agc;
      quadnav_eval::match_ranking photo_plain, photo_agc;
      for (const auto& v : quadnav_eval::view_sweep()) {
        cv::Mat h;
        const cv::Mat warped = quadnav_eval::warped_copy(im, h, v);
        quadnav_eval::match_ranking rp, rq;
        REQUIRE(quadnav_eval::rank_matches(plain, im, warped, h, rp).ok());
        REQUIRE(quadnav_eval::rank_matches(agc, im, warped, h, rq).ok());
        quadnav_eval::pool_into(photo_plain, rp);
        quadnav_eval::pool_into(photo_agc, rq);
      }
      const auto c = quadnav_eval::compare_at_recall(photo_plain, photo_agc);
      MESSAGE(std::string(name) << " under 14 view changes: without AGC " << c.without.correct << " / "
              << c.without.matches << ", " << c.without.precision() << "; with AGC "
              << c.with.correct << " / " << c.with.matches << ", " << c.with.precision()
              << "; AGC at the unenhanced recall " << c.with_at_without_recall
              << ", unenhanced at AGC's recall " << c.without_at_with_recall);
      CHECK(c.with.correct > c.without.correct);
      CHECK(c.with_at_without_recall > c.without.precision());
      // NaN: without AGC the ranking never holds as many correct matches as AGC's ratio test.
      CHECK(!(c.without_at_with_recall >= c.with.precision()));
      quadnav_eval::pool_into(all_plain, photo_plain);
      quadnav_eval::pool_into(all_agc, photo_agc);
    }
    const auto c = quadnav_eval::compare_at_recall(all_plain, all_agc);
    MESSAGE("pooled, 42 pairs: without AGC " << c.without.correct << " / " << c.without.matches
            << ", " << c.without.precision() << "; with AGC " << c.with.correct << " / "
            << c.with.matches << ", " << c.with.precision() << "; AGC at the unenhanced recall "
            << c.with_at_without_recall << ", unenhanced at AGC's recall " << c.without_at_with_recall);
    CHECK(c.with_at_without_recall > c.without.precision());
    CHECK(!(c.without_at_with_recall >= c.with.precision()));
  }
}
