// quadnav replay: enhance -> extract -> stereo VO on an EuRoC-format folder (real or rendered).
// Writes DIR/vo_tum.txt (camera-0 poses, TUM format) and prints a per-stage timing table.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics (Eigen)
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "cli.hpp"
#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/simd/backend.hpp"
#include "quadnav/vo/frontend.hpp"
#include "quadnav/vo/tracker.hpp"
#if __has_include("quadnav/fusion/offline.hpp")
#include "quadnav/fusion/offline.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#define QUADNAV_REPLAY_HAS_FUSION 1
#else
#define QUADNAV_REPLAY_HAS_FUSION 0
#endif

namespace {

const char* const k_usage =
    "usage: quadnav replay FOLDER --out DIR [--enhance none|truncated] [--max-frames N]\n"
    "                      [--features N] [--json]\n\n"
    "Runs the stereo visual odometry on an EuRoC-format folder (FOLDER/mav0/cam0, cam1 with\n"
    "data.csv, data/*.png and sensor.yaml; any resolution, pinhole-radtan or equidistant):\n"
    "enhance -> ORB on both images -> keypoint rectification -> row stereo matching -> tracking.\n"
    "Writes DIR/vo_tum.txt: the raw camera-0 pose per tracked frame (TUM: t tx ty tz qx qy qz qw,\n"
    "the first keyframe is the origin). With FOLDER/mav0/imu0/data.csv it also runs the error-state\n"
    "EKF (fusion/offline.hpp, default densities inflated as `quadnav fuse` does, T_imu_cam from\n"
    "cam0/sensor.yaml) on the VO poses and writes DIR/fused_tum.txt (map_T_imu per IMU sample).\n\n"
    "  --out DIR       output folder (created if missing)\n"
    "  --enhance P     none (default) or truncated (the paper's adaptive gamma correction)\n"
    "  --max-frames N  stop after N stereo pairs\n"
    "  --features N    ORB features per image (default 1000, ORB-SLAM's EuRoC setting)\n"
    "  --json          print one JSON object instead of the table\n"
    "  --help          this text\n\n"
    "Exit status: 0 on success, 2 on bad arguments or unreadable input, 3 if no frame tracked.\n";

struct stage_stats {
  const char* name;
  std::vector<double> ms;
  double mean() const {
    double s = 0;
    for (double v : ms) s += v;
    return ms.empty() ? 0.0 : s / static_cast<double>(ms.size());
  }
  double pct(double q) const {
    if (ms.empty()) return 0.0;
    std::vector<double> v = ms;
    std::sort(v.begin(), v.end());
    const auto i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
    return v[std::min(i, v.size() - 1)];
  }
};

quadnav::const_gray8_view view_of(const cv::Mat& m) {
  return quadnav::const_gray8_view(m.ptr<std::uint8_t>(), m.cols, m.rows,
                                   static_cast<std::ptrdiff_t>(m.step));
}

struct frame_entry {
  std::string stamp;
  double t;
};

template <class Enhancement>
int replay(const std::string& folder, const std::string& out_dir, const char* enhance_name,
           long max_frames, int nfeatures, bool json) {
  using namespace quadnav;
  const std::string mav0 = folder + "/mav0";
  std::string diag;
  auto calib = camera::read_euroc_stereo(mav0, &diag);
  if (!calib) {
    std::fprintf(stderr, "error: %s: %s %s\n", mav0.c_str(), calib.error().message(), diag.c_str());
    return 2;
  }
  auto rect = camera::stereo_rectify(*calib);
  if (!rect) {
    std::fprintf(stderr, "error: rectification: %s\n", rect.error().message());
    return 2;
  }
  std::vector<frame_entry> frames;
  {
    std::ifstream csv(mav0 + "/cam0/data.csv");
    if (!csv) {
      std::fprintf(stderr, "error: cannot read %s/cam0/data.csv\n", mav0.c_str());
      return 2;
    }
    std::string line;
    while (std::getline(csv, line)) {
      if (line.empty() || line[0] == '#') continue;
      const auto comma = line.find(',');
      const std::string stamp = line.substr(0, comma);
      char* end = nullptr;
      const double ns = std::strtod(stamp.c_str(), &end);
      if (stamp.empty() || *end != '\0') continue;
      frames.push_back({stamp, ns * 1e-9});
    }
  }
  if (frames.empty()) {
    std::fprintf(stderr, "error: no frames listed in %s/cam0/data.csv\n", mav0.c_str());
    return 2;
  }
  features::orb_params op;
  op.nfeatures = nfeatures;
  vo::stereo_frontend<Enhancement> fe(*calib, *rect, op);
  if (!fe.prepare(rect->width, rect->height).ok()) {
    std::fprintf(stderr, "error: bad frame size or ORB settings\n");
    return 2;
  }
  vo::stereo_tracker tr(fe.camera());
  if (!tr.init_status().ok()) {
    std::fprintf(stderr, "error: %s\n", tr.init_status().message());
    return 2;
  }
  stage_stats st[] = {{"extract left (incl. enhance)", {}}, {"extract right (incl. enhance)", {}},
                      {"enhance (both, in extract)", {}}, {"rectify keypoints", {}},
                      {"stereo match", {}},           {"track: match", {}},
                      {"track: ransac", {}},          {"track: refine", {}},
                      {"track: map", {}},             {"total per frame", {}}};
  metrics::trajectory traj;
  std::size_t used = 0, tracked = 0, lost = 0, skipped = 0, kf = 0, reloc = 0, reinit = 0;
  double inl = 0;
  const Eigen::Matrix3d rect_R_cam0_t = rect->rect0_R_cam0;  // world_T_cam0 = world_T_rect * rect_R_cam0
  for (const frame_entry& f : frames) {
    if (max_frames > 0 && static_cast<long>(used) >= max_frames) break;
    const cv::Mat l = cv::imread(mav0 + "/cam0/data/" + f.stamp + ".png", cv::IMREAD_GRAYSCALE);
    const cv::Mat r = cv::imread(mav0 + "/cam1/data/" + f.stamp + ".png", cv::IMREAD_GRAYSCALE);
    if (l.empty() || r.empty() || l.cols != rect->width || l.rows != rect->height ||
        r.cols != l.cols || r.rows != l.rows) {
      ++skipped;  // a missing or odd-sized pair (the EuRoC micro set lacks 4 cam1 files)
      continue;
    }
    auto feats = fe.process(view_of(l), view_of(r));
    if (!feats) {
      ++skipped;
      continue;
    }
    auto res = tr.track(f.t, *feats);
    if (!res) {
      ++skipped;
      continue;
    }
    ++used;
    const auto& ft = fe.last_times();
    const auto& tt = res->times;
    const double v[] = {ft.extract_left, ft.extract_right, ft.enhance, ft.rectify, ft.stereo,
                        tt.match, tt.ransac, tt.refine, tt.map, ft.total + tt.total};
    for (std::size_t i = 0; i < 10; ++i) st[i].ms.push_back(v[i]);
    kf += res->keyframe_inserted ? 1u : 0u;
    reloc += res->event == vo::track_event::relocalized ? 1u : 0u;
    reinit += res->event == vo::track_event::reinitialized ? 1u : 0u;
    if (res->state != vo::tracking_state::tracking) {
      ++lost;
      continue;
    }
    ++tracked;
    inl += static_cast<double>(res->inliers);
    Eigen::Isometry3d world_T_cam0 = res->world_T_cam;
    world_T_cam0.linear() = res->world_T_cam.linear() * rect_R_cam0_t;
    metrics::stamped_pose sp;
    sp.t = f.t;
    sp.p = world_T_cam0.translation();
    sp.q = Eigen::Quaterniond(world_T_cam0.linear()).normalized();
    traj.poses.push_back(sp);
  }
  ::mkdir(out_dir.c_str(), 0755);
  const std::string out_path = out_dir + "/vo_tum.txt";
  metrics::error_text err;
  if (!metrics::write_tum(out_path, traj, "t tx ty tz qx qy qz qw (camera 0, quadnav replay)", &err).ok()) {
    std::fprintf(stderr, "error: cannot write %s\n", out_path.c_str());
    return 2;
  }
  // Fusion with the IMU, when the folder has one (and the fusion module is built in).
  std::size_t fused_count = 0;
  const char* fusion_state = "no imu0";
#if QUADNAV_REPLAY_HAS_FUSION
  {
    const std::string imu_path = mav0 + "/imu0/data.csv";
    std::vector<imu::imu_sample<double>> imu_samples;
    if (imu::read_euroc_imu_csv(imu_path.c_str(), imu_samples).ok()) {
      fusion::eskf_params<double> params;
      params.imu = imu::noise_densities<double>{}.scaled(6.0, 2.0);
      params.imu_T_cam.q = Eigen::Quaterniond(calib->cam0.body_T_cam.linear()).normalized();
      params.imu_T_cam.p = calib->cam0.body_T_cam.translation();
      std::vector<fusion::timed_pose> poses;
      for (const auto& sp : traj.poses) {
        fusion::timed_pose z;
        z.t_meas = z.t_arrival = sp.t;
        z.q = sp.q;
        z.p = sp.p;
        poses.push_back(z);
      }
      std::vector<fusion::fused_sample> fused;
      fusion::offline_summary sum;
      if (fusion::run_offline(imu_samples, poses, params, {}, fused, sum).ok()) {
        metrics::trajectory ft;
        for (const auto& f : fused) {
          metrics::stamped_pose sp;
          sp.t = static_cast<double>(f.t_ns) * 1e-9;
          sp.p = f.p;
          sp.q = f.q;
          ft.poses.push_back(sp);
        }
        const std::string fused_path = out_dir + "/fused_tum.txt";
        if (metrics::write_tum(fused_path, ft, "t tx ty tz qx qy qz qw (quadnav replay: map_T_imu)", &err).ok()) {
          fused_count = ft.poses.size();
          fusion_state = "fused";
        } else {
          fusion_state = "cannot write fused_tum.txt";
        }
      } else {
        fusion_state = "fusion failed (too little IMU data or no still start)";
      }
    }
  }
#else
  fusion_state = "fusion module not built in";
#endif
  const double mean_inliers = tracked ? inl / static_cast<double>(tracked) : 0.0;
  if (json) {
    std::printf("{\"folder\":\"%s\",\"out\":\"%s\",\"enhance\":\"%s\",\"backend\":\"%s\","
                "\"width\":%d,\"height\":%d,\"frames\":%zu,\"tracked\":%zu,\"lost\":%zu,"
                "\"skipped\":%zu,\"keyframes_inserted\":%zu,\"relocalized\":%zu,"
                "\"reinitialized\":%zu,\"mean_inliers\":%.1f,\"fusion\":\"%s\",\"fused_poses\":%zu,"
                "\"stages_ms\":{",
                folder.c_str(), out_path.c_str(), enhance_name, simd::best_backend_name(),
                rect->width, rect->height, used, tracked, lost, skipped, kf, reloc, reinit,
                mean_inliers, fusion_state, fused_count);
    for (std::size_t i = 0; i < 10; ++i) {
      std::printf("%s\"%s\":{\"mean\":%.4f,\"median\":%.4f,\"p95\":%.4f,\"max\":%.4f}",
                  i ? "," : "", st[i].name, st[i].mean(), st[i].pct(0.5), st[i].pct(0.95),
                  st[i].pct(1.0));
    }
    std::printf("}}\n");
  } else {
    std::printf("replay %s: %dx%d, enhance %s, backend %s\n", folder.c_str(), rect->width,
                rect->height, enhance_name, simd::best_backend_name());
    std::printf("frames %zu, tracked %zu, lost %zu, skipped %zu, keyframes %zu, relocalised %zu, "
                "re-initialised %zu, mean inliers %.1f\n",
                used, tracked, lost, skipped, kf, reloc, reinit, mean_inliers);
    std::printf("%-32s %9s %9s %9s %9s\n", "stage (ms per frame)", "mean", "median", "p95", "max");
    for (const auto& s : st)
      std::printf("%-32s %9.3f %9.3f %9.3f %9.3f\n", s.name, s.mean(), s.pct(0.5), s.pct(0.95),
                  s.pct(1.0));
    std::printf("wrote %s (%zu poses); fusion: %s", out_path.c_str(), traj.poses.size(), fusion_state);
    if (fused_count > 0) std::printf(", wrote %s/fused_tum.txt (%zu poses)", out_dir.c_str(), fused_count);
    std::printf("\n");
  }
  return tracked > 0 ? 0 : 3;
}

int run_replay(int argc, char** argv) {
  quadnav_cli::args a(argc, argv, {"out", "enhance", "max-frames", "features"}, {"json"});
  const long max_frames = a.get_int("max-frames", 0, 0, 100000000);
  const long nfeat = a.get_int("features", 1000, 50, 10000);
  if (a.ok() && a.positional().size() != 1) a.fail("replay needs exactly one FOLDER");
  if (a.ok() && !a.has("out")) a.fail("replay needs --out DIR");
  const std::string enhance = a.get("enhance", "none");
  if (a.ok() && enhance != "none" && enhance != "truncated")
    a.fail("--enhance expects none or truncated, got '" + enhance + "'");
  const int h = quadnav_cli::handle_help_and_errors(a, k_usage);
  if (h >= 0) return h;
  const std::string folder = a.positional()[0];
  if (enhance == "truncated")
    return replay<quadnav::image::truncated_agc>(folder, a.get("out"), "truncated", max_frames,
                                                 static_cast<int>(nfeat), a.flag("json"));
  return replay<quadnav::image::no_enhancement>(folder, a.get("out"), "none", max_frames,
                                                static_cast<int>(nfeat), a.flag("json"));
}

}  // namespace

QUADNAV_COMMAND("replay", "stereo visual odometry on an EuRoC-format folder (writes TUM poses)",
                run_replay);
