// quadnav fuse: fuses a recorded IMU stream with a recorded visual pose stream (the error-state
// EKF of include/quadnav/fusion) and writes the fused IMU-frame trajectory at IMU rate.
#include <cstdio>
#include <string>
#include <vector>

#include "cli.hpp"
#include "quadnav/fusion/calibration.hpp"
#include "quadnav/fusion/offline.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "quadnav/imu/imu_model.hpp"
#include "quadnav/metrics/trajectory_io.hpp"

namespace {

const char* k_usage =
    "usage: quadnav fuse --imu IMU.csv --poses POSES --out FUSED.txt [options]\n\n"
    "Fuses an EuRoC/ASL imu csv with visual poses (TUM `t tx ty tz qx qy qz qw`, or EuRoC csv\n"
    "when the file ends in .csv) in the error-state EKF and writes map_T_imu in TUM format, one\n"
    "line per IMU timestamp, in the pose stream's map frame.\n\n"
    "options:\n"
    "  --calib FILE          Kalibr camchain-imucam yaml: the poses are of cam0 (T_imu_cam);\n"
    "                        without it the poses are of the IMU frame\n"
    "  --imu-calib FILE      Kalibr imu yaml with the noise densities (default: EuRoC values)\n"
    "  --noise-inflation K   white-noise densities x K (default 12, measured on EuRoC, see\n"
    "                        docs/fusion.md)\n"
    "  --walk-inflation K    bias random walks x K (default 4)\n"
    "  --pose-sigma-p M      visual position noise, m, until the first estimate (default 0.006)\n"
    "  --pose-sigma-r RAD    visual rotation noise, rad, likewise (default 0.006)\n"
    "  --fixed-noise         keep the two sigmas above: do not estimate the visual noise from\n"
    "                        the poses (by default, once a second, from the poses' residual\n"
    "                        about a motion that agrees with the IMU; fusion/estimator.hpp)\n"
    "  --pose-noise-inflation K  the estimated visual noise x K (default 1.5)\n"
    "  --adaptive            estimate the visual noise from the innovations instead (Sage-Husa)\n"
    "  --latency S           poses reach the filter S seconds after their timestamp (default 0)\n"
    "  --gate P              chi-square(6) gate probability (default 0.999; 1 disables)\n"
    "  --out-exposure FILE   also write, per pose, the estimate at the pose's own timestamp given\n"
    "                        every pose up to it, read when it arrived (equal latency with the\n"
    "                        VO: compare this, not --out, with the poses at their timestamps);\n"
    "                        map_T_imu, TUM, one line per pose the filter took\n"
    "  --out-smoothed FILE   also write the trajectory smoothed over the whole recording\n"
    "                        (fusion::rts_smooth: every pose used, also those after each time;\n"
    "                        an offline estimate), map_T_imu, TUM, one line per IMU sample as\n"
    "                        --out\n"
    "  --json                print a JSON summary on stdout\n\n"
    "The filter starts from a visual-inertial alignment of the first second of poses with the\n"
    "IMU (any start: still, carried, flying); the output begins there, one line per IMU sample.\n"
    "Poses refused for a second that agree with each other restart it (\"reinitialisations\").\n";

int run_fuse(int argc, char** argv) {
  quadnav_cli::args a(argc, argv,
                      {"imu", "poses", "out", "calib", "imu-calib", "noise-inflation",
                       "walk-inflation", "pose-sigma-p", "pose-sigma-r", "latency", "gate",
                       "out-exposure", "out-smoothed", "pose-noise-inflation"},
                      {"json", "adaptive", "fixed-noise"});
  quadnav::fusion::offline_options opt;
  opt.noise_inflation = a.get_double("pose-noise-inflation", opt.noise_inflation, 0.1, 100.0);
  opt.estimate_pose_noise = !a.flag("fixed-noise") && !a.flag("adaptive");
  const double white = a.get_double("noise-inflation", 12.0, 0.1, 1000.0);
  const double walk = a.get_double("walk-inflation", 4.0, 0.1, 1000.0);
  const double sp = a.get_double("pose-sigma-p", 0.006, 1e-6, 10.0);
  const double sr = a.get_double("pose-sigma-r", 0.006, 1e-6, 3.0);
  const double latency = a.get_double("latency", 0.0, 0.0, 10.0);
  const double gate = a.get_double("gate", 0.999, 0.5, 1.0);
  if (a.ok() && !a.help() && (!a.has("imu") || !a.has("poses") || !a.has("out")))
    a.fail("--imu, --poses and --out are required");
  const int early = quadnav_cli::handle_help_and_errors(a, k_usage);
  if (early >= 0) return early;

  std::vector<quadnav::imu::imu_sample<double>> imu;
  std::vector<quadnav::imu::csv_issue> issues;
  const std::string imu_path = a.get("imu");
  quadnav::status s = quadnav::imu::read_euroc_imu_csv(imu_path.c_str(), imu, &issues);
  if (!s.ok()) {
    std::fprintf(stderr, "error: %s: %s\n", imu_path.c_str(), s.message());
    return 1;
  }
  for (std::size_t i = 0; i < issues.size() && i < 10; ++i)
    std::fprintf(stderr, "warning: %s:%zu: skipped: %s\n", imu_path.c_str(), issues[i].line,
                 issues[i].reason);
  if (issues.size() > 10)
    std::fprintf(stderr, "warning: %zu more lines skipped\n", issues.size() - 10);

  const std::string poses_path = a.get("poses");
  const bool csv =
      poses_path.size() > 4 && poses_path.compare(poses_path.size() - 4, 4, ".csv") == 0;
  quadnav::metrics::error_text err;
  auto traj = quadnav::metrics::read_trajectory(
      poses_path,
      csv ? quadnav::metrics::trajectory_format::euroc : quadnav::metrics::trajectory_format::tum,
      &err);
  if (!traj.has_value()) {
    std::fprintf(stderr, "error: %s\n", err.c_str());
    return 1;
  }

  quadnav::fusion::eskf_params<double> params;
  quadnav::imu::noise_densities<double> dens;
  if (a.has("imu-calib")) {
    auto d = quadnav::imu::read_kalibr_imu_yaml(a.get("imu-calib").c_str());
    if (!d.has_value()) {
      std::fprintf(stderr, "error: %s: %s\n", a.get("imu-calib").c_str(), d.error().message());
      return 1;
    }
    dens = *d;
  }
  params.imu = dens.scaled(white, walk);
  if (a.has("calib")) {
    auto t = quadnav::fusion::read_kalibr_T_imu_cam(a.get("calib").c_str());
    if (!t.has_value()) {
      std::fprintf(stderr, "error: %s: %s\n", a.get("calib").c_str(), t.error().message());
      return 1;
    }
    params.imu_T_cam = *t;
  }
  params.pose_position_sigma = sp;
  params.pose_rotation_sigma = sr;
  params.adaptive_noise = a.flag("adaptive");
  params.gate_probability = gate;

  std::vector<quadnav::fusion::timed_pose> poses;
  for (const auto& p : traj->poses) {
    quadnav::fusion::timed_pose z;
    z.t_meas = p.t;
    z.t_arrival = p.t + latency;
    z.q = p.q;
    z.p = p.p;
    poses.push_back(z);
  }
  std::vector<quadnav::fusion::fused_sample> fused, at_exposure, smoothed;
  quadnav::fusion::offline_summary sum;
  const bool want_exposure = a.has("out-exposure");
  const bool want_smoothed = a.has("out-smoothed");
  s = quadnav::fusion::run_offline(imu, poses, params, opt, fused, sum,
                                   want_exposure ? &at_exposure : nullptr, nullptr,
                                   want_smoothed ? &smoothed : nullptr);
  if (!s.ok()) {
    std::fprintf(stderr, "error: fusion: %s\n", s.message());
    return 1;
  }
  // One TUM file of fused samples (those with t_ns < 0, poses the filter refused, left out).
  auto write = [&](const std::string& path,
                   const std::vector<quadnav::fusion::fused_sample>& samples, const char* header) {
    quadnav::metrics::trajectory t;
    t.poses.reserve(samples.size());
    for (const auto& f : samples) {
      if (f.t_ns < 0) continue;
      quadnav::metrics::stamped_pose p;
      p.t = static_cast<double>(f.t_ns) * 1e-9;
      p.p = f.p;
      p.q = f.q;
      t.poses.push_back(p);
    }
    const quadnav::status ws = quadnav::metrics::write_tum(path, t, header, &err);
    if (!ws.ok()) std::fprintf(stderr, "error: %s\n", err.c_str());
    return ws.ok();
  };
  if (!write(a.get("out"), fused, "t tx ty tz qx qy qz qw (quadnav fuse: map_T_imu)")) return 1;
  if (want_exposure &&
      !write(a.get("out-exposure"), at_exposure,
             "t tx ty tz qx qy qz qw (quadnav fuse: map_T_imu at each pose's time, equal latency)"))
    return 1;
  if (want_smoothed &&
      !write(a.get("out-smoothed"), smoothed,
             "t tx ty tz qx qy qz qw (quadnav fuse: map_T_imu smoothed over the recording)"))
    return 1;
  if (a.flag("json")) {
    std::printf(
        "{\"imu_samples\": %zu, \"imu_lines_skipped\": %zu, \"imu_rejected\": %zu, "
        "\"imu_gaps_bridged\": %zu, \"fused_samples\": %zu, \"poses\": %zu, "
        "\"updates_accepted\": %zu, \"updates_rejected\": %zu, \"updates_voting\": %zu, "
        "\"poses_refused\": %zu, "
        "\"reanchors\": %zu, \"dropouts\": %zu, \"static_init\": %s, "
        "\"accel_noise_density\": %.6g, \"gyro_noise_density\": %.6g, \"start_time\": %.6f, "
        "\"imu_before_start\": %zu, \"poses_waiting\": %zu, \"poses_aligned\": %zu, "
        "\"reinitialisations\": %zu, \"divergence_resets\": %zu, \"recoveries\": %zu, "
        "\"return_vetoes\": %zu, "
        "\"pose_sigma_position\": %.6g, \"pose_sigma_rotation\": %.6g, \"smoother_restarts\": "
        "%zu}\n",
        imu.size(), issues.size(), sum.imu_rejected, sum.imu_gaps_bridged, sum.imu_samples,
        sum.poses, sum.poses_accepted, sum.poses_rejected, sum.poses_voting, sum.poses_refused,
        sum.reanchors, sum.dropouts, sum.static_init ? "true" : "false", sum.accel_density,
        sum.gyro_density, sum.start_time, sum.imu_before_start, sum.poses_waiting,
        sum.poses_aligned, sum.reinitialisations, sum.divergence_resets, sum.recoveries,
        sum.return_vetoes, sum.pose_sigma_position, sum.pose_sigma_rotation, sum.smoother_restarts);
  } else {
    std::fprintf(stderr,
                 "fused %zu IMU samples with %zu poses (started at %.3f s; %zu accepted, %zu "
                 "aligned, %zu rejected, %zu re-anchors, %zu restarts) -> %s\n",
                 sum.imu_samples, sum.poses, sum.start_time, sum.poses_accepted, sum.poses_aligned,
                 sum.poses_rejected, sum.reanchors, sum.reinitialisations, a.get("out").c_str());
  }
  return 0;
}

}  // namespace

QUADNAV_COMMAND("fuse", "fuse IMU samples with visual poses (error-state EKF) at IMU rate",
                run_fuse);
