// quadnav experiment: the paper's Table 1 and figs. 3 and 5, honestly. Vision only against
// vision + IMU fusion (fusion/eskf.hpp) on (a) the simulated Go1 patrol of the 3 x 3 m square
// over many seeds and (b) real EuRoC IMU streams with visual poses made from their ground truth
// by the same error model (sim/visual_pose_model.hpp).
// GCC 12 with -march=native (AVX-512) reports a false "may be used uninitialized" inside its own
// intrinsics when Eigen's 15x15 products of the filter are inlined here; silence only that one.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "cli.hpp"
#include "quadnav/fusion/eskf.hpp"
#include "experiment_images.hpp"
#include "quadnav/fusion/offline.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "quadnav/metrics/trajectory_error.hpp"
#include "quadnav/metrics/stream_error.hpp"
#include "quadnav/plot/svg.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/visual_pose_model.hpp"

namespace {

using namespace quadnav;
using metrics::stamped_pose;
using metrics::trajectory;

const char* k_usage =
    "usage: quadnav experiment [options]\n"
    "\n"
    "Vision only against vision + IMU fusion, as the paper's Table 1 and figs. 3 and 5:\n"
    "  (a) the simulated Go1 patrol of the 3 x 3 m square, one run per seed;\n"
    "  (b) real EuRoC IMU streams with visual poses modelled from their ground truth.\n"
    "Every method is evaluated at the camera frame times against the ground truth after an SE(3)\n"
    "alignment (and raw, in the VO's frame). 'vision (exposure)' is the SLAM trajectory as it\n"
    "would be logged: each published pose at its own exposure time, dark frames left out; it\n"
    "exists only a latency later. 'fusion (equal latency)' is the filter's estimate at the same\n"
    "exposure time given every pose exposed by then, read when that pose arrives "
    "(eskf::state_at):\n"
    "the fair comparison with it. 'vision (real time)' and 'fusion (causal)' are what a\n"
    "controller has at each camera tick: the last pose that has ARRIVED (latency, dark stretches\n"
    "held) and the filter's causal estimate.\n"
    "\n"
    "options:\n"
    "  --seeds N         simulated runs, seeds S..S+N-1 (default 20)\n"
    "  --first-seed S    the first simulated seed (default 1; seeds 101.. are held out)\n"
    "  --euroc-seeds N   visual-error seeds per EuRoC sequence in (b) (default 3)\n"
    "  --seconds S       length of each simulated run (default 120)\n"
    "  --euroc DIR       the EuRoC data folder (default ../shared/data/euroc beside the project;\n"
    "                    'none' skips part (b))\n"
    "  --cuts DIR        the shipped 30-s EuRoC cuts, used for (b) when the whole sequences are\n"
    "                    absent (default tests/data/fusion)\n"
    "  --out DIR         figures and experiment.md (default experiment_out)\n"
    "  --visual-drift on|off|K  'off' removes the visual model's slow drift and relocalisation\n"
    "                    steps (an ablation: what the IMU cannot observe; default on); a number\n"
    "                    K in [0, 10] scales them (0 = off, 1 = on; docs/fusion.md sweeps K)\n"
    "  --images          add (c), the image-based Table 1: the simulated night patrol RENDERED\n"
    "                    (docs/render.md), then VO alone and VO + IMU fusion, with and without\n"
    "                    AGC (experiment_images.hpp); rendering 752x480 takes minutes\n"
    "  --images-folder DIR  use this EuRoC-format night folder instead of rendering one into\n"
    "                    OUT/images (an existing render there is reused)\n"
    "  --images-size WxH    rendered size (default 752x480)\n"
    "  --images-seconds S   rendered length (default 30: one lap)\n"
    "  --images-light L1,L2,..  render light levels (default: render's --night levels)\n";

bool make_dir(const std::string& d) {
  struct stat st {};
  if (::stat(d.c_str(), &st) == 0) return S_ISDIR(st.st_mode);
  return ::mkdir(d.c_str(), 0755) == 0;
}
bool file_exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

/// One method's estimate at the camera frame times (NaN time: no estimate at that frame).
struct estimate_track {
  std::vector<double> t;
  std::vector<Eigen::Vector3d> p;
  std::vector<Eigen::Quaterniond> q;
  void add(double tt, const Eigen::Vector3d& pp, const Eigen::Quaterniond& qq) {
    t.push_back(tt);
    p.push_back(pp);
    q.push_back(qq);
  }
};

/// The inputs of one run: IMU, camera frames (times = IMU sample times) with their ground truth.
struct run_input {
  std::string name;
  std::vector<imu::imu_sample<double>> imu;
  std::vector<std::size_t> frame_imu_index;          ///< IMU sample of each camera frame
  std::vector<stamped_pose> frame_truth;             ///< ground truth at each frame
  std::vector<sim::visual_pose_measurement> visual;  ///< one per frame
  std::vector<double> camera_height;                 ///< (sim only) for fig. 3
  imu::noise_densities<double> filter_noise;
  double gravity = 9.81;
  bool starts_at_rest = true;
  double dark_wait = 0.08;  ///< s after a dark frame's exposure to read the equal-latency estimate
};

struct method_result {
  metrics::error_statistics trans;  // m
  metrics::error_statistics rot;    // deg
  double jitter = 0.0;              // m, see jitter_of
  double rmse_raw = 0.0;            // m, without alignment (in the VO's map frame)
  double coverage = 0.0;            // share of frames with an estimate
  std::vector<double> t, err;       // per evaluated frame (for figures)
  std::vector<Eigen::Vector3d> aligned;
  bool ok = false;
};

struct run_result {
  method_result vision_exposure, vision_realtime, fusion, fusion_equal;
  std::vector<stamped_pose> truth;
  std::uint32_t rejected = 0, reanchors = 0;
};

/// Jitter as these tables print it: metrics::error_jitter (the RMS norm of the error's second
/// difference over consecutive frames) divided by sqrt(6), so that white error of sigma per axis
/// gives sigma sqrt(3) (its 3-D rms) and a slowly varying error (drift, offset) almost nothing.
double jitter_of(const std::vector<double>& t, const std::vector<Eigen::Vector3d>& e,
                 double period) {
  const metrics::jitter_figures j = metrics::error_jitter(t, e, 1.25 * period);
  return j.terms > 0 ? j.jitter / std::sqrt(6.0) : std::nan("");
}

method_result evaluate(const estimate_track& est, const std::vector<stamped_pose>& truth_at_frames,
                       const std::vector<double>& frame_t, double period) {
  method_result r;
  trajectory e, g;
  for (std::size_t k = 0; k < est.t.size(); ++k) {
    stamped_pose s;
    s.t = est.t[k];
    s.p = est.p[k];
    s.q = est.q[k];
    e.poses.push_back(s);
  }
  for (std::size_t k = 0; k < truth_at_frames.size(); ++k) {
    stamped_pose s = truth_at_frames[k];
    s.t = frame_t[k];
    g.poses.push_back(s);
  }
  metrics::ate_options o;
  o.association.max_dt = 1e-4;  // the same instants
  o.alignment = metrics::alignment_method::se3;
  auto a = metrics::compute_ate(e, g, o);
  if (!a) return r;
  r.trans = a->translation;
  r.rot = a->rotation_deg;
  r.coverage = static_cast<double>(a->translation.n) / static_cast<double>(frame_t.size());
  std::vector<Eigen::Vector3d> errs;
  for (std::size_t k = 0; k < a->data.est_p.size(); ++k) {
    errs.push_back(a->data.est_p[k] - a->data.gt_p[k]);
    r.t.push_back(a->data.t[k]);
    r.err.push_back(a->translation_errors[k]);
  }
  r.aligned = a->data.est_p;
  r.jitter = jitter_of(r.t, errs, period);
  o.alignment = metrics::alignment_method::none;
  if (auto raw = metrics::compute_ate(e, g, o)) r.rmse_raw = raw->translation.rmse;
  r.ok = true;
  return r;
}

/// Runs vision only and the fusion over one input.
run_result run_methods(const run_input& in, double pose_sigma_p, double pose_sigma_r) {
  run_result out;
  out.truth = in.frame_truth;
  const std::size_t nf = in.visual.size();
  std::vector<double> frame_t(nf);
  for (std::size_t k = 0; k < nf; ++k) frame_t[k] = in.imu[in.frame_imu_index[k]].t();
  const double period =
      nf > 1 ? (frame_t.back() - frame_t.front()) / static_cast<double>(nf - 1) : 0.05;

  // vision (exposure): the published poses at their exposure times
  estimate_track ve;
  for (std::size_t k = 0; k < nf; ++k)
    if (in.visual[k].valid) ve.add(frame_t[k], in.visual[k].p, in.visual[k].q);

  // arrivals in order
  std::vector<std::size_t> order;
  for (std::size_t k = 0; k < nf; ++k)
    if (in.visual[k].valid) order.push_back(k);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return in.visual[a].t_arrival < in.visual[b].t_arrival;
  });
  if (order.empty()) return out;

  fusion::eskf_params<double> fp;
  fp.imu = in.filter_noise;
  fp.gravity = in.gravity;
  fp.pose_position_sigma = pose_sigma_p;
  fp.pose_rotation_sigma = pose_sigma_r;
  auto filter = std::make_unique<fusion::eskf<double, 512>>(fp);

  // initialise at the IMU sample of the first arrived frame's arrival, from that frame's pose
  const auto& first = in.visual[order.front()];
  std::size_t k_imu = 0;
  while (k_imu < in.imu.size() && in.imu[k_imu].t() < first.t_arrival) ++k_imu;
  if (k_imu >= in.imu.size()) return out;
  fusion::nominal_state<double> x0;
  x0.p = first.p;
  x0.q = first.q;
  if (!in.starts_at_rest && order.size() > 1) {
    const auto& second = in.visual[order[1]];
    x0.v = (second.p - first.p) / (second.t_meas - first.t_meas);
  }
  Eigen::Matrix<double, 15, 15> P0 = Eigen::Matrix<double, 15, 15>::Zero();
  const double sd[5] = {0.01, in.starts_at_rest ? 0.05 : 0.2, 0.02, 0.05, 0.02};
  for (int b = 0; b < 5; ++b)
    for (int i = 0; i < 3; ++i) P0(3 * b + i, 3 * b + i) = sd[b] * sd[b];
  if (!filter->initialize(in.imu[k_imu], x0, P0).ok()) return out;
  static_cast<void>(filter->set_anchor(fusion::rigid<double>{}));

  std::size_t next_arrival = 1;  // order[0] was used to initialise
  std::size_t next_frame = 0;
  // frames before the start get no estimate from either real-time method
  while (next_frame < nf && in.frame_imu_index[next_frame] < k_imu) ++next_frame;
  estimate_track vr, fu, fe;
  const sim::visual_pose_measurement* latest = &first;
  // Equal latency: the estimate at frame k's exposure time, read once every pose exposed by
  // then has arrived (frame k's own arrival, or dark_wait after a dark frame).
  std::size_t next_equal = next_frame;
  auto equal_ready = [&](std::size_t f) {
    return in.visual[f].valid ? in.visual[f].t_arrival : frame_t[f] + in.dark_wait;
  };
  auto read_equal = [&](std::size_t f) {
    fusion::rigid<double> w;
    if (filter->pose_at(in.imu[in.frame_imu_index[f]].t_ns, w).ok()) fe.add(frame_t[f], w.p, w.q);
  };
  for (std::size_t k = k_imu; k < in.imu.size(); ++k) {
    const double t = in.imu[k].t();
    if (k > k_imu) {
      // poses that have arrived by t, delivered before the sample at t
      while (next_arrival < order.size() && in.visual[order[next_arrival]].t_arrival <= t) {
        const auto& m = in.visual[order[next_arrival]];
        if (m.t_meas * 1e9 >= static_cast<double>(in.imu[k_imu].t_ns)) {
          static_cast<void>(filter->push_pose(std::llround(m.t_meas * 1e9), m.q, m.p));
        }
        latest = &m;
        ++next_arrival;
      }
      status st = filter->push_imu(in.imu[k]);
      if (st == errc::time_gap) st = filter->bridge_gap(in.imu[k]);
      if (!st.ok()) continue;
    }
    while (next_frame < nf && in.frame_imu_index[next_frame] == k) {
      fu.add(t, filter->state().p, filter->state().q);
      vr.add(t, latest->p, latest->q);
      ++next_frame;
    }
    while (next_equal < next_frame && equal_ready(next_equal) <= t) read_equal(next_equal++);
  }
  while (next_equal < next_frame) read_equal(next_equal++);  // the last frames: what has arrived
  out.vision_exposure = evaluate(ve, in.frame_truth, frame_t, period);
  out.vision_realtime = evaluate(vr, in.frame_truth, frame_t, period);
  out.fusion = evaluate(fu, in.frame_truth, frame_t, period);
  out.fusion_equal = evaluate(fe, in.frame_truth, frame_t, period);
  out.rejected = filter->stats().poses_rejected;
  out.reanchors = filter->stats().reanchors;
  return out;
}

