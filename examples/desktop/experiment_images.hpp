// The image pipeline of the desktop tools, shared by `quadnav replay` and the image-based
// Table 1 of `quadnav experiment --images`:
//  - run_replay_pipeline(): enhance -> ORB x2 -> stereo match -> VO tracking on an EuRoC-format
//    folder, then (with imu0) the fusion module's offline error-state EKF, then (with ground
//    truth in the folder) the ATE of VO and of the fused poses against it;
//  - run_image_experiment(): renders (or takes) the night patrol and returns a Markdown section
//    with Table 1-style rows for VO alone and VO + IMU, with and without AGC, followed by the
//    path tracker driven by each (image_tracking_table);
//  - run_image_track() / image_tracking_table(): the closed loop of sim/loop/image_loop.hpp
//    (the Go1 rendered in the patrol hall, steered on the VO pose alone or fused with its IMU),
//    for `quadnav track --images` and part (c) of `quadnav experiment --images`.
// Tool code: allocates freely (the per-frame library calls inside do not).
#pragma once
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics (Eigen)

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "cli.hpp"
#include "hall_textures.hpp"
#include "replay_input.hpp"
#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/euroc_folder.hpp"
#include "quadnav/camera/kitti_folder.hpp"
#include "quadnav/sim/loop/fused_localiser.hpp"
#include "quadnav/sim/loop/image_loop.hpp"
#include "quadnav/render/scene.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/robot.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/metrics/trajectory_error.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/vo/frontend.hpp"
#include "quadnav/vo/tracker.hpp"
#if __has_include("quadnav/fusion/offline.hpp")
#include "quadnav/fusion/offline.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#define QUADNAV_IMAGES_HAS_FUSION 1
#else
#define QUADNAV_IMAGES_HAS_FUSION 0
#endif

