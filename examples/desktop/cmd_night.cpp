// quadnav night: the night-frame quality report of the enhancement policies (ORB, 1000 features)
// on real images darkened by the night sensor model and on real night photos. Prints Markdown
// tables (the ones in bench/RESULTS.md). The evaluation itself is tests/image/night_eval.hpp
// (OpenCV ORB) and tests/features/night_matching.hpp (quadnav's extractor), shared with the
// tests that assert the quality thresholds.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "../../tests/features/night_matching.hpp"
#include "../../tests/image/night_eval.hpp"
#include "cli.hpp"
#include "quadnav/features/orb.hpp"

namespace {

const char* const k_usage =
    "usage: quadnav night [NIGHT_PHOTO ...] [--lowlight DIR] [--exposures E1,E2,...]\n"
    "                     [--opencv-doc DIR] [--data DIR] [--seed S] [--brief]\n\n"
    "Night-frame quality of every enhancement policy, measured with OpenCV ORB (1000 features):\n"
    "keypoint counts vs the clean frame, the share of keypoints within 3 px of a clean keypoint,\n"
    "and the share of correct graf1->graf3 matches (homography H1to3p, 3 px) vs the clean pair.\n"
    "Night frames come from the night sensor model (linear irradiance x exposure, shot + read\n"
    "noise, 8-bit quantisation) and from real night photos.\n\n"
    "Then quadnav's own ORB extractor (1000 features) with and without the default AGC: the\n"
    "darkened graf pair at each exposure (5 noise seeds, pooled), each real night photo against\n"
    "a copy warped by a known homography (10 degrees, scale 0.9), and each photo under 14 view\n"
    "changes (rotations up to 45 degrees, scales down to 0.75, pooled). Ratio-test (0.8)\n"
    "matches, correct ones (5 px) and the precision, and each extractor's precision at the\n"
    "other's ratio-test recall (its matches ranked by ratio, cut where they hold as many correct\n"
    "ones).\n\n"
    "  NIGHT_PHOTO     real night photos (any format imgcodecs reads); with none given, every\n"
    "                  .png/.jpg/.jpeg/.pgm/.bmp/.tif file of --lowlight\n"
    "  --lowlight D    folder of real night photos (default <data>/lowlight: three LOL photos)\n"
    "  --exposures L   comma-separated irradiance scales (default 0.03,0.06,0.1,0.15)\n"
    "  --opencv-doc D  opencv-doc examples/data folder (default "
    "/usr/share/doc/opencv-doc/examples/data)\n"
    "  --data D        the project's tests/data folder (default tests/data)\n"
    "  --seed S        first noise seed (default 1)\n"
    "  --brief         only the summary tables\n";

/// The image files of `dir`, sorted by name (empty when it is not a folder).
std::vector<std::string> images_in(const std::string& dir) {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return out;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    std::string ext = it->path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".pgm" || ext == ".bmp" ||
        ext == ".tif" || ext == ".tiff")
      out.push_back(it->path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

/// A night pair for quadnav's extractor: two views and the homography from the first to the
/// second.
struct view_pair {
  cv::Mat a, b, h;
};

/// One row of the quadnav-extractor tables: the rankings of one or more pairs, pooled, with and
/// without AGC. `error`: why an extraction failed (the rankings are then empty).
struct extractor_row {
  std::string name;
  quadnav_eval::match_ranking plain, agc;
  std::string error;
};

extractor_row rank_pairs(const std::string& name, const std::vector<view_pair>& pairs) {
  namespace qf = quadnav::features;
  qf::orb_extractor<> plain;
  qf::orb_extractor<quadnav::image::truncated_agc> agc;
  extractor_row r;
  r.name = name;
  for (const auto& p : pairs) {
    const quadnav::status st =
        quadnav_eval::rank_and_pool(plain, agc, p.a, p.b, p.h, r.plain, r.agc);
    if (!st.ok()) {
      r.error = st.message();
      r.plain = r.agc = quadnav_eval::match_ranking{};
      return r;
    }
  }
  return r;
}

/// `im` against its copy under `views`.
std::vector<view_pair> warped_pairs(const cv::Mat& im,
                                    const std::vector<quadnav_eval::view_change>& views) {
  std::vector<view_pair> out;
  for (const auto& v : views) {
    view_pair p;
    p.a = im;
    p.b = quadnav_eval::warped_copy(im, p.h, v);
    out.push_back(std::move(p));
  }
  return out;
}

/// "0.984", or "not reached" when the ranking never holds the other's correct count.
std::string precision_or_unreached(double p) {
  if (std::isnan(p)) return "not reached";
  char buf[16];
  std::snprintf(buf, sizeof buf, "%.3f", p);
  return buf;
}

void print_row(const std::string& name, const quadnav_eval::match_ranking& plain,
               const quadnav_eval::match_ranking& agc) {
  const auto c = quadnav_eval::compare_at_recall(plain, agc);
  std::printf("| %s | %d / %d, %.3f | %d / %d, %.3f | %s | %s |\n", name.c_str(), c.without.correct,
              c.without.matches, c.without.precision(), c.with.correct, c.with.matches,
              c.with.precision(),
              c.without.correct > 0 ? precision_or_unreached(c.with_at_without_recall).c_str()
                                    : "n/a (none without AGC)",
              precision_or_unreached(c.without_at_with_recall).c_str());
}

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
  quadnav_cli::args a(argc, argv, {"exposures", "opencv-doc", "data", "lowlight", "seed"},
                      {"brief"});
  bool list_ok = true;
  const std::vector<double> exposures =
      parse_list(a.get("exposures", "0.03,0.06,0.1,0.15"), list_ok);
  if (a.ok() && !list_ok) a.fail("--exposures expects numbers in (0, 1] separated by commas");
  const long seed0 = a.get_int("seed", 1, 1, 1000000);
  if (int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  const std::string doc = a.get("opencv-doc", "/usr/share/doc/opencv-doc/examples/data");
  const std::string data = a.get("data", "tests/data");
  const std::string lowlight = a.get("lowlight", data + "/lowlight");
  // Real night photos: the ones named, else the folder's images. A named photo that cannot be
  // read, or an explicit --lowlight folder without images, is an error, never a silent skip.
  std::vector<std::string> photo_paths = a.positional();
  if (photo_paths.empty()) {
    photo_paths = images_in(lowlight);
    if (photo_paths.empty() && a.has("lowlight")) {
      std::fprintf(stderr, "error: --lowlight '%s' holds no image files\n", lowlight.c_str());
      return 2;
    }
  }
  std::vector<std::pair<std::string, cv::Mat>> photos;
  for (const auto& path : photo_paths) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      std::fprintf(stderr, "error: no such night photo '%s'\n", path.c_str());
      return 2;
    }
    cv::Mat m = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (m.empty()) {
      std::fprintf(stderr, "error: cannot read the night photo '%s'\n", path.c_str());
      return 2;
    }
    photos.emplace_back(std::filesystem::path(path).filename().string(), std::move(m));
  }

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
    for (double e : exposures)
      pairs.push_back(quadnav_eval::evaluate_pair(g1, g3, h, e, policies, 3,
                                                  static_cast<std::uint32_t>(seed0)));

