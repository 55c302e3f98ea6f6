// quadnav night: the night-frame quality report of the enhancement policies (ORB, 1000 features)
// on real images darkened by the night sensor model and on real night photos. Prints Markdown
// tables (the ones in bench/RESULTS.md). The evaluation itself is tests/image/night_eval.hpp,
// shared with the test that asserts the thresholds.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "../../tests/image/night_eval.hpp"
#include "cli.hpp"

namespace {

const char* const k_usage =
    "usage: quadnav night [--exposures E1,E2,...] [--opencv-doc DIR] [--data DIR] [--lowlight DIR]\n"
    "                     [--brief]\n\n"
    "Night-frame quality of every enhancement policy, measured with OpenCV ORB (1000 features):\n"
    "keypoint counts vs the clean frame, the share of keypoints within 3 px of a clean keypoint,\n"
    "and the share of correct graf1->graf3 matches (homography H1to3p, 3 px) vs the clean pair.\n"
    "Night frames come from the night sensor model (linear irradiance x exposure, shot + read\n"
    "noise, 8-bit quantisation) and from real LOL night photos.\n\n"
    "  --exposures L   comma-separated irradiance scales (default 0.03,0.06,0.1,0.15)\n"
    "  --opencv-doc D  opencv-doc examples/data folder (default /usr/share/doc/opencv-doc/examples/data)\n"
    "  --data D        the project's tests/data folder (default tests/data)\n"
    "  --lowlight D    folder of real night photos 1.png 22.png 780.png (default <data>/lowlight)\n"
    "  --seed S        first noise seed (default 1)\n"
    "  --brief         only the summary table\n";

std::vector<double> parse_list(const std::string& s, bool& ok) {
  std::vector<double> v;
  std::stringstream ss(s);
  std::string item;
  ok = true;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !(x > 0.0 && x <= 1.0)) ok = false;
    v.push_back(x);
  }
  ok = ok && !v.empty();
  return v;
}