namespace quadnav_cli {

/// Settings of one replay.
struct replay_options {
  std::string folder;                 ///< EuRoC-format folder (FOLDER/mav0/...)
  std::string enhance = "truncated";  ///< none or truncated (the paper's AGC)
  quadnav::vo::stereo_method stereo = quadnav::vo::stereo_method::subpixel;
  long max_frames = 0;  ///< 0: all
  /// The ORB extractor's settings, the features per image and the spread rule among them
  /// (the defaults are the extractor's).
  quadnav::features::orb_params orb{};
  bool fuse = true;  ///< run the offline ESKF when imu0 exists
  /// IMU densities of the filter: imu0/sensor.yaml's times `yaml_scale` when that file exists
  /// and yaml_scale > 0, else the module defaults inflated 6x (white) / 2x (walks) as
  /// `quadnav fuse` does.
  double yaml_scale = 0.0;
  double init_window = 0.25;  ///< s of IMU for the filter's static initialisation
  bool evaluate = true;       ///< ATE against the folder's ground truth when present
};

/// Per-stage timing of a replay (milliseconds per frame).
struct stage_stats {
  std::string name;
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

/// ATE statistics of one trajectory against the ground truth (SE(3) alignment).
struct ate_summary {
  bool valid = false;
  std::size_t pairs = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, max = 0;  ///< m
  double path_length = 0;                                   ///< m, matched ground truth
  double percent_of_path() const { return path_length > 0 ? 100.0 * rmse / path_length : 0.0; }
};

/// Everything a replay produced.
struct replay_result {
  int width = 0, height = 0;
  bool row_aligned = false, remapped = false;
  std::size_t frames = 0, tracked = 0, lost = 0, skipped = 0, keyframes = 0, relocalized = 0,
              reinitialized = 0;
  /// The input's leftovers (replay_input.hpp, camera/euroc_folder.hpp): data.csv rows of one
  /// camera only or with an absent file (never processed), and listed pairs whose image could
  /// not be decoded or had another size than sensor.yaml's (counted in `skipped` too).
  quadnav::camera::euroc_pair_report input{};
  std::size_t unreadable = 0, bad_size = 0;
  /// Frames before the first map (black or featureless start; counted in `lost` too).
  std::size_t before_init = 0;
  bool gt_position_only = false;  ///< the ground truth has no orientation (leica0)
  double mean_inliers = 0;
  quadnav::metrics::trajectory vo_cam0;  ///< world_T_cam0 per tracked frame
  quadnav::metrics::trajectory vo_body;  ///< world_T_body = world_T_cam0 * cam0_T_body
  quadnav::metrics::trajectory fused;    ///< map_T_imu per IMU sample (empty without imu0)
  /// map_T_imu at each VO pose's exposure time given every pose up to it, read when the pose
  /// arrived (fusion::run_offline's `at_exposure`): the estimate at equal latency with the VO.
  /// One per pose the filter gave an estimate for (none before its start).
  quadnav::metrics::trajectory fused_exposure;
  /// map_T_imu per IMU sample, smoothed over the whole recording (fusion::run_offline's
  /// `smoothed`: each sample uses the poses after it too; an offline estimate).
  quadnav::metrics::trajectory fused_smoothed;
  std::string fusion_state = "not run";
  /// The filter's counters (fusion::offline_summary) of the run, when it ran.
  struct fusion_counts {
    bool ran = false, still_start = false;
    std::size_t poses = 0, accepted = 0, rejected = 0, voting = 0, reanchors = 0, recoveries = 0,
                resets = 0, refused = 0;
  } fusion{};
  std::vector<stage_stats> stages;
  std::vector<double> frame_times;  ///< every processed frame (tracked or not)
  std::string ground_truth;         ///< the file used for the evaluation ("" when none)
  std::string layout;  ///< "euroc" (mav0/) or "kitti" (sequences/NN/image_0, calib.txt)
  /// vo_ate: VO body poses, tracked frames. fused_ate: the fused estimate at every frame time
  /// it exists, at equal latency with the VO (`fused_exposure` at the frames with a VO pose,
  /// the causal stream's sample at the others, e.g. frames VO lost). fused_ate_causal: the
  /// causal stream's sample at every frame time (at a tracked frame, the prediction from the
  /// previous poses: that frame's own pose reaches the filter just after it).
  /// vo_ate_fused_frames: VO over the frames fused_ate has that VO tracked (the like-for-like
  /// comparison when the fusion starts late). fused_ate_smoothed: the smoothed trajectory at
  /// the frame times fused_ate_causal has.
  ate_summary vo_ate, fused_ate, fused_ate_causal, vo_ate_fused_frames, fused_ate_smoothed;
  double tracked_share() const {
    return frames ? static_cast<double>(tracked) / static_cast<double>(frames) : 0.0;
  }
  /// The tracked share of the frames from the first map on.
  double tracked_share_after_init() const {
    return frames > before_init
               ? static_cast<double>(tracked) / static_cast<double>(frames - before_init)
               : 0.0;
  }
};

namespace images_detail {

inline bool file_exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

inline ate_summary ate_of(const quadnav::metrics::trajectory& est,
                          const quadnav::metrics::trajectory& gt) {
  ate_summary s;
  if (est.poses.size() < 3) return s;
  quadnav::metrics::ate_options o;
  o.alignment = quadnav::metrics::alignment_method::se3;
  auto r = quadnav::metrics::compute_ate(est, gt, o);
  if (!r) return s;
  s.valid = true;
  s.pairs = r->data.pairs.size();
  s.rmse = r->translation.rmse;
  s.mean = r->translation.mean;
  s.median = r->translation.median;
  s.std = r->translation.std;
  s.max = r->translation.max;
  s.path_length = r->gt_path_length;
  return s;
}

/// Ground truth of the folder: groundtruth_tum.txt (quadnav render) or the EuRoC state csv.
inline bool read_ground_truth(const std::string& folder, quadnav::metrics::trajectory& gt,
                              std::string& which) {
  const std::string tum = folder + "/groundtruth_tum.txt";
  const std::string csv = folder + "/mav0/state_groundtruth_estimate0/data.csv";
  if (file_exists(tum)) {
    auto r = quadnav::metrics::read_tum(tum);
    if (r) {
      gt = std::move(*r);
      which = tum;
      return true;
    }
  }
  if (file_exists(csv)) {
    auto r = quadnav::metrics::read_euroc_csv(csv);
    if (r) {
      gt = std::move(*r);
      which = csv;
      return true;
    }
  }
  return false;
}

/// One stereo frame of the replay's input, whatever the layout.
struct stereo_frame {
  double t = 0.0;  ///< s
  std::string left, right;
};

/// The input of a replay: the raw stereo calibration, the frames in time order, the ground
/// truth (when evaluated) and where the image size comes from (for the messages).
struct replay_source {
  quadnav::camera::stereo_calibration calib;
  std::vector<stereo_frame> frames;
  ground_truth gt;
  std::string size_source = "sensor.yaml's resolution";
};

/// An EuRoC-format folder: mav0/cam0, cam1 sensor.yaml, data.csv; the ground truth of
/// read_any_ground_truth.
inline bool open_euroc(const replay_options& opt, replay_source& src, replay_result& res,
                       std::string& err) {
  using namespace quadnav;
  const std::string mav0 = opt.folder + "/mav0";
  std::string diag;
  auto calib = camera::read_euroc_stereo(mav0, &diag);
  if (!calib) {
    err = mav0 + ": " + calib.error().message() + " " + diag;
    return false;
  }
  if (calib->cam1.width != calib->cam0.width || calib->cam1.height != calib->cam0.height) {
    err = mav0 + "/cam1/sensor.yaml: resolution " + std::to_string(calib->cam1.width) + "x" +
          std::to_string(calib->cam1.height) + " differs from cam0's " +
          std::to_string(calib->cam0.width) + "x" + std::to_string(calib->cam0.height) +
          " (the stereo front end needs one image size)";
    return false;
  }
  src.calib = *calib;
  std::string list_diag;
  auto listed = camera::list_euroc_stereo_pairs(mav0, &res.input, &list_diag);
  if (!listed) {
    err = list_diag.empty() ? mav0 + ": " + listed.error().message() : list_diag;
    return false;
  }
  for (const camera::euroc_stereo_pair& p : *listed)
    src.frames.push_back({static_cast<double>(p.timestamp_ns) * 1e-9, p.left, p.right});
  // A malformed ground truth is an input error too (found before the long run).
  return !opt.evaluate || read_any_ground_truth(opt.folder, src.gt, err);
}

/// A KITTI odometry folder (camera/kitti_folder.hpp): the data set root or sequences/NN. The
/// image size is the first left image's; the ground truth poses/NN.txt is of cam0 (the body).
inline bool open_kitti(const replay_options& opt, replay_source& src, replay_result& res,
                       std::string& err) {
  using namespace quadnav;
  std::string diag;
  const auto fail = [&](const std::string& fallback) {
    err = diag.empty() ? fallback : diag;
    return false;
  };
  auto seq = camera::find_kitti_sequence(opt.folder, &diag);
  if (!seq) return fail(opt.folder + ": " + seq.error().message());
  camera::kitti_frame_report rep;
  auto frames = camera::list_kitti_frames(seq->sequence_dir, &rep, &diag);
  if (!frames) return fail(seq->sequence_dir + ": " + frames.error().message());
  res.input.cam0_rows = res.input.cam1_rows = rep.times;
  res.input.pairs = rep.frames;
  res.input.missing_files = rep.missing_files;
  res.input.first_missing = rep.first_missing;
  for (const camera::kitti_frame& f : *frames) src.frames.push_back({f.t, f.left, f.right});
  cv::Mat first;
  depth_state ds;
  std::string why;
  if (!load_gray8(frames->front().left, first, ds, why)) {
    err = why;
    return false;
  }
  auto calib =
      camera::read_kitti_calib(seq->sequence_dir + "/calib.txt", first.cols, first.rows, &diag);
  if (!calib) return fail(seq->sequence_dir + "/calib.txt: " + calib.error().message());
  src.calib = *calib;
  src.size_source = "the first image's size";
  if (opt.evaluate && !seq->poses.empty()) {
    auto times = camera::read_kitti_times(seq->sequence_dir + "/times.txt", &diag);
    if (!times) return fail(seq->sequence_dir + "/times.txt: " + times.error().message());
    auto gt = camera::read_kitti_ground_truth(seq->poses, *times, &diag);
    if (!gt) return fail(seq->poses + ": " + gt.error().message());
    src.gt.traj = std::move(*gt);
    src.gt.file = seq->poses;
  }
  return true;
}

template <class Enhancement>
bool replay_with(const replay_options& opt, replay_result& res, std::string& err) {
  using namespace quadnav;
  const std::string mav0 = opt.folder + "/mav0";
  // KITTI's layout when the folder has it and no mav0/; EuRoC's otherwise (its messages name
  // what is missing).
  const bool kitti = !file_exists(mav0) && camera::is_kitti_folder(opt.folder);
  res.layout = kitti ? "kitti" : "euroc";
  replay_source src;
  if (!(kitti ? open_kitti(opt, src, res, err) : open_euroc(opt, src, res, err))) return false;
  const camera::stereo_calibration& calib = src.calib;
  const ground_truth& gt_in = src.gt;
  auto rect = camera::stereo_rectify(calib);
  if (!rect) {
    err = std::string("rectification: ") + rect.error().message();
    return false;
  }
  vo::frontend_params fp;
  fp.orb = opt.orb;
  fp.method = opt.stereo;
  vo::stereo_frontend<Enhancement> fe(calib, *rect, fp);
  const int raw_w = calib.cam0.width, raw_h = calib.cam0.height;
  if (!fe.prepare(raw_w, raw_h).ok()) {
    err = "bad frame size or ORB settings";
    return false;
  }
  vo::stereo_tracker tr(fe.camera());
  if (!tr.init_status().ok()) {
    err = tr.init_status().message();
    return false;
  }
  res.width = rect->width;
  res.height = rect->height;
  res.row_aligned = fe.row_aligned();
  res.remapped = fe.remaps_images();
  const char* names[] = {"remap (both images)",
                         "extract left (incl. enhance)",
                         "extract right (incl. enhance)",
                         "enhance (both, in extract)",
                         "stereo match",
                         "rectify keypoints / features",
                         "track: match",
                         "track: ransac",
                         "track: refine",
                         "track: map",
                         "total per frame"};
  res.stages.clear();
  for (const char* n : names) res.stages.push_back({n, {}});
  double inl = 0;
  const Eigen::Matrix3d rect_R_cam0 =
      rect->rect0_R_cam0;  // world_T_cam0 = world_T_rect * rect_R_cam0
  const Eigen::Isometry3d cam0_T_body = calib.cam0.body_T_cam.inverse();
  depth_state depth_l, depth_r;
  cv::Mat l, r;
  bool first_image = true;
  for (const stereo_frame& pair : src.frames) {
    if (opt.max_frames > 0 && static_cast<long>(res.frames) >= opt.max_frames) break;
    const stereo_frame& f = pair;
    std::string why;
    if (!load_gray8(pair.left, l, depth_l, why) || !load_gray8(pair.right, r, depth_r, why)) {
      ++res.unreadable;
      ++res.skipped;
      if (res.unreadable == 1)
        std::fprintf(stderr, "warning: %s (skipped; further ones counted)\n", why.c_str());
      continue;
    }
    if (l.cols != raw_w || l.rows != raw_h || r.cols != l.cols || r.rows != l.rows) {
      if (first_image) {
        err = (l.cols != raw_w || l.rows != raw_h ? pair.left : pair.right) + ": the image is " +
              std::to_string(l.cols != raw_w || l.rows != raw_h ? l.cols : r.cols) + "x" +
              std::to_string(l.cols != raw_w || l.rows != raw_h ? l.rows : r.rows) + ", " +
              src.size_source + " is " + std::to_string(raw_w) + "x" + std::to_string(raw_h);
        return false;
      }
      ++res.bad_size;
      ++res.skipped;
      continue;
    }
    first_image = false;
    auto feats = fe.process(quadnav::view_of(l), quadnav::view_of(r));
    if (!feats) {
      ++res.skipped;
      continue;
    }
    auto tk = tr.track(f.t, *feats);
    if (!tk) {
      ++res.skipped;
      continue;
    }
    ++res.frames;
    res.frame_times.push_back(f.t);
    const auto& ft = fe.last_times();
    const auto& tt = tk->times;
    const double v[] = {ft.remap,  ft.extract_left, ft.extract_right,   ft.enhance,
                        ft.stereo, ft.rectify,      tt.match,           tt.ransac,
                        tt.refine, tt.map,          ft.total + tt.total};
    for (std::size_t i = 0; i < res.stages.size(); ++i) res.stages[i].ms.push_back(v[i]);
    res.keyframes += tk->keyframe_inserted ? 1u : 0u;
    res.relocalized += tk->event == vo::track_event::relocalized ? 1u : 0u;
    res.reinitialized += tk->event == vo::track_event::reinitialized ? 1u : 0u;
    if (tk->state != vo::tracking_state::tracking) {
      if (tk->state == vo::tracking_state::not_initialized) ++res.before_init;
      ++res.lost;
      continue;
    }
    ++res.tracked;
    inl += static_cast<double>(tk->inliers);
    Eigen::Isometry3d world_T_cam0 = tk->world_T_cam;
    world_T_cam0.linear() = tk->world_T_cam.linear() * rect_R_cam0;
    metrics::stamped_pose sp;
    sp.t = f.t;
    sp.p = world_T_cam0.translation();
    sp.q = Eigen::Quaterniond(world_T_cam0.linear()).normalized();
    res.vo_cam0.poses.push_back(sp);
    const Eigen::Isometry3d world_T_body = world_T_cam0 * cam0_T_body;
    sp.p = world_T_body.translation();
    sp.q = Eigen::Quaterniond(world_T_body.linear()).normalized();
    res.vo_body.poses.push_back(sp);
  }
  res.mean_inliers = res.tracked ? inl / static_cast<double>(res.tracked) : 0.0;

#if QUADNAV_IMAGES_HAS_FUSION
  res.fusion_state = kitti ? "no imu (the kitti layout has none)" : "no imu0";
  const std::string imu_path = mav0 + "/imu0/data.csv";
  std::vector<imu::imu_sample<double>> imu_samples;
  if (opt.fuse && file_exists(imu_path) &&
      imu::read_euroc_imu_csv(imu_path.c_str(), imu_samples).ok()) {
    fusion::eskf_params<double> params;
    params.imu = fusion::euroc_effective_noise();  // as `quadnav fuse` and `quadnav suite`
    const std::string imu_yaml = mav0 + "/imu0/sensor.yaml";
    if (opt.yaml_scale > 0 && file_exists(imu_yaml)) {
      auto d = imu::read_kalibr_imu_yaml(imu_yaml.c_str());
      if (d) params.imu = d->scaled(opt.yaml_scale, opt.yaml_scale);
    }
    params.imu_T_cam.q = Eigen::Quaterniond(calib.cam0.body_T_cam.linear()).normalized();
    params.imu_T_cam.p = calib.cam0.body_T_cam.translation();
    std::vector<fusion::timed_pose> poses;
    for (const auto& sp : res.vo_cam0.poses) {
      fusion::timed_pose z;
      z.t_meas = z.t_arrival = sp.t;
      z.q = sp.q;
      z.p = sp.p;
      poses.push_back(z);
    }
    std::vector<fusion::fused_sample> fused, at_exposure, smoothed;
    fusion::offline_summary sum;
    fusion::offline_options oo;
    oo.init_window = opt.init_window;
    if (!poses.empty() && fusion::run_offline(imu_samples, poses, params, oo, fused, sum,
                                              &at_exposure, nullptr, &smoothed)
                              .ok()) {
      // only the span the camera covered (the IMU may start earlier)
      const double t_first = poses.front().t_meas, t_last = res.vo_cam0.poses.back().t;
      auto camera_span = [&](const std::vector<fusion::fused_sample>& in,
                             metrics::trajectory& out) {
        for (const auto& s : in) {
          metrics::stamped_pose sp;
          sp.t = static_cast<double>(s.t_ns) * 1e-9;
          if (sp.t < t_first || sp.t > t_last + 0.05) continue;
          sp.p = s.p;
          sp.q = s.q;
          out.poses.push_back(sp);
        }
      };
      camera_span(fused, res.fused);
      camera_span(smoothed, res.fused_smoothed);
      // at_exposure[i] belongs to poses[i] (= vo_cam0.poses[i]); t_ns < 0: no estimate
      for (std::size_t i = 0; i < at_exposure.size() && i < res.vo_cam0.poses.size(); ++i) {
        const auto& s = at_exposure[i];
        if (s.t_ns < 0 || !s.p.allFinite()) continue;
        metrics::stamped_pose sp;
        sp.t = res.vo_cam0.poses[i].t;  // the frame's own stamp
        sp.p = s.p;
        sp.q = s.q;
        res.fused_exposure.poses.push_back(sp);
      }
      res.fusion.ran = true;
      res.fusion.still_start = sum.static_init;
      res.fusion.poses = sum.poses;
      res.fusion.accepted = sum.poses_accepted;
      res.fusion.rejected = sum.poses_rejected;
      res.fusion.voting = sum.poses_voting;
      res.fusion.reanchors = sum.reanchors;
      res.fusion.recoveries = sum.recoveries;
      res.fusion.resets = sum.divergence_resets;
      res.fusion.refused = sum.poses_refused;
      res.fusion_state = sum.static_init ? "fused" : "fused (no still start)";
    } else if (!opt.fuse) {
      res.fusion_state = "off";
    } else {
      res.fusion_state = "fusion failed (too little IMU data or no tracked pose)";
    }
  } else if (!opt.fuse) {
    res.fusion_state = "off";
  }
#else
  res.fusion_state = "fusion module not built in";
#endif

  if (opt.evaluate) {
    const metrics::trajectory& gt = gt_in.traj;
    if (!gt_in.file.empty()) {
      res.ground_truth = gt_in.file;
      res.gt_position_only = gt_in.position_only;
      // the estimate of the ground truth's own frame (marker, prism; the body for a state)
      const auto to_sensor = [&gt_in](metrics::trajectory t) {
        for (auto& sp : t.poses) {
          Eigen::Isometry3d w_T_b = Eigen::Isometry3d::Identity();
          w_T_b.linear() = sp.q.toRotationMatrix();
          w_T_b.translation() = sp.p;
          const Eigen::Isometry3d w_T_s = w_T_b * gt_in.body_T_sensor;
          sp.p = w_T_s.translation();
          sp.q = Eigen::Quaterniond(w_T_s.linear()).normalized();
        }
        return t;
      };
      const metrics::trajectory vo_s = to_sensor(res.vo_body);
      res.vo_ate = ate_of(vo_s, gt);
      if (!res.fused.poses.empty() || !res.fused_exposure.poses.empty()) {
        const metrics::trajectory fused_s = to_sensor(res.fused);
        const metrics::trajectory exposure_s = to_sensor(res.fused_exposure);
        const metrics::trajectory smoothed_s = to_sensor(res.fused_smoothed);
        // Both fused errors are sampled at every camera frame time (also those VO lost).
        // The causal stream's sample nearest a tracked frame's stamp is recorded before that
        // frame's pose is applied (the pose is delivered when the IMU passes its stamp), so it
        // is the filter's prediction, not its estimate with the pose: fused_ate takes the
        // estimate at the pose's exposure instead (equal latency with the VO, whose pose of
        // that frame also exists only from then on) and the causal sample where no pose is.
        metrics::trajectory at_cam, causal_at_cam, vo_common, smoothed_at_cam;
        std::size_t j = 0, e = 0, v = 0;
        for (const double t : res.frame_times) {
          const metrics::stamped_pose* causal = nullptr;
          if (!fused_s.poses.empty()) {
            while (j + 1 < fused_s.poses.size() &&
                   std::abs(fused_s.poses[j + 1].t - t) <= std::abs(fused_s.poses[j].t - t))
              ++j;
            if (std::abs(fused_s.poses[j].t - t) < 0.003) causal = &fused_s.poses[j];
          }
          if (causal != nullptr) {
            causal_at_cam.poses.push_back(*causal);
            // the smoothed trajectory has the causal stream's timestamps
            if (j < smoothed_s.poses.size() && smoothed_s.poses[j].t == causal->t)
              smoothed_at_cam.poses.push_back(smoothed_s.poses[j]);
          }
          while (e < exposure_s.poses.size() && exposure_s.poses[e].t < t) ++e;
          const bool has_exposure = e < exposure_s.poses.size() && exposure_s.poses[e].t == t;
          if (has_exposure)
            at_cam.poses.push_back(exposure_s.poses[e]);
          else if (causal != nullptr)
            at_cam.poses.push_back(*causal);
          while (v < vo_s.poses.size() && vo_s.poses[v].t < t) ++v;
          if ((has_exposure || causal != nullptr) && v < vo_s.poses.size() && vo_s.poses[v].t == t)
            vo_common.poses.push_back(vo_s.poses[v]);
        }
        res.fused_ate = ate_of(at_cam, gt);
        res.fused_ate_causal = ate_of(causal_at_cam, gt);
        res.vo_ate_fused_frames = ate_of(vo_common, gt);
        res.fused_ate_smoothed = ate_of(smoothed_at_cam, gt);
      }
    }
  }
  return true;
}

}  // namespace images_detail

/// Runs the replay pipeline (see the file comment). False with `err` set on unreadable input.
inline bool run_replay_pipeline(const replay_options& opt, replay_result& res, std::string& err) {
  res = replay_result{};
  if (opt.enhance == "truncated")
    return images_detail::replay_with<quadnav::image::truncated_agc>(opt, res, err);
  if (opt.enhance == "none")
    return images_detail::replay_with<quadnav::image::no_enhancement>(opt, res, err);
  err = "unknown enhancement '" + opt.enhance + "' (none or truncated)";
  return false;
}

/// Settings of the image-based Table 1.
struct image_experiment_options {
  /// An EuRoC-format night folder to use as it is; empty: render one into `work_dir` (or reuse
  /// the one already there, if its render_frames.csv exists).
  std::string folder;
  std::string work_dir = "/tmp/quadnav_image_experiment";
  double seconds = 30.0;         ///< rendered length (30 s: one lap of the 3 x 3 m square)
  std::string size = "752x480";  ///< rendered image size
  std::string light = "";        ///< --light levels for the render; empty: --night
  long seed = 1;
  int threads = 1;  ///< render threads (1 or 2)
  int features = 1000;
  /// Also drive the path tracker from the images (image_tracking_table) on route `track_route`
  /// (empty: the corner route when `seconds` < 30, else one lap of the square) at `track_size`.
  bool track = true;
  std::string track_route;
  std::string track_size = "376x240";
};

namespace images_detail {

inline std::string cm(double m) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", 100.0 * m);
  return b;
}

inline std::string metres(double m) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", m);
  return b;
}

inline std::string table_row(const std::string& name, const ate_summary& a, double share) {
  char pct[32];
  std::snprintf(pct, sizeof pct, "%.1f %%", 100.0 * share);
  if (!a.valid) return "| " + name + " | - | - | - | - | " + pct + " |\n";
  return "| " + name + " | " + cm(a.max) + " | " + cm(a.mean) + " | " + cm(a.rmse) + " | " +
         cm(a.std) + " | " + pct + " |\n";
}

}  // namespace images_detail

