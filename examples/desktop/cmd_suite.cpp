// quadnav suite: the fusion robustness suite (sim/fusion_suite.hpp) over real EuRoC IMU
// streams, with visual pose streams drawn from an error family; prints one row per run and the
// summary the docs quote.
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "cli.hpp"
#include "quadnav/sim/fusion_suite.hpp"

namespace {

const char* k_usage =
    "usage: quadnav suite [--data DIR] [--tests DIR] [--seeds A:B] [--streams LIST]\n"
    "                     [--max-drift D] [--noise-inflation K] [--smooth] [--rows] [--json]\n\n"
    "Runs the fusion robustness suite: for each sequence and seed, a visual pose stream is made\n"
    "from the real ground truth by one draw of the error family (white 2-10 mm / 0.1-0.5 deg,\n"
    "vibration 1-8 Hz of 1-8 mm / 0.1-0.6 deg, drift up to --max-drift, 0-3 % outliers of\n"
    "5-50 cm, 0-3 dropouts of 0.5-3 s, latency 0-100 ms, IMU or cam0 frame), started at a\n"
    "random time, fused with `quadnav fuse`'s defaults and scored (docs/fusion.md, Robustness\n"
    "suite): equal-latency RMSE and jitter against vision's, the causal IMU-rate RMSE, the share\n"
    "of poses taken and the start delay; with --smooth also the RMSE and jitter of the smoothed\n"
    "trajectory (fusion::rts_smooth over the whole recording: offline) at the same poses.\n\n"
    "options:\n"
    "  --data DIR            the real data folder (default ../shared/data): euroc/MH_01_easy,\n"
    "                        euroc/V1_02_medium_chunk, euroc/MH_01_handheld_150\n"
    "  --tests DIR           the shipped fixtures (default tests/data): fusion/ cuts\n"
    "  --seeds A:B           seeds A..B-1 (default 2000:2020: the held-out seeds; the defaults\n"
    "                        were chosen on 1000:1040)\n"
    "  --streams LIST        comma-separated of mh01, v102, handheld, cut_mh01, cut_v102\n"
    "                        (default all)\n"
    "  --max-drift D         the family's largest drift density, m/sqrt(s) (default 0.0005)\n"
    "  --noise-inflation K   estimator_params::noise_inflation (default: the library's)\n"
    "  --smooth              also score the smoothed trajectory (keeps one filter state per IMU\n"
    "                        sample: about 85 MB for the whole MH_01)\n"
    "  --rows                print one row per run\n"
    "  --json                print the summary as JSON\n\n"
    "Exit status: 0 when every run was scored, 1 when a sequence could not be read, 2 on bad\n"
    "arguments.\n";

int run_fuse_suite(int argc, char** argv) {
  quadnav_cli::args a(argc, argv,
                      {"data", "tests", "seeds", "streams", "max-drift", "noise-inflation"},
                      {"rows", "json", "smooth"});
  const std::string data = a.get("data", "../shared/data");
  const std::string tests = a.get("tests", "tests/data");
  const std::string seeds = a.get("seeds", "2000:2020");
  const std::string streams = a.get("streams", "mh01,v102,handheld,cut_mh01,cut_v102");
  const double max_drift = a.get_double("max-drift", 0.0005, 0.0, 0.1);
  const double inflation = a.get_double("noise-inflation", -1.0, 0.1, 100.0);
  long s0 = 0, s1 = 0;
  if (a.ok() && std::sscanf(seeds.c_str(), "%ld:%ld", &s0, &s1) != 2) a.fail("--seeds expects A:B");
  if (a.ok() && !(s1 > s0 && s0 >= 0)) a.fail("--seeds expects A:B with 0 <= A < B");
  const int early = quadnav_cli::handle_help_and_errors(a, k_usage);
  if (early >= 0) return early;

  struct source {
    const char* name;
    std::string imu, truth;
  };
  const std::string e = data + "/euroc/";
  const std::vector<source> all = {
      {"mh01", e + "MH_01_easy/imu0.csv", e + "MH_01_easy/groundtruth_tum.txt"},
      {"v102", e + "V1_02_medium_chunk/imu0.csv", e + "V1_02_medium_chunk/groundtruth.csv"},
      {"handheld", e + "MH_01_handheld_150/mav0/imu0/data.csv",
       e + "MH_01_handheld_150/groundtruth_tum.txt"},
      {"cut_mh01", tests + "/fusion/mh01_imu0_41s_71s.csv",
       tests + "/fusion/mh01_groundtruth_41s_71s_20hz.txt"},
      {"cut_v102", tests + "/fusion/v102_imu0_first30s.csv",
       tests + "/fusion/v102_groundtruth_first30s_20hz.csv"},
  };
  const std::string calib = tests + "/euroc/calibration/kalibr_imucam_chain.yaml";
  std::vector<quadnav::sim::suite_sequence> seqs;
  for (const auto& src : all) {
    if (("," + streams + ",").find("," + std::string(src.name) + ",") == std::string::npos)
      continue;
    std::string err;
    auto s = quadnav::sim::load_suite_sequence(src.name, src.imu, src.truth, calib, &err);
    if (!s.has_value()) {
      std::fprintf(stderr, "error: %s\n", err.c_str());
      return 1;
    }
    seqs.push_back(std::move(*s));
  }
  if (seqs.empty()) {
    std::fprintf(stderr, "error: --streams names no known sequence\n");
    return 2;
  }
  quadnav::sim::pose_error_family family;
  family.drift_density.hi = max_drift;
  quadnav::fusion::eskf_params<double> params;
  params.imu = quadnav::fusion::euroc_effective_noise();
  quadnav::fusion::offline_options opt;
  if (inflation > 0) opt.noise_inflation = inflation;
  quadnav::sim::suite_summary sum;
  if (a.flag("rows"))
    std::printf("%-9s %5s %7s %6s %6s %6s %6s %5s %5s | %6s %6s | %8s %7s %7s %7s %7s | %s\n",
                "stream", "seed", "start_s", "wp_mm", "vib_hz", "vib_mm", "drift", "out%", "drops",
                "taken", "delay", "vis_mm", "rmse_x", "jit_x", "causal_x", "smooth_x", "restarts");
  for (const auto& q : seqs) {
    for (long seed = s0; seed < s1; ++seed) {
      const auto m = quadnav::sim::suite_model(q, family, static_cast<std::uint64_t>(seed));
      const auto r = quadnav::sim::run_fusion_suite(q.imu, q.truth, m, q.imu_T_cam,
                                                    static_cast<std::uint64_t>(seed), params, opt,
                                                    a.flag("smooth"));
      if (!r.has_value()) {
        ++sum.failed;
        std::fprintf(stderr, "warning: %s seed %ld not scored: %s\n", q.name, seed,
                     r.error().message());
        continue;
      }
      sum.add(*r);
      if (a.flag("rows"))
        std::printf(
            "%-9s %5ld %7.1f %6.1f %6.1f %6.1f %6.2f %5.1f %5d | %6.3f %6.2f | %8.2f %7.3f %7.3f "
            "%7.3f %7.3f | %zu\n",
            q.name, seed, m.start, m.white_position * 1e3, m.vibration_hz,
            m.vibration_position * 1e3, m.drift_density * 1e3, m.outlier_share * 100, m.dropouts,
            r->taken_share(), r->start_delay, r->vision.rmse * 1e3, r->rmse_ratio(),
            r->jitter_ratio(), r->causal_ratio(),
            r->has_smoothed ? r->smoothed_ratio() : std::nan(""), r->summary.reinitialisations);
    }
  }
  sum.finish();
  if (a.flag("json")) {
    std::printf(
        "{\"runs\": %zu, \"failed\": %zu, \"mean_rmse_ratio\": %.4f, \"mean_jitter_ratio\": %.4f, "
        "\"mean_causal_ratio\": %.4f, \"worst_rmse_ratio\": %.4f, \"worst_jitter_ratio\": %.4f, "
        "\"worst_causal_ratio\": %.4f, \"worst_taken_share\": %.4f, \"worst_start_delay\": %.3f, "
        "\"non_finite\": %zu, \"not_one_per_imu\": %zu, \"restarts\": %zu",
        sum.runs, sum.failed, sum.mean_rmse, sum.mean_jitter, sum.mean_causal, sum.worst_rmse,
        sum.worst_jitter, sum.worst_causal, sum.worst_taken, sum.worst_start_delay, sum.non_finite,
        sum.not_one_per_imu, sum.restarts);
    if (sum.smoothed_runs > 0)
      std::printf(
          ", \"smoothed_runs\": %zu, \"mean_smoothed_ratio\": %.4f, "
          "\"mean_smoothed_jitter_ratio\": %.4f, "
          "\"worst_smoothed_ratio\": %.4f}\n",
          sum.smoothed_runs, sum.mean_smoothed, sum.mean_smoothed_jitter, sum.worst_smoothed);
    else
      std::printf("}\n");
  } else {
    std::printf(
        "runs %zu (not scored %zu): equal latency mean RMSE x%.3f, jitter x%.3f (worst x%.3f, "
        "x%.3f); "
        "causal mean x%.3f (worst x%.3f); poses taken >= %.3f; start <= %.2f s after the first "
        "pose; "
        "non-finite %zu; runs without one output per IMU sample %zu; restarts %zu\n",
        sum.runs, sum.failed, sum.mean_rmse, sum.mean_jitter, sum.worst_rmse, sum.worst_jitter,
        sum.mean_causal, sum.worst_causal, sum.worst_taken, sum.worst_start_delay, sum.non_finite,
        sum.not_one_per_imu, sum.restarts);
    if (sum.smoothed_runs > 0)
      std::printf("smoothed (%zu runs): mean RMSE x%.3f, jitter x%.3f (worst RMSE x%.3f)\n",
                  sum.smoothed_runs, sum.mean_smoothed, sum.mean_smoothed_jitter,
                  sum.worst_smoothed);
  }
  return sum.failed == 0 ? 0 : 1;
}

}  // namespace

QUADNAV_COMMAND("suite",
                "the fusion robustness suite over real IMU streams and drawn visual error models",
                run_fuse_suite);