int run_night(int argc, char** argv) {
  quadnav_cli::args a(argc, argv, {"exposures", "opencv-doc", "data", "lowlight", "seed"}, {"brief"});
  bool list_ok = true;
  const std::vector<double> exposures = parse_list(a.get("exposures", "0.03,0.06,0.1,0.15"), list_ok);
  if (a.ok() && !list_ok) a.fail("--exposures expects numbers in (0, 1] separated by commas");
  const long seed0 = a.get_int("seed", 1, 1, 1000000);
  if (a.ok() && !a.positional().empty()) a.fail("unexpected argument '" + a.positional()[0] + "'");
  if (int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  const std::string doc = a.get("opencv-doc", "/usr/share/doc/opencv-doc/examples/data");
  const std::string data = a.get("data", "tests/data");
  const std::string lowlight = a.get("lowlight", data + "/lowlight");

  auto policies = quadnav_eval::policies_side_by_side();
  const auto clean = quadnav_eval::load_clean_frames(doc, data);
  if (clean.empty()) {
    std::fprintf(stderr, "error: no clean frames found in '%s' or '%s/euroc'\n", doc.c_str(),
                 data.c_str());
    return 2;
  }
  std::vector<quadnav_eval::frame_result> frames;
  std::uint32_t seed = static_cast<std::uint32_t>(seed0);
  for (double e : exposures)
    for (const auto& c : clean)
      frames.push_back(quadnav_eval::evaluate_frame(c.name, c.gray, e, seed++, policies));

  std::vector<quadnav_eval::pair_result> pairs;
  const cv::Mat g1 = cv::imread(doc + "/graf1.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat g3 = cv::imread(doc + "/graf3.png", cv::IMREAD_GRAYSCALE);
  cv::Mat h;
  {
    cv::FileStorage fs(doc + "/H1to3p.xml", cv::FileStorage::READ);
    if (fs.isOpened()) fs["H13"] >> h;
  }
  const bool have_pair = !g1.empty() && !g3.empty() && h.rows == 3 && h.cols == 3;
  if (have_pair)
    for (double e : exposures) pairs.push_back(quadnav_eval::evaluate_pair(g1, g3, h, e, policies, 3, static_cast<std::uint32_t>(seed0)));

  std::vector<quadnav_eval::real_result> reals;
  for (const char* f : {"1.png", "22.png", "780.png"}) {
    const cv::Mat m = cv::imread(lowlight + "/" + f, cv::IMREAD_GRAYSCALE);
    if (!m.empty()) reals.push_back(quadnav_eval::evaluate_real(std::string("lowlight/") + f, m, policies));
  }

  const auto sum = quadnav_eval::summarise(policies, frames, pairs);
  int hard = 0;
  for (const auto& f : frames) hard += f.hard();
  std::printf("Night-frame quality, OpenCV %s ORB (1000 features), SIMD backend %s.\n",
              CV_VERSION, quadnav::simd::best_backend_name());
  std::printf("%zu darkened frames (%zu images x %zu exposures), %d hard (unenhanced ORB finds "
              "< 10 %% of the clean count); graf pair %s; %zu real night photos.\n\n",
              frames.size(), clean.size(), exposures.size(), hard,
              have_pair ? "at every exposure, mean of 3 noise seeds" : "not found", reals.size());
  std::printf("| policy | hard frames >= 80 %% count | min count ratio | median count ratio | "
              "median share within 3 px | graf share / clean: min (reachable exposures), mean | "
              "margin |\n|---|---|---|---|---|---|---|\n");
  std::size_t best = 0;
  for (std::size_t i = 0; i < sum.size(); ++i) {
    const auto& s = sum[i];
    std::printf("| %s | %d/%d | %.2f | %.2f | %.2f | %.2f, %.2f | %+.3f |\n", s.label.c_str(),
                s.hard_frames_count_ok, s.hard_frames, s.min_count_ratio, s.median_count_ratio,
                s.median_share_near, s.min_pair_vs_clean, s.mean_pair_vs_clean, s.margin());
    if (i >= 2 && s.margin() > sum[best].margin()) best = i;  // skip none and the default row
  }
  std::printf("\nmargin = min(min count ratio - 0.8, median share - 0.70, graf min - 0.9); "
              "best margin: %s (%+.3f); the default: %+.3f\n",
              sum[best].label.c_str(), sum[best].margin(), sum[1].margin());
  if (a.flag("brief")) return 0;

  if (have_pair) {
    std::printf("\ngraf1 -> graf3 share of correct matches (3 px) by exposure; clean pair:");
    for (const auto& p : pairs) std::printf(" %.3f", p.clean_share);
    std::printf("\n\n| policy |");
    for (const auto& p : pairs) std::printf(" exposure %.2f |", p.exposure);
    std::printf("\n|---|");
    for (std::size_t i = 0; i < pairs.size(); ++i) std::printf("---|");
    std::printf("\n");
    for (std::size_t i = 0; i < policies.size(); ++i) {
      std::printf("| %s |", policies[i].label.c_str());
      for (const auto& p : pairs) std::printf(" %.3f (%d matches) |", p.share[i], p.matches[i]);
      std::printf("\n");
    }
  }
  if (!reals.empty()) {
    std::printf("\nReal night photos (LOL, no clean counterpart shipped): keypoints, and share "
                "within 3 px of the keypoints of a denoised + equalised reference\n\n| policy |");
    for (const auto& r : reals)
      std::printf(" %s (mean %.1f, ref %d kp) |", r.name.c_str(), r.mean, r.reference_keypoints);
    std::printf("\n|---|");
    for (std::size_t i = 0; i < reals.size(); ++i) std::printf("---|");
    std::printf("\n");
    for (std::size_t i = 0; i < policies.size(); ++i) {
      std::printf("| %s |", policies[i].label.c_str());
      for (const auto& r : reals)
        std::printf(" %d kp, %.2f |", r.per_policy[i].keypoints, r.per_policy[i].share_near);
      std::printf("\n");
    }
  }
  std::printf("\nLUT error of the row-subsampled histogram (default policy, all darkened frames): "
              "largest LUT difference over the levels present / mean absolute pixel difference\n\n"
              "| row step | max level diff (worst frame) | mean pixel diff (mean over frames) |\n"
              "|---|---|---|\n");
  for (int step : {2, 4, 8}) {
    int worst = 0;
    double mean = 0.0;
    std::uint32_t sseed = static_cast<std::uint32_t>(seed0);
    int n = 0;
    for (double e : exposures)
      for (const auto& c : clean) {
        const auto err = quadnav_eval::lut_error_of_subsampling(
            quadnav_eval::darken(c.gray, e, sseed++), step);
        worst = std::max(worst, err.max_level_diff);
        mean += err.mean_pixel_diff;
        ++n;
      }
    std::printf("| %d | %d | %.3f |\n", step, worst, n ? mean / n : 0.0);
  }
  std::printf("\nPer frame (count ratio / share within 3 px) for: none, default, agcwd, iagcwd\n\n"
              "| frame | exposure | night mean | clean kp | none | default | agcwd | iagcwd |\n"
              "|---|---|---|---|---|---|---|---|\n");
  const std::size_t cols[] = {0, 1, policies.size() - 2, policies.size() - 1};
  for (const auto& f : frames) {
    std::printf("| %s | %.2f | %.1f | %d |", f.name.c_str(), f.exposure, f.night_mean,
                f.clean_keypoints);
    for (std::size_t c : cols)
      std::printf(" %.2f / %.2f |", f.per_policy[c].count_ratio, f.per_policy[c].share_near);
    std::printf("\n");
  }
  return 0;
}

}  // namespace

QUADNAV_COMMAND("night", "night-frame ORB quality report of the enhancement policies", run_night);