// ---------------------------------------------------------------------------------------------
// The path tracker driven from images (sim/loop/image_loop.hpp)

#ifndef QUADNAV_RENDER_TEXTURE_DIR
#define QUADNAV_RENDER_TEXTURE_DIR "tests/data/render"
#endif

/// Settings of one image-driven tracking run.
struct image_track_options {
  std::string route = "square3m";     ///< square3m (one lap) or corner (3 m, a corner, 1.5 m)
  std::string source = "fused";       ///< truth, vision or fused
  std::string enhance = "truncated";  ///< none or truncated (the paper's AGC)
  std::vector<double> light;          ///< light level per route segment; empty: day
  int width = 376, height = 240;
  double seconds = 90.0;  ///< longest run (the run ends at the goal)
  long seed = 1;          ///< robot IMU, sensor noise and the hall's dressing
  double speed = 0.5;
  double latency = 0.05;  ///< s from the exposure midpoint to the pose's arrival
  bool latency_from_compute = false;
  bool covariance = true;     ///< hand the VO covariance to the filter as R
  double max_blur_px = 2.0;   ///< exposure-aware yaw-rate limit (0: off)
  bool recovery = true;       ///< back up and turn after a VO loss (control/recovery.hpp)
  bool zero_velocity = true;  ///< fused: zero-velocity updates while standing
  /// fused: stale-guide bound, m (image_loop_config's default 0.1; infinity: off)
  double max_guide_sigma = quadnav::sim::loop::image_loop_config{}.max_guide_sigma;
  std::string textures = QUADNAV_RENDER_TEXTURE_DIR;
};