  std::vector<quadnav_eval::real_result> reals;
  for (const auto& ph : photos)
    reals.push_back(quadnav_eval::evaluate_real(ph.first, ph.second, policies));

  // quadnav's extractor with and without AGC: the darkened graf pair at each exposure (noise
  // seeds 1-10, five pairs, as tests/features/test_orb_night.cpp), each photo against its
  // warped copy, and each photo under the view sweep.
  std::vector<extractor_row> extractor_rows, sweep_rows;
  if (have_pair)
    for (double e : exposures) {
      std::vector<view_pair> graf;
      for (std::uint32_t s = 1; s <= 5; ++s)
        graf.push_back(
            {quadnav_eval::darken(g1, e, 2 * s - 1), quadnav_eval::darken(g3, e, 2 * s), h});
      char label[64];
      std::snprintf(label, sizeof label, "graf1 -> graf3 at exposure %.2f, 5 noise seeds", e);
      extractor_rows.push_back(rank_pairs(label, graf));
    }
  const std::size_t first_photo_row = extractor_rows.size();
  for (const auto& ph : photos) {
    extractor_rows.push_back(rank_pairs(ph.first + " vs warped copy",
                                        warped_pairs(ph.second, {quadnav_eval::view_change{}})));
    sweep_rows.push_back(rank_pairs(ph.first, warped_pairs(ph.second, quadnav_eval::view_sweep())));
  }

