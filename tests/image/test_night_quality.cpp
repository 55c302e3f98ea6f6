// quadnav-test: imgcodecs
// quadnav-test: labels=slow
// The night-frame quality thresholds for the default policy (truncated_agc with its default
// parameters), measured with OpenCV ORB (1000 features):
// - on every darkened frame where ORB finds < 10 % of the clean frame's keypoints, the enhanced
//   frame gives >= 80 % of the clean count, and in the median such frame >= 70 % of them lie
//   within 3 px of a clean keypoint;
// - on the darkened graf1 -> graf3 pair the share of correct matches is >= 0.9x the clean pair's;
// - on the real LOL night photos, where ORB finds < 10 % of a denoised reference's keypoints,
//   the enhanced photo gives >= 80 % of that count.
// Shipped EuRoC frames always run; the opencv-doc images run when installed (skipped otherwise).
#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "night_eval.hpp"
#include "test_support.hpp"

namespace {
std::vector<quadnav_eval::policy_spec> policies() {
  std::vector<quadnav_eval::policy_spec> p;
  p.push_back(quadnav_eval::make_policy("none", quadnav::image::no_enhancement{}));
  p.push_back(quadnav_eval::make_policy("default", quadnav::image::truncated_agc{}));
  return p;
}
const double k_exposures[] = {0.03, 0.06, 0.1, 0.15};
}  // namespace

TEST_SUITE("image/night_quality") {
  TEST_CASE("darkened real frames: counts and structure after the default enhancement") {
    auto pol = policies();
    const auto clean = quadnav_eval::load_clean_frames(quadnav_test::opencv_doc_data(""),
                                                       std::string(QUADNAV_TEST_DATA_DIR));
    REQUIRE(clean.size() >= 5);  // the shipped EuRoC frames at least
    if (!quadnav_test::file_exists(quadnav_test::opencv_doc_data("graf1.png")))
      MESSAGE("opencv-doc images not found: EuRoC frames only");
    std::vector<double> shares;
    std::uint32_t seed = 1;
    int hard = 0;
    for (double e : k_exposures) {
      for (const auto& c : clean) {
        const auto fr = quadnav_eval::evaluate_frame(c.name, c.gray, e, seed++, pol);
        if (!fr.hard()) continue;
        ++hard;
        INFO(c.name << " exposure " << e << ": unenhanced " << fr.per_policy[0].count_ratio
                    << ", enhanced " << fr.per_policy[1].count_ratio << " of "
                    << fr.clean_keypoints);
        CHECK(fr.per_policy[1].count_ratio >= 0.8);
        shares.push_back(fr.per_policy[1].share_near);
      }
    }
    REQUIRE(hard > 0);
    const double med = quadnav_eval::median(shares);
    MESSAGE(hard << " hard frames; median share within 3 px of a clean keypoint " << med);
    CHECK(med >= 0.70);
  }

  TEST_CASE("darkened graf1 -> graf3: correct-match share >= 0.9x the clean pair") {
    const std::string g1p = quadnav_test::opencv_doc_data("graf1.png");
    const std::string hp = quadnav_test::opencv_doc_data("H1to3p.xml");
    QUADNAV_REQUIRE_DATA(g1p);
    QUADNAV_REQUIRE_DATA(hp);
    const cv::Mat g1 = cv::imread(g1p, cv::IMREAD_GRAYSCALE);
    const cv::Mat g3 = cv::imread(quadnav_test::opencv_doc_data("graf3.png"), cv::IMREAD_GRAYSCALE);
    cv::Mat h;
    cv::FileStorage fs(hp, cv::FileStorage::READ);
    fs["H13"] >> h;
    REQUIRE(h.rows == 3);
    auto pol = policies();
    // 0.03 (mean ~1.7 DN) is reported in bench/RESULTS.md: no policy reaches 0.9x there.
    for (double e : {0.06, 0.1, 0.15}) {
      const auto pr = quadnav_eval::evaluate_pair(g1, g3, h, e, pol);
      INFO("exposure " << e << ": clean " << pr.clean_share << ", none " << pr.share[0]
                       << ", default " << pr.share[1]);
      CHECK(pr.share[1] >= 0.9 * pr.clean_share);
      CHECK(pr.matches[1] > pr.matches[0]);  // many more matches, at no loss of precision
    }
  }

  TEST_CASE("real night photos: counts against a denoised reference") {
    auto pol = policies();
    int hard = 0;
    for (const char* f : {"lowlight/1.png", "lowlight/22.png", "lowlight/780.png"}) {
      const cv::Mat m = cv::imread(quadnav_test::test_data(f), cv::IMREAD_GRAYSCALE);
      REQUIRE(!m.empty());
      const auto rr = quadnav_eval::evaluate_real(f, m, pol);
      INFO(f << ": reference " << rr.reference_keypoints << ", unenhanced "
             << rr.per_policy[0].keypoints << ", enhanced " << rr.per_policy[1].keypoints);
      CHECK(rr.per_policy[1].keypoints >= rr.per_policy[0].keypoints);
      if (rr.per_policy[0].count_ratio < 0.10) {
        ++hard;
        CHECK(rr.per_policy[1].count_ratio >= 0.8);
      }
    }
    CHECK(hard >= 1);
  }
}