/// What one run gave.
struct image_track_result {
  quadnav::sim::loop::image_loop_result r;
  double route_length = 0.0;
  std::string localiser;
  std::string covariance;  ///< how the fused filter's R was set
  std::size_t filter_accepted = 0, filter_rejected = 0, filter_reanchors = 0, filter_resets = 0;
  std::size_t zero_velocity_updates = 0;  ///< fused: zero-velocity updates the filter applied
  std::size_t zero_velocity_gated = 0;    ///< fused: ... it gated out (it saw the robot moving)
  std::size_t zero_velocity_refused = 0;  ///< fused: ... it refused with an error
  std::size_t zero_velocity_recovered =
      0;                                 ///< fused: ... applied after widening P (of the updates)
  std::string zero_velocity_refusal;     ///< fused: the last refusal's message, if any
  bool zero_velocity_available = false;  ///< fused: fusion::eskf has push_zero_velocity
  double wall_seconds = 0.0;
};

namespace images_detail {

/// The patrol hall of `quadnav render` (same photographs, same dressing per seed), built once
/// per (texture folder, seed) and kept for the process.
inline const quadnav::render::scene* patrol_hall(const std::string& dir, long seed,
                                                 std::string& err) {
  static std::map<std::pair<std::string, long>, std::unique_ptr<quadnav::render::scene>> cache;
  auto key = std::make_pair(dir, seed);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second.get();
  auto sc = std::make_unique<quadnav::render::scene>();
  quadnav::render::dressing d;
  if (!load_hall_textures(dir, *sc, d, err)) return nullptr;
  const quadnav::status st = quadnav::render::build_patrol_hall(
      *sc, d, quadnav::render::hall_params{}, static_cast<std::uint64_t>(seed));
  if (!st.ok()) {
    err = std::string("scene: ") + st.message();
    return nullptr;
  }
  return (cache[key] = std::move(sc)).get();
}

template <class Enhancement>
bool track_with(const image_track_options& o, const quadnav::render::scene& sc,
                image_track_result& out, std::string& err) {
  using namespace quadnav;
  expected<control::route> route = status(errc::invalid_argument, "");
  if (o.route == "corner") {
    const control::route_point pts[3] = {
        {0.0, 0.0, o.speed}, {3.0, 0.0, o.speed}, {3.0, 1.5, o.speed}};
    route = control::route::make(span<const control::route_point>(pts, 3), false);
  } else if (o.route == "square3m") {
    route = control::square_route(3.0, o.speed);
  }
  if (!route) {
    err = "unknown route '" + o.route + "' (square3m or corner)";
    return false;
  }
  out.route_length = route->length();
  control::pure_pursuit pp;
  control::pure_pursuit_params pparams;
  pparams.laps = route->closed() ? 1 : 0;
  if (!pp.set_params(pparams).ok() || !pp.set_route(*route).ok()) {
    err = "tracker set-up failed";
    return false;
  }
  const camera::stereo_calibration rig =
      render::go1_stereo_rig(o.width, o.height, 0.11, sim::patrol_config{}.body_p_camera);
  sim::loop::image_source_params sp;
  sp.exposure.subframes = 2;
  sp.seed = static_cast<std::uint64_t>(o.seed);
  auto src = std::make_unique<sim::loop::image_pose_source<Enhancement>>(sc, rig, sp);
  if (!src->init_status().ok()) {
    err = std::string("image source: ") + src->init_status().message();
    return false;
  }
  sim::robot_params rp;
  sim::robot bot(rp, static_cast<std::uint64_t>(o.seed));
  sim::loop::image_loop_config cfg;
  cfg.seconds = o.seconds;
  cfg.latency = o.latency;
  cfg.latency_from_compute = o.latency_from_compute;
  cfg.use_covariance = o.covariance;
  cfg.max_blur_px = o.max_blur_px;
  cfg.give_up_after = 5.0;
  cfg.lights.segment_level = o.light;
  cfg.recovery.enabled = o.recovery;
  if (!o.zero_velocity) cfg.zero_velocity_after = std::numeric_limits<double>::infinity();
  cfg.max_guide_sigma = o.max_guide_sigma;
  status st;
  const auto w0 = std::chrono::steady_clock::now();
  if (o.source == "fused") {
    sim::loop::eskf_localiser_params lp;
    lp.filter.imu = rp.imu_noise;
    lp.filter.gravity = rp.gravity;
    auto loc = std::make_unique<sim::loop::eskf_localiser<>>(lp);
    st = sim::loop::run_image_loop(bot, *loc, *src, pp, cfg, out.r);
    const auto& fs = loc->filter().stats();
    out.filter_accepted = fs.poses_accepted;
    out.filter_rejected = fs.poses_rejected;
    out.filter_reanchors = fs.reanchors;
    out.filter_resets = fs.divergence_resets;
    out.zero_velocity_updates = loc->stats().zero_velocity_updates;
    out.zero_velocity_gated = loc->stats().zero_velocity_gated;
    out.zero_velocity_refused = loc->stats().zero_velocity_refused;
    out.zero_velocity_recovered = fs.zero_velocity_recovered;
    if (out.zero_velocity_refused > 0)
      out.zero_velocity_refusal = loc->stats().last_refusal.message();
    out.zero_velocity_available = sim::loop::eskf_localiser<>::has_zero_velocity;
    out.localiser = "eskf_localiser (fusion::eskf, IMU + VO poses)";
    const std::size_t with = loc->stats().poses_with_covariance;
    out.covariance = !o.covariance ? "default R (5 mm, 5 mrad; --no-covariance)"
                     : sim::loop::eskf_localiser<>::has_pose_covariance
                         ? "VO covariance as R (" + std::to_string(with) + " poses)"
                         : "default R (5 mm, 5 mrad): fusion::eskf has no per-pose covariance";
  } else if (o.source == "vision") {
    sim::loop::vision_localiser loc;
    st = sim::loop::run_image_loop(bot, loc, *src, pp, cfg, out.r);
    out.localiser = "vision_localiser (latest VO pose, held)";
    out.covariance = "-";
  } else if (o.source == "truth") {
    sim::loop::truth_localiser<sim::robot> loc{&bot};
    st = sim::loop::run_image_loop(bot, loc, *src, pp, cfg, out.r);
    out.localiser = "ground truth (VO runs alongside)";
    out.covariance = "-";
  } else {
    err = "unknown pose source '" + o.source + "' (truth, vision or fused)";
    return false;
  }
  out.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  if (!st.ok()) {
    err = std::string("the image loop stopped: ") + st.message();
    return false;
  }
  return true;
}

inline std::string light_text(const std::vector<double>& l) {
  if (l.empty()) return "day (1)";
  std::string s;
  for (double v : l) {
    char b[32];
    std::snprintf(b, sizeof b, "%s%g", s.empty() ? "" : ",", v);
    s += b;
  }
  return s;
}

}  // namespace images_detail

