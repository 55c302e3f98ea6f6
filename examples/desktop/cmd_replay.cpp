// quadnav replay: enhance -> extract -> stereo VO (-> fusion with imu0) on an EuRoC-format folder
// (real or rendered) or a KITTI odometry folder. Writes DIR/vo_tum.txt (camera-0 poses), DIR/vo_body_tum.txt (body poses),
// DIR/fused_tum.txt, DIR/fused_exposure_tum.txt and DIR/fused_smoothed_tum.txt with an IMU, prints a per-stage timing table
// and, when the folder has ground truth, the ATE of VO and of the fused poses.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <sys/stat.h>

#include "cli.hpp"
#include "experiment_images.hpp"
#include "orb_spread_options.hpp"
#include "quadnav/simd/backend.hpp"

namespace {

const char* const k_usage =
    "usage: quadnav replay FOLDER --out DIR [--agc none|truncated] [--stereo subpixel|rows]\n"
    "                      [--max-frames N] [--features N] [--spread S|orbslam]\n"
    "                      [--spread-by anms|quadtree] [--anms-pool P] [--no-fuse]\n"
    "                      [--imu-scale K] [--init-window S] [--table1] [--json]\n\n"
    "Runs the stereo visual odometry on an EuRoC-format folder (FOLDER/mav0/cam0, cam1 with\n"
    "data.csv, data/*.png and sensor.yaml; any resolution, pinhole-radtan or equidistant, zero\n"
    "distortion allowed): enhance -> ORB on both images -> stereo matching -> tracking.\n"
    "Rigs that are already row-aligned (rendered, rectified data sets) are matched on the raw\n"
    "images; others are rectified (image remap) first on the sub-pixel path.\n"
    "FOLDER may also be a KITTI odometry folder, the data set root (one sequences/NN) or\n"
    "sequences/NN itself: image_0/ (left) and image_1/ (right) %06d.png, calib.txt (P0, P1 of\n"
    "the rectified cameras: a row-aligned rig, body = cam0), times.txt (s) and, as ground\n"
    "truth, ROOT/poses/NN.txt (cam0 poses); it has no IMU, so no fusion. The JSON's \"layout\"\n"
    "says which (euroc or kitti).\n"
    "Writes DIR/vo_tum.txt (raw camera-0 pose per tracked frame, TUM: t tx ty tz qx qy qz qw,\n"
    "the first keyframe is the origin) and DIR/vo_body_tum.txt (the same as body poses, through\n"
    "cam0's T_BS). With FOLDER/mav0/imu0/data.csv it also runs the error-state EKF\n"
    "(fusion/offline.hpp; the densities of --imu-scale; T_imu_cam from cam0/sensor.yaml) on\n"
    "the VO poses and writes DIR/fused_tum.txt (map_T_imu per IMU sample, causal),\n"
    "DIR/fused_exposure_tum.txt (map_T_imu at each VO pose's exposure given the poses up to\n"
    "it: equal latency with VO) and DIR/fused_smoothed_tum.txt (map_T_imu per IMU sample,\n"
    "smoothed over the whole recording by fusion::rts_smooth: offline, every pose used).\n"
    "With ground truth (the first of FOLDER/groundtruth_tum.txt, "
    "mav0/state_groundtruth_estimate0,\n"
    "mocap0, vicon0, leica0 /data.csv; leica0 position only; a tracker's sensor.yaml T_BS places\n"
    "its marker) it prints the ATE (SE(3) alignment) of VO (tracked frames) and of the fused\n"
    "poses (every frame: at exposure where VO has a pose, the causal stream elsewhere; also the\n"
    "causal stream alone, the smoothed trajectory, and VO over the fused frames). Stereo pairs are "
    "matched by timestamp\n"
    "(data.csv: header optional, CRLF, spaces, ns or seconds); grey, RGB and 16-bit PNGs are\n"
    "read; rows of one camera only or with an absent image file are left out and counted in the\n"
    "output.\n\n"
    "  --out DIR       output folder (created if missing)\n"
    "  --agc P         truncated (default: the paper's adaptive gamma correction) or none\n"
    "  --enhance P     the same as --agc\n"
    "  --stereo M      subpixel (default: ORB-SLAM's matcher with sub-pixel patch disparity) or\n"
    "                  rows (rectified keypoints, descriptor only)\n"
    "  --max-frames N  stop after N stereo pairs\n"
    "  --features N    ORB features per image (default 1000, ORB-SLAM's EuRoC setting)\n"
    "{ORB_SPREAD_HELP}"
    "  --no-fuse       skip the fusion even with imu0\n"
    "  --imu-scale K   filter IMU densities: imu0/sensor.yaml's times K; 0 (default) uses\n"
    "                  EuRoC's Kalibr densities x12 white, x4 walks\n"
    "                  (fusion::euroc_effective_noise, as `quadnav fuse`)\n"
    "  --init-window S seconds of IMU for the filter's static initialisation (default 0.25:\n"
    "                  the rendered patrol starts walking at once)\n"
    "  --table1        treat FOLDER as a rendered night patrol and print the image-based\n"
    "                  Table 1 (VO alone and VO + IMU, with and without AGC) as Markdown\n"
    "                  (the same function `quadnav experiment --images` calls); --out unused\n"
    "  --json          print one JSON object instead of the table\n"
    "  --help          this text\n\n"
    "Exit status: 0 on success, 2 on bad arguments or unreadable input (the message names the\n"
    "file and line), 3 if no frame tracked.\n";

void print_ate_json(const char* name, const quadnav_cli::ate_summary& s) {
  if (!s.valid) {
    std::printf(",\"%s\":null", name);
    return;
  }
  std::printf(
      ",\"%s\":{\"pairs\":%zu,\"rmse\":%.6f,\"mean\":%.6f,\"median\":%.6f,\"std\":%.6f,"
      "\"max\":%.6f,\"path_length\":%.4f,\"rmse_percent_of_path\":%.4f}",
      name, s.pairs, s.rmse, s.mean, s.median, s.std, s.max, s.path_length, s.percent_of_path());
}

void print_ate_row(const char* name, const quadnav_cli::ate_summary& s) {
  if (!s.valid) {
    std::printf("%-8s ATE: not available\n", name);
    return;
  }
  std::printf(
      "%-8s ATE (SE3, %zu pairs): rmse %.4f m (%.2f %% of %.2f m), mean %.4f, median %.4f, "
      "std %.4f, max %.4f m\n",
      name, s.pairs, s.rmse, s.percent_of_path(), s.path_length, s.mean, s.median, s.std, s.max);
}

int run_replay(int argc, char** argv) {
  quadnav_cli::args a(argc, argv,
                      {"out", "enhance", "agc", "stereo", "max-frames", "features", "spread",
                       "spread-by", "anms-pool", "imu-scale", "init-window"},
                      {"json", "no-fuse", "table1"});
  quadnav_cli::replay_options o;
  o.max_frames = a.get_int("max-frames", 0, 0, 100000000);
  o.orb.nfeatures = static_cast<int>(a.get_int("features", 1000, 50, 10000));
  o.yaml_scale = a.get_double("imu-scale", 0.0, 0.0, 100.0);
  o.init_window = a.get_double("init-window", 0.25, 0.05, 10.0);
  if (a.ok() && a.positional().size() != 1) a.fail("replay needs exactly one FOLDER");
  if (a.ok() && !a.has("out")) a.fail("replay needs --out DIR");
  o.enhance = a.get("agc", a.get("enhance", "truncated"));
  if (a.ok() && o.enhance != "none" && o.enhance != "truncated")
    a.fail("--agc expects none or truncated, got '" + o.enhance + "'");
  // The spread rule: the extractor's defaults unless a flag says otherwise.
  quadnav_cli::read_orb_spread(a, o.orb);
  const std::string stereo = a.get("stereo", "subpixel");
  if (a.ok() && stereo != "subpixel" && stereo != "rows")
    a.fail("--stereo expects subpixel or rows, got '" + stereo + "'");
  const std::string usage = quadnav_cli::with_orb_spread_help(k_usage);
  const int h = quadnav_cli::handle_help_and_errors(a, usage.c_str());
  if (h >= 0) return h;
  o.folder = a.positional()[0];
  o.stereo =
      stereo == "rows" ? quadnav::vo::stereo_method::rows : quadnav::vo::stereo_method::subpixel;
  o.fuse = !a.flag("no-fuse");
  const bool json = a.flag("json");
  const std::string out_dir = a.get("out");
  if (a.flag("table1")) {
    quadnav_cli::image_experiment_options eo;
    eo.folder = o.folder;
    eo.features = o.orb.nfeatures;
    std::string err;
    const std::string md = quadnav_cli::run_image_experiment(eo, err);
    if (md.empty()) {
      std::fprintf(stderr, "error: %s\n", err.c_str());
      return 2;
    }
    std::fputs(md.c_str(), stdout);
    return 0;
  }

  quadnav_cli::replay_result r;
  std::string err;
  if (!quadnav_cli::run_replay_pipeline(o, r, err)) {
    std::fprintf(stderr, "error: %s\n", err.c_str());
    return 2;
  }
  ::mkdir(out_dir.c_str(), 0755);
  quadnav::metrics::error_text et;
  const std::string vo_path = out_dir + "/vo_tum.txt", body_path = out_dir + "/vo_body_tum.txt";
  if (!quadnav::metrics::write_tum(vo_path, r.vo_cam0,
                                   "t tx ty tz qx qy qz qw (camera 0, quadnav replay)", &et)
           .ok() ||
      !quadnav::metrics::write_tum(body_path, r.vo_body,
                                   "t tx ty tz qx qy qz qw (body, quadnav replay)", &et)
           .ok()) {
    std::fprintf(stderr, "error: cannot write into %s\n", out_dir.c_str());
    return 2;
  }
  if (!r.fused.poses.empty() &&
      !quadnav::metrics::write_tum(out_dir + "/fused_tum.txt", r.fused,
                                   "t tx ty tz qx qy qz qw (quadnav replay: map_T_imu)", &et)
           .ok()) {
    std::fprintf(stderr, "error: cannot write %s/fused_tum.txt\n", out_dir.c_str());
    return 2;
  }
  if (!r.fused_exposure.poses.empty() &&
      !quadnav::metrics::write_tum(
           out_dir + "/fused_exposure_tum.txt", r.fused_exposure,
           "t tx ty tz qx qy qz qw (quadnav replay: map_T_imu at each VO pose's "
           "exposure, given the poses up to it)",
           &et)
           .ok()) {
    std::fprintf(stderr, "error: cannot write %s/fused_exposure_tum.txt\n", out_dir.c_str());
    return 2;
  }
  if (!r.fused_smoothed.poses.empty() &&
      !quadnav::metrics::write_tum(
           out_dir + "/fused_smoothed_tum.txt", r.fused_smoothed,
           "t tx ty tz qx qy qz qw (quadnav replay: map_T_imu smoothed over "
           "the whole recording)",
           &et)
           .ok()) {
    std::fprintf(stderr, "error: cannot write %s/fused_smoothed_tum.txt\n", out_dir.c_str());
    return 2;
  }
  const char* method = quadnav::vo::to_string(o.stereo);
  const quadnav_cli::orb_spread_text sp = quadnav_cli::describe_orb_spread(o.orb);
  if (json) {
    std::printf(
        "{\"folder\":\"%s\",\"layout\":\"%s\",\"out\":\"%s\",\"enhance\":\"%s\",\"stereo\":\"%s\","
        "\"spread\":%s,\"spread_by\":\"%s\","
        "\"anms_pool\":%s,\"row_aligned\":%s,\"remapped\":%s,\"backend\":\"%s\","
        "\"width\":%d,\"height\":%d,\"frames\":%zu,\"tracked\":%zu,\"tracked_share\":%.4f,"
        "\"lost\":%zu,\"skipped\":%zu,\"keyframes_inserted\":%zu,\"relocalized\":%zu,"
        "\"reinitialized\":%zu,\"mean_inliers\":%.1f,\"fusion\":\"%s\",\"fused_poses\":%zu,"
        "\"input\":{\"cam0_rows\":%zu,\"cam1_rows\":%zu,\"pairs\":%zu,\"only_cam0\":%zu,"
        "\"only_cam1\":%zu,\"missing_files\":%zu,\"duplicates\":%zu,\"unreadable\":%zu,"
        "\"bad_size\":%zu},\"before_init\":%zu,\"tracked_share_after_init\":%.4f,"
        "\"gt_position_only\":%s",
        o.folder.c_str(), r.layout.c_str(), vo_path.c_str(), o.enhance.c_str(), method,
        sp.share_json.c_str(), sp.rule, sp.pool.c_str(), r.row_aligned ? "true" : "false",
        r.remapped ? "true" : "false", quadnav::simd::best_backend_name(), r.width, r.height,
        r.frames, r.tracked, r.tracked_share(), r.lost, r.skipped, r.keyframes, r.relocalized,
        r.reinitialized, r.mean_inliers, r.fusion_state.c_str(), r.fused.poses.size(),
        r.input.cam0_rows, r.input.cam1_rows, r.input.pairs, r.input.only_cam0, r.input.only_cam1,
        r.input.missing_files, r.input.duplicates, r.unreadable, r.bad_size, r.before_init,
        r.tracked_share_after_init(), r.gt_position_only ? "true" : "false");
    print_ate_json("vo_ate", r.vo_ate);
    print_ate_json("fused_ate", r.fused_ate);
    print_ate_json("fused_ate_causal", r.fused_ate_causal);
    print_ate_json("vo_ate_fused_frames", r.vo_ate_fused_frames);
    print_ate_json("fused_ate_smoothed", r.fused_ate_smoothed);
    // smoothed over VO on the same frames: below 1 when the IMU improves on the VO's trajectory
    if (r.fused_ate_smoothed.valid && r.vo_ate_fused_frames.valid &&
        r.vo_ate_fused_frames.rmse > 0.0)
      std::printf(",\"smoothed_over_vo\":%.4f",
                  r.fused_ate_smoothed.rmse / r.vo_ate_fused_frames.rmse);
    else
      std::printf(",\"smoothed_over_vo\":null");
    if (r.fusion.ran) {
      const auto& c = r.fusion;
      std::printf(
          ",\"fusion_counts\":{\"still_start\":%s,\"poses\":%zu,\"accepted\":%zu,\"rejected\":%zu,"
          "\"voting\":%zu,\"reanchors\":%zu,\"recoveries\":%zu,\"resets\":%zu,\"refused\":%zu,"
          "\"exposure_poses\":%zu}",
          c.still_start ? "true" : "false", c.poses, c.accepted, c.rejected, c.voting, c.reanchors,
          c.recoveries, c.resets, c.refused, r.fused_exposure.poses.size());
    } else {
      std::printf(",\"fusion_counts\":null");
    }
    std::printf(",\"stages_ms\":{");
    for (std::size_t i = 0; i < r.stages.size(); ++i) {
      const auto& s = r.stages[i];
      std::printf("%s\"%s\":{\"mean\":%.4f,\"median\":%.4f,\"p95\":%.4f,\"max\":%.4f}",
                  i ? "," : "", s.name.c_str(), s.mean(), s.pct(0.5), s.pct(0.95), s.pct(1.0));
    }
    std::printf("}}\n");
  } else {
    std::printf("replay %s: %dx%d, enhance %s, ORB spread %s by %s%s, stereo %s (%s), backend %s\n",
                o.folder.c_str(), r.width, r.height, o.enhance.c_str(), sp.share.c_str(), sp.rule,
                sp.pool_words.c_str(), method,
                r.remapped ? "images rectified"
                           : (r.row_aligned ? "row-aligned rig" : "keypoints rectified"),
                quadnav::simd::best_backend_name());
    std::printf(
        "frames %zu, tracked %zu (%.1f %%), lost %zu, skipped %zu, keyframes %zu, "
        "relocalised %zu, re-initialised %zu, mean inliers %.1f\n",
        r.frames, r.tracked, 100.0 * r.tracked_share(), r.lost, r.skipped, r.keyframes,
        r.relocalized, r.reinitialized, r.mean_inliers);
    if (r.before_init > 0)
      std::printf("%zu frames before the first map (counted as lost); %.1f %% tracked from it on\n",
                  r.before_init, 100.0 * r.tracked_share_after_init());
    if (r.layout == "kitti")
      std::printf("input (kitti layout): times.txt %zu frames, %zu stereo pairs; left out: ",
                  r.input.cam0_rows, r.input.pairs);
    else
      std::printf(
          "input: cam0/data.csv %zu rows, cam1/data.csv %zu rows, %zu stereo pairs; left out: "
          "%zu cam0-only, %zu cam1-only, ",
          r.input.cam0_rows, r.input.cam1_rows, r.input.pairs, r.input.only_cam0,
          r.input.only_cam1);
    std::printf(
        "%zu with an absent file%s%s, %zu duplicate stamps, %zu undecodable, %zu of another size\n",
        r.input.missing_files, r.input.first_missing.empty() ? "" : " (first: ",
        r.input.first_missing.empty() ? "" : (r.input.first_missing + ")").c_str(),
        r.input.duplicates, r.unreadable, r.bad_size);
    std::printf("%-32s %9s %9s %9s %9s\n", "stage (ms per frame)", "mean", "median", "p95", "max");
    for (const auto& s : r.stages)
      std::printf("%-32s %9.3f %9.3f %9.3f %9.3f\n", s.name.c_str(), s.mean(), s.pct(0.5),
                  s.pct(0.95), s.pct(1.0));
    std::printf("wrote %s and %s (%zu poses); fusion: %s", vo_path.c_str(), body_path.c_str(),
                r.vo_cam0.poses.size(), r.fusion_state.c_str());
    if (!r.fused.poses.empty())
      std::printf(", wrote %s/fused_tum.txt (%zu poses)", out_dir.c_str(), r.fused.poses.size());
    if (!r.fused_exposure.poses.empty())
      std::printf(" and fused_exposure_tum.txt (%zu)", r.fused_exposure.poses.size());
    if (!r.fused_smoothed.poses.empty())
      std::printf(" and fused_smoothed_tum.txt (%zu)", r.fused_smoothed.poses.size());
    std::printf("\n");
    if (r.fusion.ran) {
      const auto& c = r.fusion;
      std::printf(
          "filter: %s start; poses %zu: accepted %zu, gated out %zu, voting %zu, re-anchors %zu, "
          "recoveries %zu, resets %zu, refused %zu\n",
          c.still_start ? "still" : "moving", c.poses, c.accepted, c.rejected, c.voting,
          c.reanchors, c.recoveries, c.resets, c.refused);
    }
    if (!r.ground_truth.empty()) {
      std::printf(
          "ground truth: %s%s\n", r.ground_truth.c_str(),
          r.gt_position_only ? " (position only: the rotation part of the ATE is not used)" : "");
      print_ate_row("VO", r.vo_ate);
      print_ate_row("fused", r.fused_ate);
      print_ate_row("causal", r.fused_ate_causal);
      print_ate_row("smoothed", r.fused_ate_smoothed);
      if (r.vo_ate_fused_frames.valid && r.fused_ate.valid &&
          r.vo_ate_fused_frames.pairs != r.vo_ate.pairs)
        print_ate_row("VO@fused", r.vo_ate_fused_frames);
    }
  }
  return r.tracked > 0 ? 0 : 3;
}

}  // namespace

QUADNAV_COMMAND("replay",
                "stereo visual odometry (+ IMU fusion) on an EuRoC or KITTI folder; TUM poses, ATE",
                run_replay);
