// quadnav-test: imgcodecs
// quadnav-test: labels=slow
// With and without AGC on night frames: darkened graf1 -> graf3 (the night sensor model of
// image/sensor_model.hpp) and real low-light photos (LOL samples) matched against a warped copy.
// The matcher and the two precision figures are in night_matching.hpp (shared with
// `quadnav night`).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <sstream>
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

namespace {

std::string describe(const quadnav_eval::recall_comparison& c) {
  std::ostringstream o;
  o << "without AGC " << c.without.correct << " / " << c.without.matches << ", "
    << c.without.precision() << "; with truncated AGC " << c.with.correct << " / " << c.with.matches
    << ", " << c.with.precision() << "; AGC at the unenhanced recall " << c.with_at_without_recall
    << ", unenhanced at AGC's recall " << c.without_at_with_recall;
  return o.str();
}

// Both directions of equal recall: AGC at the unenhanced extractor's ratio-test recall is the
// more precise, and the unenhanced extractor at AGC's is the less precise or never gets there
// (NaN: its ranking never holds as many correct matches).
void check_agc_better_at_equal_recall(const quadnav_eval::recall_comparison& c) {
  CHECK(c.with_at_without_recall > c.without.precision());
  CHECK(!(c.without_at_with_recall >= c.with.precision()));
}

}  // namespace

TEST_SUITE("features.night") {
  // Five noise seeds per exposure, pooled under one ratio threshold. AGC gives more correct
  // matches, and at equal recall (each extractor at the other's ratio-test recall) the better
  // precision, at every exposure. At the fixed ratio 0.8 its precision is the higher at 0.05,
  // 0.15 and 0.2, not at 0.1 (0.765 against 0.774; docs/features.md); pooled over the four
  // exposures it is the higher.
  TEST_CASE(
      "darkened graf1 -> graf3: AGC gives more correct matches and, at equal recall, the better "
      "precision") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("graf1.png"));
    const cv::Mat a = cv::imread(quadnav_test::opencv_doc_data("graf1.png"), cv::IMREAD_GRAYSCALE);
    const cv::Mat b = cv::imread(quadnav_test::opencv_doc_data("graf3.png"), cv::IMREAD_GRAYSCALE);
    cv::FileStorage fs(quadnav_test::opencv_doc_data("H1to3p.xml"), cv::FileStorage::READ);
    cv::Mat h;
    fs.getFirstTopLevelNode() >> h;
    features::orb_extractor<> plain;
    features::orb_extractor<image::truncated_agc> agc;
    quadnav_eval::match_count fixed_plain, fixed_agc;  // at the ratio test, over all exposures
    for (double exposure : {0.05, 0.1, 0.15, 0.2}) {
      quadnav_eval::match_ranking all_plain, all_agc;
      for (std::uint32_t seed = 1; seed <= 5; ++seed) {
        const cv::Mat da = darken(a, exposure, 2 * seed - 1), db = darken(b, exposure, 2 * seed);
        REQUIRE(quadnav_eval::rank_and_pool(plain, agc, da, db, h, all_plain, all_agc).ok());
      }
      const auto c = quadnav_eval::compare_at_recall(all_plain, all_agc);
      MESSAGE("exposure " << exposure << ", 5 seeds: " << describe(c));
      CHECK(c.with.correct > c.without.correct);
      check_agc_better_at_equal_recall(c);
      fixed_plain.matches += c.without.matches;
      fixed_plain.correct += c.without.correct;
      fixed_agc.matches += c.with.matches;
      fixed_agc.correct += c.with.correct;
    }
    MESSAGE("at the ratio test, pooled over the exposures: without AGC "
            << fixed_plain.correct << " / " << fixed_plain.matches << ", "
            << fixed_plain.precision() << "; with AGC " << fixed_agc.correct << " / "
            << fixed_agc.matches << ", " << fixed_agc.precision());
    CHECK(fixed_agc.precision() > fixed_plain.precision());
  }

  TEST_CASE("real low-light photos against a warped copy: with and without AGC") {
    features::orb_extractor<> plain;
    features::orb_extractor<image::truncated_agc> agc;
    quadnav_eval::match_ranking all_plain, all_agc;
    for (const char* name : {"1.png", "22.png", "780.png"}) {
      const cv::Mat im = cv::imread(quadnav_test::test_data(std::string("lowlight/") + name),
                                    cv::IMREAD_GRAYSCALE);
      REQUIRE(!im.empty());
      cv::Mat h;
      const cv::Mat warped = quadnav_eval::warped_copy(im, h);
      quadnav_eval::match_ranking rp, rq;
      REQUIRE(quadnav_eval::rank_matches(plain, im, warped, h, rp).ok());
      REQUIRE(quadnav_eval::rank_matches(agc, im, warped, h, rq).ok());
      const auto c = quadnav_eval::compare_at_recall(rp, rq);
      MESSAGE(std::string(name) << ": " << describe(c));
      CHECK(c.with.correct > c.without.correct);
      quadnav_eval::pool_into(all_plain, rp);
      quadnav_eval::pool_into(all_agc, rq);
    }
    // At the ratio test AGC's precision is 0.005-0.02 lower on these pairs (docs/features.md):
    // its extra candidates reach further down its ranking. At equal recall, pooled over the
    // photos under one ratio threshold, it is the higher in both directions (on 780.png alone
    // it is not: one warp is one sample; the sweep below has 14 per photo).
    const auto c = quadnav_eval::compare_at_recall(all_plain, all_agc);
    MESSAGE("pooled: " << describe(c));
    check_agc_better_at_equal_recall(c);
  }

  // The single warp above is one sample of view change. The sweep (night_matching.hpp: 14
  // rotations x scales, fixed before it was first run) pools each photo's pairs under one ratio
  // threshold, and compares the two extractors at both operating points: AGC at the unenhanced
  // extractor's ratio-test recall, and the unenhanced extractor at AGC's. At the fixed ratio
  // AGC's precision is the lower on 22.png and 780.png; at equal recall it is the higher, in
  // both directions, on each photo.
  TEST_CASE(
      "real low-light photos under 14 view changes: at equal recall AGC's precision is the "
      "higher") {
    quadnav_eval::match_ranking all_plain, all_agc;
    for (const char* name : {"1.png", "22.png", "780.png"}) {
      const cv::Mat im = cv::imread(quadnav_test::test_data(std::string("lowlight/") + name),
                                    cv::IMREAD_GRAYSCALE);
      REQUIRE(!im.empty());
      features::orb_extractor<> plain;
      features::orb_extractor<image::truncated_agc> agc;
      quadnav_eval::match_ranking photo_plain, photo_agc;
      for (const auto& v : quadnav_eval::view_sweep()) {
        cv::Mat h;
        const cv::Mat warped = quadnav_eval::warped_copy(im, h, v);
        REQUIRE(
            quadnav_eval::rank_and_pool(plain, agc, im, warped, h, photo_plain, photo_agc).ok());
      }
      const auto c = quadnav_eval::compare_at_recall(photo_plain, photo_agc);
      MESSAGE(std::string(name) << " under 14 view changes: " << describe(c));
      CHECK(c.with.correct > c.without.correct);
      check_agc_better_at_equal_recall(c);
      quadnav_eval::pool_into(all_plain, photo_plain);
      quadnav_eval::pool_into(all_agc, photo_agc);
    }
    const auto c = quadnav_eval::compare_at_recall(all_plain, all_agc);
    MESSAGE("pooled, 42 pairs: " << describe(c));
    check_agc_better_at_equal_recall(c);
  }
}