/// One image-driven tracking run (sim/loop/image_loop.hpp). False with `err` on bad settings.
/// Allocates; CPU: about 30 ms per tick at 376x240 on this machine (rendering dominates).
inline bool run_image_track(const image_track_options& o, image_track_result& out,
                            std::string& err) {
  out = image_track_result{};
  const quadnav::render::scene* sc = images_detail::patrol_hall(o.textures, o.seed, err);
  if (sc == nullptr) return false;
  if (o.enhance == "truncated")
    return images_detail::track_with<quadnav::image::truncated_agc>(o, *sc, out, err);
  if (o.enhance == "none")
    return images_detail::track_with<quadnav::image::no_enhancement>(o, *sc, out, err);
  err = "unknown enhancement '" + o.enhance + "' (none or truncated)";
  return false;
}

/// One Markdown table row of a run.
inline std::string image_track_row(const std::string& source, const std::string& light,
                                   const std::string& enhance, const image_track_result& t) {
  const auto& r = t.r;
  char b[512];
  std::snprintf(
      b, sizeof b,
      "| %s | %s | %s | %.2f | %.2f | %s | %zu / %zu (%.0f %%) | %s | %s | %zu | %.1f |\n",
      source.c_str(), light.c_str(), enhance.c_str(), 100.0 * r.loop.cross_track.rmse(),
      100.0 * r.loop.cross_track.max_abs,
      r.completed() ? "yes" : (r.goal_reached ? "goal seen, truth off" : "no"), r.tracked, r.frames,
      100.0 * r.tracked_share(),
      r.vo_error.count ? images_detail::cm(r.vo_error.rmse()).c_str() : "-",
      r.loop.estimate_error.count ? images_detail::cm(r.loop.estimate_error.rmse()).c_str() : "-",
      r.reinitialized, r.goal_reached ? r.goal_time : static_cast<double>(r.loop.ticks) / 20.0);
  return b;
}