/// Ground truth at time t by linear / spherical interpolation of a trajectory (t inside it).
bool truth_at(const trajectory& gt, double t, std::size_t& hint, stamped_pose& out) {
  const auto& g = gt.poses;
  while (hint + 1 < g.size() && g[hint + 1].t < t) ++hint;
  if (hint + 1 >= g.size() || g[hint].t > t) return false;
  const double dt = g[hint + 1].t - g[hint].t;
  if (!(dt > 0.0) || dt > 0.06) return false;  // a gap in the ground truth (20-Hz cuts: 0.05 s)
  const double u = (t - g[hint].t) / dt;
  out.t = t;
  out.p = (1.0 - u) * g[hint].p + u * g[hint + 1].p;
  out.q = g[hint].q.slerp(u, g[hint + 1].q);
  return true;
}

/// (b): a real EuRoC IMU stream with camera frames every `stride` IMU samples.
bool euroc_input(const std::string& name, const std::string& imu_path, const std::string& gt_path,
                 bool gt_is_tum, std::uint64_t seed, const sim::visual_pose_params& vis,
                 run_input& in, std::string& err) {
  in.name = name;
  std::vector<imu::imu_sample<double>> imu;
  const status s = imu::read_euroc_imu_csv(imu_path.c_str(), imu);
  if (!s.ok()) {
    err = imu_path + ": " + s.message();
    return false;
  }
  metrics::error_text et;
  auto gt = gt_is_tum ? metrics::read_tum(gt_path, &et) : metrics::read_euroc_csv(gt_path, &et);
  if (!gt) {
    err = gt.error().message();
    return false;
  }
  // keep the IMU samples inside the ground truth's span
  const double t0 = gt->poses.front().t, t1 = gt->poses.back().t;
  for (const auto& x : imu)
    if (x.t() >= t0 && x.t() <= t1) in.imu.push_back(x);
  if (in.imu.size() < 400) {
    err = name + ": the IMU and the ground truth barely overlap";
    return false;
  }
  const double rate =
      static_cast<double>(in.imu.size() - 1) / (in.imu.back().t() - in.imu.front().t());
  const auto stride = static_cast<std::size_t>(std::max(1.0, std::round(rate / 20.0)));
  sim::visual_pose_model model(vis, seed);
  std::size_t hint = 0;
  for (std::size_t k = 0; k < in.imu.size(); k += stride) {
    stamped_pose g;
    if (!truth_at(*gt, in.imu[k].t(), hint, g)) continue;
    sim::visual_pose_measurement m;
    if (!model.measure(g, std::nan(""), m).ok()) continue;
    in.frame_imu_index.push_back(k);
    in.frame_truth.push_back(g);
    in.visual.push_back(m);
  }
  // EuRoC's Kalibr densities (ADIS16448) inflated as measured (fusion::euroc_effective_noise)
  in.filter_noise = fusion::euroc_effective_noise();
  in.starts_at_rest = false;
  return true;
}

