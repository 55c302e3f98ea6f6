// quadnav enhance: adaptive gamma correction of one image file (PNG or PGM in, PNG or PGM out).
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <chrono>
#include <cctype>
#include <cstdio>
#include <sys/stat.h>
#include <type_traits>
#include <string>
#include <vector>

#include "cli.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/simd/backend.hpp"

namespace {

const char* const k_usage =
    "usage: quadnav enhance IN OUT [--policy truncated|agcwd|iagcwd|none] [--tau T]\n"
    "                       [--alpha A] [--gate M] [--row-step S] [--repeat N] [--json]\n\n"
    "Adaptive gamma correction of an 8-bit image (colour input is converted to gray).\n"
    "IN and OUT are PNG or PGM files (the format follows OUT's extension).\n\n"
    "  --policy P    truncated (the paper's method, default), agcwd (Huang et al. 2013),\n"
    "                iagcwd (Cao et al. 2018) or none (identity)\n"
    "  --tau T       truncation of gamma for 'truncated' (eq. 8), in [0, 1]\n"
    "  --alpha A     weighting exponent (eq. 3) for 'truncated' and 'agcwd'\n"
    "  --gate M      dim gate on the mean gray level for 'truncated'/'agcwd' (eq. 7), 256 = "
    "always\n"
    "  --row-step S  histogram of every S-th row only (1 = all rows)\n"
    "  --repeat N    run the enhancement N times and report the median time (default 1)\n"
    "  --json        print one JSON object: mean, std, contrast class, applied, gamma range, ms\n"
    "  --help        this text\n\n"
    "Exit status: 0 on success, 2 on bad arguments or unreadable/unwritable files.\n";

struct outcome {
  quadnav::image::agc_report report;
  quadnav::status st;
};

template <class Policy>
outcome run_policy(Policy& policy, const cv::Mat& in, cv::Mat& out, int repeat,
                   std::vector<double>& ms) {
  using clk = std::chrono::steady_clock;
  const quadnav::const_gray8_view iv(in.ptr<std::uint8_t>(), in.cols, in.rows,
                                     static_cast<std::ptrdiff_t>(in.step));
  const quadnav::gray8_view ov(out.ptr<std::uint8_t>(), out.cols, out.rows,
                               static_cast<std::ptrdiff_t>(out.step));
  outcome o;
  for (int i = 0; i < repeat; ++i) {
    const auto t0 = clk::now();
    o.st = policy.apply(iv, ov);
    const auto t1 = clk::now();
    if (!o.st.ok()) return o;
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  if constexpr (!std::is_same_v<Policy, quadnav::image::no_enhancement>) o.report = policy.report();
  return o;
}

bool has_extension(const std::string& path) {
  std::string lower = path;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  auto ends = [&](const char* e) {
    const std::string s(e);
    return lower.size() >= s.size() && lower.compare(lower.size() - s.size(), s.size(), s) == 0;
  };
  return ends(".png") || ends(".pgm");
}

int run_enhance(int argc, char** argv) {
  quadnav_cli::args a(argc, argv, {"policy", "tau", "alpha", "gate", "row-step", "repeat"},
                      {"json"});
  const std::string policy = a.get("policy", "truncated");
  if (a.ok() && policy != "truncated" && policy != "agcwd" && policy != "iagcwd" &&
      policy != "none")
    a.fail("--policy must be truncated, agcwd, iagcwd or none, got '" + policy + "'");
  const quadnav::image::truncated_agc_params tdef;
  const double tau = a.get_double("tau", tdef.tau, 0.0, 1.0);
  const double alpha = a.get_double("alpha", tdef.alpha_high, 1e-6, 16.0);
  const double gate = a.get_double("gate", policy == "agcwd" ? 256.0 : tdef.gate_mean, 0.0, 256.0);
  const long row_step = a.get_int("row-step", 1, 1, 64);
  const long repeat = a.get_int("repeat", 1, 1, 100000);
  if (a.ok() && a.has("tau") && policy != "truncated")
    a.fail("--tau applies to --policy truncated only");
  if (a.ok() && a.positional().size() != 2) a.fail("expected IN and OUT");
  if (a.ok() && !has_extension(a.positional()[1]))
    a.fail("OUT must end in .png or .pgm: '" + a.positional()[1] + "'");
  if (int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  const std::string in_path = a.positional()[0], out_path = a.positional()[1];

  struct stat st_in {};
  if (::stat(in_path.c_str(), &st_in) != 0) {
    std::fprintf(stderr, "error: no such file '%s'\n", in_path.c_str());
    return 2;
  }
  cv::Mat raw = cv::imread(in_path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) {
    std::fprintf(stderr, "error: cannot read image '%s' (missing, unreadable or not an image)\n",
                 in_path.c_str());
    return 2;
  }
  if (raw.depth() != CV_8U) {
    std::fprintf(stderr,
                 "error: '%s' is not an 8-bit image (depth %d); quadnav enhances 8-bit gray\n",
                 in_path.c_str(), raw.depth());
    return 2;
  }
  cv::Mat gray;
  if (raw.channels() == 1) {
    gray = raw;
  } else if (raw.channels() == 3 || raw.channels() == 4) {
    // imgcodecs converts to luma itself (ITU-R BT.601 weights, as cv::cvtColor's BGR2GRAY).
    gray = cv::imread(in_path, cv::IMREAD_GRAYSCALE);
  } else {
    std::fprintf(stderr, "error: '%s' has %d channels; expected 1, 3 or 4\n", in_path.c_str(),
                 raw.channels());
    return 2;
  }
  cv::Mat out(gray.size(), CV_8UC1);
  std::vector<double> ms;
  ms.reserve(static_cast<std::size_t>(repeat));
  outcome o;
  const int rep = static_cast<int>(repeat);
  if (policy == "truncated") {
    quadnav::image::truncated_agc_params p;
    p.tau = tau;
    p.alpha_high = p.alpha_low = alpha;
    p.gate_mean = gate;
    p.row_step = static_cast<int>(row_step);
    quadnav::image::truncated_agc pol(p);
    o = run_policy(pol, gray, out, rep, ms);
  } else if (policy == "agcwd") {
    quadnav::image::agcwd_params p;
    p.alpha = a.has("alpha") ? alpha : p.alpha;
    p.gate_mean = gate;
    p.row_step = static_cast<int>(row_step);
    quadnav::image::agcwd pol(p);
    o = run_policy(pol, gray, out, rep, ms);
  } else if (policy == "iagcwd") {
    quadnav::image::iagcwd_params p;
    p.row_step = static_cast<int>(row_step);
    quadnav::image::iagcwd pol(p);
    o = run_policy(pol, gray, out, rep, ms);
  } else {
    quadnav::image::no_enhancement pol;
    o = run_policy(pol, gray, out, rep, ms);
    // The identity has no report; measure the frame for the JSON output all the same.
    quadnav::image::truncated_agc_params p;
    p.gate_mean = 0.0;  // never applies: statistics only
    quadnav::image::truncated_agc probe(p);
    cv::Mat scratch(gray.size(), CV_8UC1);
    std::vector<double> unused;
    o.report = run_policy(probe, gray, scratch, 1, unused).report;
    o.report.brightness = o.report.mean < quadnav::image::truncated_agc_params{}.gate_mean
                              ? quadnav::image::brightness_class::dim
                              : quadnav::image::brightness_class::normal;
  }
  if (!o.st.ok()) {
    std::fprintf(stderr, "error: enhancement failed: %s (%s)\n", o.st.message(),
                 quadnav::to_string(o.st.code()));
    return 2;
  }
  bool written = false;
  try {
    written = cv::imwrite(out_path, out);
  } catch (const cv::Exception& e) {
    std::fprintf(stderr, "error: cannot write '%s': %s\n", out_path.c_str(), e.what());
    return 2;
  }
  if (!written) {
    std::fprintf(stderr, "error: cannot write '%s'\n", out_path.c_str());
    return 2;
  }
  std::sort(ms.begin(), ms.end());
  const double median = ms.empty()      ? 0.0
                        : ms.size() % 2 ? ms[ms.size() / 2]
                                        : 0.5 * (ms[ms.size() / 2 - 1] + ms[ms.size() / 2]);
  const auto& r = o.report;
  if (a.flag("json")) {
    std::printf(
        "{\"input\":\"%s\",\"output\":\"%s\",\"policy\":\"%s\",\"backend\":\"%s\",\"width\":%d,"
        "\"height\":%d,\"mean\":%.4f,\"std\":%.4f,\"lambda\":%.5f,\"contrast_class\":\"%s\","
        "\"brightness_class\":\"%s\",\"applied\":%s,\"negative\":%s,\"gamma_min\":%.5f,"
        "\"gamma_max\":%.5f,\"repeat\":%ld,\"median_ms\":%.5f}\n",
        in_path.c_str(), out_path.c_str(), policy.c_str(), quadnav::simd::best_backend_name(),
        gray.cols, gray.rows, r.mean, r.stddev, r.lambda, quadnav::image::to_string(r.contrast),
        quadnav::image::to_string(r.brightness), r.applied && policy != "none" ? "true" : "false",
        r.negative ? "true" : "false", policy == "none" ? 1.0 : r.gamma_min,
        policy == "none" ? 1.0 : r.gamma_max, repeat, median);
  } else {
    std::printf(
        "%s -> %s: policy %s (%s), %dx%d, mean %.2f, std %.2f (%s contrast), %s, "
        "gamma in [%.3f, %.3f], median %.4f ms over %ld run(s)\n",
        in_path.c_str(), out_path.c_str(), policy.c_str(), quadnav::simd::best_backend_name(),
        gray.cols, gray.rows, r.mean, r.stddev, quadnav::image::to_string(r.contrast),
        r.applied && policy != "none" ? "enhanced" : "passed through (gate closed)",
        policy == "none" ? 1.0 : r.gamma_min, policy == "none" ? 1.0 : r.gamma_max, median, repeat);
  }
  return 0;
}

}  // namespace

QUADNAV_COMMAND("enhance", "adaptive gamma correction of an image (PNG/PGM)", run_enhance);