/// The closed-loop table: the true pose (reference) by day, then VO alone and VO + IMU by day
/// and at `night` light without and with AGC. Returns Markdown ("" and `err` on failure).
inline std::string image_tracking_table(const image_track_options& base,
                                        const std::vector<double>& night, std::string& err) {
  struct row {
    const char* source;
    bool dark;
    const char* enhance;
  };
  const row rows[] = {{"truth", false, "truncated"}, {"vision", false, "truncated"},
                      {"fused", false, "truncated"}, {"vision", true, "none"},
                      {"fused", true, "none"},       {"vision", true, "truncated"},
                      {"fused", true, "truncated"}};
  std::string md;
  md += "### The path tracker driven from the images\n\n";
  char head[2048];
  std::snprintf(
      head, sizeof head,
      "The simulated Go1 (sim::robot) walks route `%s` in the rendered patrol hall "
      "(%dx%d, seed %ld), steered by the regulated pure-pursuit tracker on the pose "
      "the quadnav VO measures from the frames its cameras see (sim/loop/image_loop.hpp): "
      "alone (latest pose, held; the robot stands after 0.25 s without one) or fused with "
      "its IMU by fusion::eskf (coasts up to 1 s). Latency %.0f ms (configured), "
      "yaw rate limited to %.0f px of blur per exposure. Cross-track error of the TRUE "
      "pose in cm; VO error: 3-D body position of every tracked pose against the truth "
      "in the route frame (no alignment: the VO map is anchored at the start pose); "
      "estimate: planar error of the pose the tracker saw.\n\n",
      base.route.c_str(), base.width, base.height, base.seed, 1e3 * base.latency, base.max_blur_px);
  md += head;
  md +=
      "| pose source | light | enhancement | cross-track RMSE | max | route completed | frames "
      "tracked | VO error RMSE | estimate RMSE | VO re-inits | time [s] |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|\n";
  std::string cov;
  for (const row& w : rows) {
    image_track_options o = base;
    o.source = w.source;
    o.enhance = w.enhance;
    o.light = w.dark ? night : std::vector<double>{};
    image_track_result t;
    if (!run_image_track(o, t, err)) return "";
    const std::string name = std::string(w.source) == "truth"    ? "true pose"
                             : std::string(w.source) == "vision" ? "VO alone"
                                                                 : "VO + IMU";
    md += image_track_row(name, images_detail::light_text(o.light),
                          std::string(w.enhance) == "none" ? "none" : "truncated AGC", t);
    if (std::string(w.source) == "fused" && cov.empty()) cov = t.covariance;
  }
  md += "\nFused filter R: " + cov + ".\n";
  return md;
}

