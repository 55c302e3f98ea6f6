// quadnav features IMG: ORB-SLAM-compatible ORB extraction with an optional AGC policy; counts per
// level and the median time of the extraction alone, optionally written out with cv::FileStorage.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli.hpp"
#include "orb_spread_options.hpp"
#include "quadnav/features/orb.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/features/backend.hpp"

namespace {

const char* const k_usage =
    "usage: quadnav features IMG [--agc none|truncated|agcwd|iagcwd] [--nfeatures N] [--repeat N]\n"
    "                            [--spread S|orbslam] [--spread-by anms|quadtree] [--anms-pool P]\n"
    "                            [--json] [--out FILE.yml]\n\n"
    "Extracts ORB-SLAM-compatible ORB features (8 levels of 1.2, FAST 20/7 on 30-px cells, a\n"
    "spread rule, intensity-centroid angle, rBRIEF) from an 8-bit image, after the chosen\n"
    "enhancement. Prints the keypoint count per level, the median milliseconds of the\n"
    "extraction alone over --repeat runs (default 20) and the median of each stage; --json\n"
    "prints it as JSON; --out writes keypoints (x y octave angle response size) and descriptors\n"
    "with cv::FileStorage.\n\n"
    "  --agc P         none (default), truncated (the paper's AGC), agcwd or iagcwd\n"
    "  --nfeatures N   features to extract (default 1000)\n"
    "  --repeat N      timed runs after one warm-up (default 20; 0: no timing)\n"
    "{ORB_SPREAD_HELP}"
    "  --json          print one JSON object\n"
    "  --out FILE.yml  write the keypoints and descriptors\n";

template <class Enhancement>
int run_with(const cv::Mat& im, const quadnav::features::orb_params& p, int repeat, bool json,
             const std::string& out, const char* policy) {
  const int nfeatures = p.nfeatures;
  quadnav::features::orb_extractor<Enhancement> orb(p);
  const quadnav::const_gray8_view v(im.data, im.cols, im.rows,
                                    static_cast<std::ptrdiff_t>(im.step));
  std::vector<quadnav::features::orb_keypoint> kps(orb.max_keypoints_for(p));
  std::vector<quadnav::features::orb_descriptor> desc(kps.size());
  auto first = orb.extract(v, kps, desc);  // warm-up (allocates the buffers)
  if (!first.has_value()) {
    std::fprintf(stderr, "error: %s (%s)\n", first.error().message(),
                 quadnav::to_string(first.error().code()));
    return 1;
  }
  std::vector<double> ms;
  // The extractor's own per-stage clock (orb_stage_times), one vector per stage.
  const char* const stage_names[] = {"enhance", "pyramid", "detect", "angle", "blur", "describe"};
  std::vector<double> stage_ms[6];
  std::size_t n = *first;
  for (int i = 0; i < repeat; ++i) {
    const auto a = std::chrono::steady_clock::now();
    auto r = orb.extract(v, kps, desc);
    const auto b = std::chrono::steady_clock::now();
    n = r.value_or(0);
    ms.push_back(std::chrono::duration<double, std::milli>(b - a).count());
    const auto& t = orb.last_times();
    const double st[6] = {t.enhance, t.pyramid, t.detect, t.angle, t.blur, t.describe};
    for (int s = 0; s < 6; ++s) stage_ms[s].push_back(st[s]);
  }
  auto median_of = [](std::vector<double>& x) {
    std::sort(x.begin(), x.end());
    return x.empty() ? 0.0 : x[x.size() / 2];
  };
  const double median = median_of(ms);
  double stage_median[6];
  for (int s = 0; s < 6; ++s) stage_median[s] = median_of(stage_ms[s]);
  const quadnav_cli::orb_spread_text sp = quadnav_cli::describe_orb_spread(p);
  std::vector<int> per_level(static_cast<std::size_t>(orb.levels()), 0);
  for (std::size_t i = 0; i < n; ++i) ++per_level[static_cast<std::size_t>(kps[i].octave)];
  if (json) {
    std::printf(
        "{\"image\": {\"width\": %d, \"height\": %d}, \"agc\": \"%s\", \"nfeatures\": %d, "
        "\"keypoints\": %zu, \"per_level\": [",
        im.cols, im.rows, policy, nfeatures, n);
    for (std::size_t l = 0; l < per_level.size(); ++l)
      std::printf("%s%d", l ? ", " : "", per_level[l]);
    std::printf(
        "], \"spread\": %s, \"spread_by\": \"%s\", \"anms_pool\": %s, \"repeat\": %d, "
        "\"median_ms\": %.4f, \"stages_median_ms\": {",
        sp.share_json.c_str(), sp.rule, sp.pool.c_str(), repeat, median);
    for (int s = 0; s < 6; ++s)
      std::printf("%s\"%s\": %.4f", s ? ", " : "", stage_names[s], stage_median[s]);
    std::printf("}, \"backend\": \"%s\"}\n", quadnav::features::best_backend_name());
  } else {
    std::printf("%dx%d, agc %s, spread %s by %s%s: %zu keypoints (per level:", im.cols, im.rows,
                policy, sp.share.c_str(), sp.rule, sp.pool_words.c_str(), n);
    for (int c : per_level) std::printf(" %d", c);
    std::printf("); median %.3f ms over %d runs (%s)\n", median, repeat,
                quadnav::features::best_backend_name());
    if (repeat > 0) {
      std::printf("median per stage (ms):");
      for (int s = 0; s < 6; ++s) std::printf(" %s %.3f", stage_names[s], stage_median[s]);
      std::printf("\n");
    }
  }
  if (!out.empty()) {
    cv::FileStorage fs(out, cv::FileStorage::WRITE);
    if (!fs.isOpened()) {
      std::fprintf(stderr, "error: cannot write %s\n", out.c_str());
      return 1;
    }
    cv::Mat k(static_cast<int>(n), 6, CV_32F), d(static_cast<int>(n), 32, CV_8U);
    for (std::size_t i = 0; i < n; ++i) {
      float* r = k.ptr<float>(static_cast<int>(i));
      r[0] = kps[i].x;
      r[1] = kps[i].y;
      r[2] = static_cast<float>(kps[i].octave);
      r[3] = kps[i].angle;
      r[4] = kps[i].response;
      r[5] = kps[i].size;
      std::memcpy(d.ptr<std::uint8_t>(static_cast<int>(i)), desc[i].bytes, 32);
    }
    fs << "columns"
       << "x y octave angle response size";
    fs << "keypoints" << k << "descriptors" << d;
  }
  return 0;
}

int run_features(int argc, char** argv) {
  quadnav_cli::args a(argc, argv,
                      {"agc", "nfeatures", "repeat", "out", "spread", "spread-by", "anms-pool"},
                      {"json"});
  const long nfeatures = a.get_int("nfeatures", 1000, 1, 100000);
  quadnav::features::orb_params p;
  p.nfeatures = static_cast<int>(nfeatures);
  quadnav_cli::read_orb_spread(a, p);
  const long repeat = a.get_int("repeat", 20, 0, 100000);
  if (a.ok() && a.positional().size() != 1) a.fail("expected exactly one image");
  const std::string agc = a.get("agc", "none");
  if (a.ok() && agc != "none" && agc != "truncated" && agc != "agcwd" && agc != "iagcwd")
    a.fail("--agc must be none, truncated, agcwd or iagcwd");
  const std::string usage = quadnav_cli::with_orb_spread_help(k_usage);
  if (int rc = quadnav_cli::handle_help_and_errors(a, usage.c_str()); rc >= 0) return rc;
  const cv::Mat im = cv::imread(a.positional()[0], cv::IMREAD_GRAYSCALE);
  if (im.empty()) {
    std::fprintf(stderr, "error: cannot read image %s\n", a.positional()[0].c_str());
    return 1;
  }
  const int r = static_cast<int>(repeat);
  const bool json = a.flag("json");
  const std::string out = a.get("out");
  if (agc == "truncated")
    return run_with<quadnav::image::truncated_agc>(im, p, r, json, out, "truncated");
  if (agc == "agcwd") return run_with<quadnav::image::agcwd>(im, p, r, json, out, "agcwd");
  if (agc == "iagcwd") return run_with<quadnav::image::iagcwd>(im, p, r, json, out, "iagcwd");
  return run_with<quadnav::image::no_enhancement>(im, p, r, json, out, "none");
}

}  // namespace

QUADNAV_COMMAND("features", "ORB-SLAM-compatible ORB features of an image (timing, counts, export)",
                run_features);