  const auto sum = quadnav_eval::summarise(policies, frames, pairs);
  int hard = 0;
  for (const auto& f : frames) hard += f.hard();
  std::printf("Night-frame quality, OpenCV %s ORB (1000 features), SIMD backend %s.\n", CV_VERSION,
              quadnav::simd::best_backend_name());
  std::printf(
      "%zu darkened frames (%zu images x %zu exposures), %d hard (unenhanced ORB finds "
      "< 10 %% of the clean count); graf pair %s; %zu real night photos.\n\n",
      frames.size(), clean.size(), exposures.size(), hard,
      have_pair ? "at every exposure, mean of 3 noise seeds" : "not found", reals.size());
  std::printf(
      "| policy | hard frames >= 80 %% count | min count ratio | median count ratio | "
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
  std::printf(
      "\nmargin = min(min count ratio - 0.8, median share - 0.70, graf min - 0.9); "
      "best margin: %s (%+.3f); the default: %+.3f\n",
      sum[best].label.c_str(), sum[best].margin(), sum[1].margin());

  // Prints `rows` and, over rows[first_pooled..] without a failed extraction, a pooled row.
  const auto print_table = [](const std::vector<extractor_row>& rows, std::size_t first_pooled,
                              const char* pooled_what) {
    quadnav_eval::match_ranking all_plain, all_agc;
    int used = 0;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const auto& r = rows[i];
      if (!r.error.empty()) {
        std::printf("| %s | extraction failed: %s | | | |\n", r.name.c_str(), r.error.c_str());
        continue;
      }
      print_row(r.name, r.plain, r.agc);
      if (i < first_pooled) continue;
      quadnav_eval::pool_into(all_plain, r.plain);
      quadnav_eval::pool_into(all_agc, r.agc);
      ++used;
    }
    const std::size_t n = rows.size() - first_pooled;
    if (used > 0 && n > 1) {
      char label[80];
      std::snprintf(label, sizeof label, "%d of %zu %s, pooled", used, n, pooled_what);
      print_row(label, all_plain, all_agc);
    }
  };
  const char* const columns =
      "| pair | without AGC: correct / matches, precision | with AGC | AGC at the unenhanced "
      "recall | unenhanced at AGC's recall |\n|---|---|---|---|---|\n";
  if (!extractor_rows.empty()) {
    std::printf(
        "\nquadnav ORB extractor (1000 features) without / with truncated AGC: ratio-test "
        "(0.8) matches, correct (5 px), precision; each one's precision at the other's "
        "ratio-test recall (not reached: its ranking never holds that many correct "
        "matches)\n\n%s",
        columns);
    print_table(extractor_rows, first_photo_row, "night photos");
  }
  if (!sweep_rows.empty()) {
    std::printf(
        "\nThe same extractor on each night photo under %zu view changes (rotations 0, 10, "
        "20, 30, 45 degrees x scales 1, 0.9, 0.75), the pairs pooled under one ratio "
        "threshold\n\n%s",
        quadnav_eval::view_sweep().size(), columns);
    print_table(sweep_rows, 0, "photos x 14 views");
  }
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
    std::printf(
        "\nReal night photos (LOL, no clean counterpart shipped): keypoints, and share "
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
  std::printf(
      "\nLUT error of the row-subsampled histogram (default policy, all darkened frames): "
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
        const auto err =
            quadnav_eval::lut_error_of_subsampling(quadnav_eval::darken(c.gray, e, sseed++), step);
        worst = std::max(worst, err.max_level_diff);
        mean += err.mean_pixel_diff;
        ++n;
      }
    std::printf("| %d | %d | %.3f |\n", step, worst, n ? mean / n : 0.0);
  }
  std::printf(
      "\nPer frame (count ratio / share within 3 px) for: none, default, agcwd, iagcwd\n\n"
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