/// The image-based variant of the paper's Table 1: on the rendered night patrol, VO alone and
/// VO + IMU fusion (fusion/offline.hpp), each without and with the truncated AGC; returns a
/// Markdown section (a table of max, mean, RMSE and std of the ATE in cm, SE(3) alignment, body
/// frame, and the tracked share). Renders through the registered `render` command when no
/// folder is given. Returns "" and sets `err` on failure. Allocates; minutes of CPU at 752x480.
inline std::string run_image_experiment(const image_experiment_options& o, std::string& err) {
  std::string folder = o.folder;
  if (folder.empty()) {
    folder = o.work_dir + "/night";
    if (!images_detail::file_exists(folder + "/render_frames.csv")) {
      ::mkdir(o.work_dir.c_str(), 0755);
      auto& reg = registry();
      auto it = reg.find("render");
      if (it == reg.end()) {
        err = "the render command is not built in";
        return "";
      }
      std::vector<std::string> words = {"render",
                                        "--out",
                                        folder,
                                        "--seconds",
                                        std::to_string(o.seconds),
                                        "--seed",
                                        std::to_string(o.seed),
                                        "--size",
                                        o.size,
                                        "--threads",
                                        std::to_string(o.threads)};
      if (o.light.empty()) {
        words.push_back("--night");
      } else {
        words.push_back("--light");
        words.push_back(o.light);
      }
      std::vector<char*> argv;
      for (auto& w : words) argv.push_back(&w[0]);
      argv.push_back(nullptr);
      if (it->second.run(static_cast<int>(words.size()), argv.data()) != 0) {
        err = "rendering the night patrol failed";
        return "";
      }
    }
  }
  struct variant {
    const char* enhance;
    replay_result r;
  } runs[2] = {{"none", {}}, {"truncated", {}}};
  for (auto& v : runs) {
    replay_options ro;
    ro.folder = folder;
    ro.enhance = v.enhance;
    ro.orb.nfeatures = o.features;
    if (!run_replay_pipeline(ro, v.r, err)) return "";
    if (v.r.ground_truth.empty()) {
      err = folder + " has no ground truth (groundtruth_tum.txt or the EuRoC state csv)";
      return "";
    }
  }
  std::string md;
  md += "## Table 1 from pixels: the rendered night patrol\n\n";
  md +=
      "Folder `" + folder + "` (" + std::to_string(runs[0].r.width) + "x" +
      std::to_string(runs[0].r.height) + ", " + std::to_string(runs[0].r.frames) +
      " stereo frames, ground-truth path " +
      images_detail::metres(std::max(runs[0].r.vo_ate.path_length, runs[1].r.vo_ate.path_length)) +
      " m). Pipeline: ORB x2 -> sub-pixel stereo -> stereo VO (quadnav vo/) -> error-state EKF "
      "with the IMU (fusion/offline.hpp). ATE of the body trajectory against the ground truth "
      "after SE(3) alignment, in cm; VO rows over the tracked frames only, fused rows at every "
      "frame time; the tracked share is the VO's.\n\n";
  md += "| estimate | max | mean | RMSE | std | tracked |\n|---|---|---|---|---|---|\n";
  md += images_detail::table_row("VO alone, no AGC", runs[0].r.vo_ate, runs[0].r.tracked_share());
  md +=
      images_detail::table_row("VO + IMU, no AGC", runs[0].r.fused_ate, runs[0].r.tracked_share());
  md += images_detail::table_row("VO alone, truncated AGC", runs[1].r.vo_ate,
                                 runs[1].r.tracked_share());
  md += images_detail::table_row("VO + IMU, truncated AGC", runs[1].r.fused_ate,
                                 runs[1].r.tracked_share());
  md += "\nFusion: no AGC " + runs[0].r.fusion_state + ", AGC " + runs[1].r.fusion_state +
        ". Lost frames: no AGC " + std::to_string(runs[0].r.lost) + ", AGC " +
        std::to_string(runs[1].r.lost) + "; re-initialisations " +
        std::to_string(runs[0].r.reinitialized) + " / " + std::to_string(runs[1].r.reinitialized) +
        ".\n";
  if (o.track) {
    image_track_options to;
    to.route = !o.track_route.empty() ? o.track_route : (o.seconds < 30.0 ? "corner" : "square3m");
    to.seed = o.seed;
    to.seconds = to.route == "corner" ? 40.0 : 90.0;  // the corner takes 14-19 s, a lap about 45 s
    if (std::sscanf(o.track_size.c_str(), "%dx%d", &to.width, &to.height) != 2) {
      err = "bad track size " + o.track_size;
      return "";
    }
    std::vector<double> night = {0.12, 0.05, 0.03, 0.08};  // quadnav render --night
    if (!o.light.empty()) {
      night.clear();
      std::size_t pos = 0;
      while (pos <= o.light.size()) {
        const std::size_t comma = std::min(o.light.find(',', pos), o.light.size());
        night.push_back(std::atof(o.light.substr(pos, comma - pos).c_str()));
        pos = comma + 1;
      }
    }
    std::fprintf(stdout,
                 "quadnav experiment: (c) the path tracker driven from rendered images (%s, %s)\n",
                 to.route.c_str(), o.track_size.c_str());
    std::fflush(stdout);
    const std::string t = image_tracking_table(to, night, err);
    if (t.empty()) return "";
    md += "\n" + t;
  }
  return md;
}

}  // namespace quadnav_cli