struct summary {
  std::vector<double> rmse, mean, max, std, jitter, rot, raw;
};
void add(summary& s, const method_result& m) {
  if (!m.ok) return;
  s.raw.push_back(m.rmse_raw);
  s.rmse.push_back(m.trans.rmse);
  s.mean.push_back(m.trans.mean);
  s.max.push_back(m.trans.max);
  s.std.push_back(m.trans.std);
  s.jitter.push_back(m.jitter);
  s.rot.push_back(m.rot.rmse);
}
double mean_of(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? std::nan("") : s / static_cast<double>(v.size());
}
double sd_of(const std::vector<double>& v) {
  const double m = mean_of(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return v.size() < 2 ? 0.0 : std::sqrt(s / static_cast<double>(v.size() - 1));
}

std::string row(const char* name, const summary& s) {
  char buf[400];
  std::snprintf(buf, sizeof buf,
                "| %-22s | %6.2f ± %5.2f | %6.2f ± %5.2f | %6.2f ± %5.2f | %6.2f ± %5.2f | %6.2f ± "
                "%5.2f | %5.2f ± %4.2f | %6.2f ± %5.2f |",
                name, 100 * mean_of(s.max), 100 * sd_of(s.max), 100 * mean_of(s.mean),
                100 * sd_of(s.mean), 100 * mean_of(s.rmse), 100 * sd_of(s.rmse),
                100 * mean_of(s.std), 100 * sd_of(s.std), 1000 * mean_of(s.jitter),
                1000 * sd_of(s.jitter), mean_of(s.rot), sd_of(s.rot), 100 * mean_of(s.raw),
                100 * sd_of(s.raw));
  return buf;
}

void figure5(const std::string& path, const char* title, const run_result& r,
             const method_result& m) {
  std::vector<double> gx, gy, ex, ey, ec;
  for (const auto& g : r.truth) {
    gx.push_back(g.p.x());
    gy.push_back(g.p.y());
  }
  for (std::size_t k = 0; k < m.aligned.size(); ++k) {
    ex.push_back(m.aligned[k].x());
    ey.push_back(m.aligned[k].y());
    ec.push_back(100.0 * m.err[k]);
  }
  char sub[200];
  std::snprintf(sub, sizeof sub,
                "RMSE %.2f cm, max %.2f cm, jitter %.2f mm (SE(3)-aligned, camera ticks)",
                100 * m.trans.rmse, 100 * m.trans.max, 1000 * m.jitter);
  plot::figure f(title, "x [m]", "y [m]");
  f.equal_aspect(true).subtitle(sub);
  f.line(gx, gy, "ground truth", "#888888", 1.0, true);
  f.colored(ex, ey, ec, "estimate", "position error [cm]");
  static_cast<void>(f.save(path));
}

/// Per-run ratios of one comparison "estimate / reference": ATE RMSE, raw RMSE, jitter.
struct ratio_set {
  std::vector<double> ate, raw, jitter;
  void add(const method_result& est, const method_result& ref) {
    if (!est.ok || !ref.ok) return;
    ate.push_back(est.trans.rmse / ref.trans.rmse);
    raw.push_back(est.rmse_raw / ref.rmse_raw);
    jitter.push_back(est.jitter / ref.jitter);
  }
};

/// One claim-check line: mean, worst and the share of runs inside the 0.7x / 0.2x targets.
std::string ratio_line(const char* what, const ratio_set& r) {
  auto count_le = [](const std::vector<double>& v, double lim) {
    return static_cast<long>(std::count_if(v.begin(), v.end(), [&](double x) { return x <= lim; }));
  };
  auto worst = [](const std::vector<double>& v) {
    return v.empty() ? std::nan("") : *std::max_element(v.begin(), v.end());
  };
  char buf[600];
  std::snprintf(buf, sizeof buf,
                "- %s: RMSE (ATE) ratio mean %.3f, worst %.3f, %ld/%zu runs <= 0.7; raw RMSE ratio "
                "mean %.3f, "
                "worst %.3f; jitter ratio mean %.3f, worst %.3f, %ld/%zu runs <= 0.2\n",
                what, mean_of(r.ate), worst(r.ate), count_le(r.ate, 0.7), r.ate.size(),
                mean_of(r.raw), worst(r.raw), mean_of(r.jitter), worst(r.jitter),
                count_le(r.jitter, 0.2), r.jitter.size());
  return buf;
}

/// The three comparisons of a set of runs.
struct comparisons {
  ratio_set causal_exposure, equal_exposure, causal_realtime;
  void add(const run_result& r) {
    causal_exposure.add(r.fusion, r.vision_exposure);
    equal_exposure.add(r.fusion_equal, r.vision_exposure);
    causal_realtime.add(r.fusion, r.vision_realtime);
  }
  std::string lines() const {
    return ratio_line(
               "fusion at equal latency vs vision at exposure time (equal information: the fair "
               "one)",
               equal_exposure) +
           ratio_line(
               "causal fusion vs vision at exposure time (fusion has 60 ms less information)",
               causal_exposure) +
           ratio_line("causal fusion vs real-time vision (what a controller holds)",
                      causal_realtime);
  }
};

int run_experiment(int argc, char** argv) {
  quadnav_cli::args a(
      argc, argv,
      {"seeds", "first-seed", "euroc-seeds", "seconds", "euroc", "cuts", "out", "visual-drift",
       "images-folder", "images-size", "images-seconds", "images-light"},
      {"images"});
  const long seeds = a.get_int("seeds", 20, 1, 1000);
  const long first_seed = a.get_int("first-seed", 1, 1, 1000000);
  const long euroc_seeds = a.get_int("euroc-seeds", 3, 1, 100);
  const double seconds = a.get_double("seconds", 120.0, 10.0, 3600.0);
  const bool images = a.flag("images");
  quadnav_cli::image_experiment_options io;
  io.folder = a.get("images-folder", "");
  io.size = a.get("images-size", io.size);
  io.seconds = a.get_double("images-seconds", io.seconds, 2.0, 3600.0);
  io.light = a.get("images-light", "");
  io.threads = 2;
  if (const int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  const std::string out_dir = a.get("out", "experiment_out");
  const std::string cuts = a.get("cuts", "tests/data/fusion");
  const std::string drift_opt = a.get("visual-drift", "on");
  double drift_scale = 1.0;
  if (drift_opt == "off") {
    drift_scale = 0.0;
  } else if (drift_opt != "on") {
    char* end = nullptr;
    drift_scale = std::strtod(drift_opt.c_str(), &end);
    if (end == drift_opt.c_str() || *end != '\0' || !(drift_scale >= 0.0 && drift_scale <= 10.0)) {
      std::fprintf(stderr, "error: --visual-drift takes on, off or a scale in [0, 10], not '%s'\n",
                   drift_opt.c_str());
      return 2;
    }
  }
  const bool drift = drift_scale > 0.0;
  std::string euroc = a.get("euroc", "");
  if (euroc.empty()) {
    // The data set beside the project, seen from the project root or from build/.
    for (const char* c : {"../shared/data/euroc", "../../shared/data/euroc"})
      if (file_exists(c)) {
        euroc = c;
        break;
      }
  }
  if (!make_dir(out_dir)) {
    std::fprintf(stderr, "error: cannot create %s\n", out_dir.c_str());
    return 1;
  }
  // Filter settings: the visual noise is the model's white + vibration part (the drift is not
  // white and not the filter's to model): sqrt(3^2 + 2^2 / 2) mm and sqrt(2.5^2 + 2^2 / 2) mrad.
  sim::visual_pose_params vp{};
  if (!drift) {
    // Ablation: the visual error without its slow parts (drift and relocalisation steps), to
    // show how much of the remaining error the IMU cannot observe.
    vp.drift_position_density = vp.drift_yaw_density = vp.drift_tilt_density = 0.0;
    vp.relocalisation_rate = 0.0;
    vp.relocalisation_position = vp.relocalisation_yaw = 0.0;
  } else if (drift_scale != 1.0) {
    // The sweep: the slow parts scaled (densities and relocalisation step sizes; their rate kept).
    vp.scale_drift(drift_scale);
  }
  const double sig_p = std::sqrt(vp.position_noise * vp.position_noise +
                                 0.5 * vp.vibration_position * vp.vibration_position);
  const double sig_r = std::sqrt(vp.rotation_noise * vp.rotation_noise +
                                 0.5 * vp.vibration_rotation * vp.vibration_rotation);

  std::string md;
  char buf[600];
  std::snprintf(
      buf, sizeof buf,
      "# quadnav experiment\n\nSimulated Go1 patrol of the 3 x 3 m square, %ld seeds (%ld..%ld), "
      "%.0f s each, "
      "0.4 m/s, IMU 400 Hz (Go1 densities), visual poses 20 Hz with the default error model "
      "(docs/simulator.md). Fusion: fusion::eskf, visual noise %.1f mm / %.1f mrad, IMU densities "
      "as simulated, gate chi2(6) 0.999. All figures after an SE(3) alignment (the last column: "
      "raw, "
      "without alignment), at the camera ticks; mean ± sd over the runs; jitter and the methods: "
      "see "
      "`quadnav experiment --help`.\n\n",
      seeds, first_seed, first_seed + seeds - 1, seconds, 1000 * sig_p, 1000 * sig_r);
  md += buf;
  if (!drift)
    md +=
        "**Ablation (`--visual-drift off`): the visual model's drift and relocalisation steps are "
        "OFF.**\n\n";
  if (drift && drift_scale != 1.0) {
    std::snprintf(buf, sizeof buf,
                  "**Sweep (`--visual-drift %g`): the visual model's drift and relocalisation "
                  "steps are scaled by %g.**\n\n",
                  drift_scale, drift_scale);
    md += buf;
  }
  const char* header =
      "| method | max [cm] | mean [cm] | RMSE [cm] | std [cm] | jitter [mm] | rot RMSE [deg] | "
      "RMSE raw [cm] |\n"
      "|---|---|---|---|---|---|---|---|\n";

  summary sve, svr, sfu, sfe;
  comparisons cmp_sim;
  run_result first_run;
  std::vector<double> first_height_t, first_height;
  std::printf("quadnav experiment: %ld simulated runs of %.0f s\n", seeds, seconds);
  for (long seed = first_seed; seed < first_seed + seeds; ++seed) {
    sim::patrol_config c;
    c.visual = vp;
    c.duration = seconds;
    auto d = sim::simulate_patrol(c, static_cast<std::uint64_t>(seed));
    if (!d) {
      std::fprintf(stderr, "error: %s\n", d.error().message());
      return 1;
    }
    run_input in;
    in.name = "sim seed " + std::to_string(seed);
    in.imu = d->imu;
    const auto stride = static_cast<std::size_t>(std::llround(c.imu_rate / c.camera_rate));
    for (std::size_t k = 0; k < d->visual.size(); ++k) {
      in.frame_imu_index.push_back(k * stride);
      in.frame_truth.push_back(d->ground_truth.poses[k * stride]);
    }
    in.visual = d->visual;
    in.filter_noise = c.imu_noise;
    in.gravity = c.gravity;
    in.dark_wait = vp.latency + 3.0 * vp.latency_jitter;
    const run_result r = run_methods(in, sig_p, sig_r);
    add(sve, r.vision_exposure);
    add(svr, r.vision_realtime);
    add(sfu, r.fusion);
    add(sfe, r.fusion_equal);
    cmp_sim.add(r);
    std::printf(
        "  seed %3ld: RMSE vision %.2f cm (exposure) %.2f cm (real time), fusion %.2f cm (causal) "
        "%.2f cm (equal latency); jitter %.2f / %.2f / %.2f / %.2f mm; gated %u, re-anchored %u\n",
        seed, 100 * r.vision_exposure.trans.rmse, 100 * r.vision_realtime.trans.rmse,
        100 * r.fusion.trans.rmse, 100 * r.fusion_equal.trans.rmse, 1000 * r.vision_exposure.jitter,
        1000 * r.vision_realtime.jitter, 1000 * r.fusion.jitter, 1000 * r.fusion_equal.jitter,
        r.rejected, r.reanchors);
    if (seed == first_seed) {
      first_run = r;
      for (const auto& g : d->ground_truth.poses) {
        if (g.t < 10.0 || g.t > 16.0) continue;
        first_height_t.push_back(g.t);
        first_height.push_back(100.0 * (g.p + g.q * c.body_p_camera).z());
      }
    }
  }
  md += "## (a) Simulated patrol\n\n";
  md += header;
  md += row("vision (exposure)", sve) + "\n" + row("fusion (equal latency)", sfe) + "\n" +
        row("vision (real time)", svr) + "\n" + row("fusion (causal)", sfu) + "\n\n";
  md += "Claim check (issue 5: fusion RMSE <= 0.7x vision, jitter <= 0.2x, >= 20 seeds):\n\n" +
        cmp_sim.lines() + "\n";
  md +=
      "## Table 1 side by side (cm)\n\n"
      "| | max | mean | RMSE | std |\n|---|---|---|---|---|\n"
      "| paper, visual | 2.6431 | 2.4663 | 2.4668 | 1194.7314 (sic) |\n"
      "| paper, fusion | 2.6534 | 2.4725 | 2.4727 | 262.9235 (sic) |\n";
  std::snprintf(buf, sizeof buf,
                "| quadnav, vision (exposure) | %.4f | %.4f | %.4f | %.4f |\n"
                "| quadnav, fusion (equal latency) | %.4f | %.4f | %.4f | %.4f |\n"
                "| quadnav, vision (real time) | %.4f | %.4f | %.4f | %.4f |\n"
                "| quadnav, fusion (causal) | %.4f | %.4f | %.4f | %.4f |\n\n",
                100 * mean_of(sve.max), 100 * mean_of(sve.mean), 100 * mean_of(sve.rmse),
                100 * mean_of(sve.std), 100 * mean_of(sfe.max), 100 * mean_of(sfe.mean),
                100 * mean_of(sfe.rmse), 100 * mean_of(sfe.std), 100 * mean_of(svr.max),
                100 * mean_of(svr.mean), 100 * mean_of(svr.rmse), 100 * mean_of(svr.std),
                100 * mean_of(sfu.max), 100 * mean_of(sfu.mean), 100 * mean_of(sfu.rmse),
                100 * mean_of(sfu.std));
  md += buf;
  md +=
      "The paper's std column cannot be in cm (NOTES.md): its own max, mean and RMSE imply a std "
      "of "
      "sqrt(RMSE^2 - mean^2) = 0.050 cm (visual) and 0.054 cm (fusion); and its fusion RMSE is not "
      "lower "
      "than its visual RMSE. Its max is only 7 % above its mean, which suggests an almost constant "
      "offset (no alignment) rather than a scattered error.\n\n";

  // (b) EuRoC
  struct seq {
    std::string name, imu, gt;
    bool tum;
  };
  std::vector<seq> seqs;
  std::string source;
  if (euroc != "none" && !euroc.empty() && file_exists(euroc + "/V1_02_medium_chunk/imu0.csv") &&
      file_exists(euroc + "/MH_01_easy/imu0.csv")) {
    seqs = {{"V1_02_medium (40 s chunk)", euroc + "/V1_02_medium_chunk/imu0.csv",
             euroc + "/V1_02_medium_chunk/groundtruth.csv", false},
            {"MH_01_easy", euroc + "/MH_01_easy/imu0.csv",
             euroc + "/MH_01_easy/groundtruth_tum.txt", true}};
    source = "the whole sequences in " + euroc;
  } else if (euroc != "none" && file_exists(cuts + "/v102_imu0_first30s.csv")) {
    // A clean clone: the 30-s cuts shipped with the tests (ground truth at 20 Hz).
    seqs = {{"V1_02_medium (cut, first 30 s)", cuts + "/v102_imu0_first30s.csv",
             cuts + "/v102_groundtruth_first30s_20hz.csv", false},
            {"MH_01_easy (cut, 41-71 s)", cuts + "/mh01_imu0_41s_71s.csv",
             cuts + "/mh01_groundtruth_41s_71s_20hz.txt", true}};
    source = "the shipped 30-s cuts in " + cuts + " (the whole sequences were not found)";
  }
  if (!seqs.empty()) {
    std::printf("  (b) EuRoC from %s, %ld visual-error seeds each\n", source.c_str(), euroc_seeds);
    std::snprintf(
        buf, sizeof buf,
        "## (b) Real EuRoC IMU, modelled visual poses (seeds 1..%ld per sequence)\n\nData: ",
        euroc_seeds);
    md += buf;
    md +=
        source +
        ". Filter IMU densities: EuRoC Kalibr x12 white, x4 walks (fusion::euroc_effective_noise). "
        "Mean over the seeds.\n\n";
    md +=
        "| sequence, method | max [cm] | mean [cm] | RMSE [cm] | std [cm] | jitter [mm] | rot RMSE "
        "[deg] | RMSE raw [cm] |\n"
        "|---|---|---|---|---|---|---|---|\n";
    std::string ratio_md;
    comparisons cmp_all;
    for (const auto& sq : seqs) {
      summary m[4];
      comparisons cmp;
      std::string err;
      bool any = false;
      for (long seed = 1; seed <= euroc_seeds; ++seed) {
        run_input in;
        if (!euroc_input(sq.name, sq.imu, sq.gt, sq.tum, static_cast<std::uint64_t>(seed), vp, in,
                         err))
          break;
        in.dark_wait = vp.latency + 3.0 * vp.latency_jitter;
        const run_result r = run_methods(in, sig_p, sig_r);
        add(m[0], r.vision_exposure);
        add(m[1], r.fusion_equal);
        add(m[2], r.vision_realtime);
        add(m[3], r.fusion);
        cmp.add(r);
        cmp_all.add(r);
        any = true;
        std::printf(
            "  EuRoC %s seed %ld: RMSE vision %.2f cm (exposure) %.2f cm (real time), fusion %.2f "
            "cm "
            "(causal) %.2f cm (equal latency); jitter %.2f / %.2f / %.2f / %.2f mm\n",
            sq.name.c_str(), seed, 100 * r.vision_exposure.trans.rmse,
            100 * r.vision_realtime.trans.rmse, 100 * r.fusion.trans.rmse,
            100 * r.fusion_equal.trans.rmse, 1000 * r.vision_exposure.jitter,
            1000 * r.vision_realtime.jitter, 1000 * r.fusion.jitter, 1000 * r.fusion_equal.jitter);
      }
      if (!any) {
        std::printf("  EuRoC %s skipped: %s\n", sq.name.c_str(), err.c_str());
        md += "| " + sq.name + ": skipped (" + err + ") | | | | | | | |\n";
        continue;
      }
      const char* names[4] = {"vision (exposure)", "fusion (equal latency)", "vision (real time)",
                              "fusion (causal)"};
      for (int i = 0; i < 4; ++i) {
        std::snprintf(buf, sizeof buf,
                      "| %s, %s | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f |\n",
                      sq.name.c_str(), names[i], 100 * mean_of(m[i].max), 100 * mean_of(m[i].mean),
                      100 * mean_of(m[i].rmse), 100 * mean_of(m[i].std),
                      1000 * mean_of(m[i].jitter), mean_of(m[i].rot), 100 * mean_of(m[i].raw));
        md += buf;
      }
      ratio_md += "\n" + sq.name + ":\n\n" + cmp.lines();
    }
    md += "\nRatios per run (fusion / vision):\n" + ratio_md + "\nAll EuRoC runs together:\n\n" +
          cmp_all.lines();
    md += "\n";
  } else {
    md += "## (b) Real EuRoC IMU\n\nskipped (no EuRoC folder and no shipped cuts)\n\n";
  }

  // figures (seed 1)
  figure5(out_dir + "/fig5_vision.svg", "Vision only (real time), first seed (cf. paper fig. 5)",
          first_run, first_run.vision_realtime);
  figure5(out_dir + "/fig5_fusion.svg", "Fusion (causal), first seed (cf. paper fig. 5)", first_run,
          first_run.fusion);
  {
    plot::figure f("Position error over time, first seed", "t [s]", "error [cm]");
    auto cm = [](const std::vector<double>& v) {
      std::vector<double> o;
      for (double x : v) o.push_back(100.0 * x);
      return o;
    };
    f.subtitle("SE(3)-aligned, at the camera ticks");
    f.line(first_run.vision_realtime.t, cm(first_run.vision_realtime.err), "vision (real time)");
    f.line(first_run.vision_exposure.t, cm(first_run.vision_exposure.err), "vision (exposure)", "",
           1.0, true);
    f.line(first_run.fusion.t, cm(first_run.fusion.err), "fusion (causal)");
    f.line(first_run.fusion_equal.t, cm(first_run.fusion_equal.err), "fusion (equal latency)");
    static_cast<void>(f.save(out_dir + "/error_over_time.svg"));
    plot::figure h("Camera height while walking, first seed (cf. paper fig. 3)", "t [s]",
                   "camera height [cm]");
    h.subtitle("ground truth of the simulated Go1, gait measured on the real Go1 log");
    h.line(first_height_t, first_height, "camera z");
    static_cast<void>(h.save(out_dir + "/fig3_camera_height.svg"));
  }
  if (images) {
    io.work_dir = out_dir + "/images";  // a render of these settings, never a stale one elsewhere
    std::printf("quadnav experiment: (c) image-based run (%s)\n",
                io.folder.empty() ? "rendering the night patrol" : io.folder.c_str());
    std::fflush(stdout);
    std::string err;
    const std::string section = quadnav_cli::run_image_experiment(io, err);
    if (section.empty()) {
      std::fprintf(stderr, "error: the image-based experiment failed: %s\n", err.c_str());
      return 1;
    }
    md += section;
    md += "\n";
  }
  md +=
      "## Figures\n\n- `fig5_vision.svg`, `fig5_fusion.svg`: trajectories over the ground truth "
      "coloured by error (first seed)\n"
      "- `error_over_time.svg`: the position error of each method over time (first seed)\n"
      "- `fig3_camera_height.svg`: camera height over six seconds of walking (first seed)\n";
  const std::string md_path = out_dir + "/experiment.md";
  if (std::FILE* f = std::fopen(md_path.c_str(), "wb")) {
    std::fputs(md.c_str(), f);
    std::fclose(f);
  }
  std::printf("\n%s\nfigures and experiment.md written to %s/\n", md.c_str(), out_dir.c_str());
  return 0;
}

}  // namespace

QUADNAV_COMMAND("experiment", "the paper's Table 1 and figs. 3/5: vision only vs fusion",
                run_experiment);
