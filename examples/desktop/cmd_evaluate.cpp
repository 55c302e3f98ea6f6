// quadnav evaluate: ATE (and optionally RPE) of an estimated trajectory against ground truth, with
// the semantics and figures of rpg_trajectory_evaluation and evo.
#include <cstdio>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "cli.hpp"
#include "quadnav/metrics/trajectory_error.hpp"
#include "quadnav/plot/svg.hpp"

namespace {

const char* k_usage =
    "usage: quadnav evaluate EST GT [options]\n"
    "\n"
    "Absolute trajectory error of EST against the ground truth GT (and the relative pose error\n"
    "with --rpe-delta). Matches rpg_trajectory_evaluation (greedy association) and evo (nearest).\n"
    "\n"
    "options:\n"
    "  --format tum|euroc|kitti   file format of both files (default tum; KITTI pairs by index)\n"
    "  --gt-format tum|euroc|kitti  format of GT when it differs\n"
    "  --align se3|sim3|posyaw|origin|none   alignment of EST to GT (default se3)\n"
    "  --align-frames N           align on the first N pairs only (default: all)\n"
    "  --assoc greedy|nearest     greedy unique (TUM/rpg) or nearest (evo) (default greedy)\n"
    "  --max-dt S                 largest |dt| of a pair in seconds (default 0.02)\n"
    "  --t-offset S               added to EST's timestamps (default 0)\n"
    "  --rpe-delta D              also compute the RPE over deltas of D ...\n"
    "  --rpe-unit frames|m|s      ... frames, metres travelled or seconds (default m)\n"
    "  --rpe-pairs est|gt         metres measured along the aligned estimate (evo, default) or\n"
    "                             the ground truth (rpg, evo --pairs_from_reference)\n"
    "  --rpe-all-pairs            every start index (evo --all_pairs; metre pairs within 10%)\n"
    "  --json                     print one JSON object instead of the table\n"
    "  --plot DIR                 write trajectory.svg, ate_over_time.svg (and rpe.svg) into DIR\n";

bool parse_format(const std::string& s, quadnav::metrics::trajectory_format& f) {
  using quadnav::metrics::trajectory_format;
  if (s == "tum")
    f = trajectory_format::tum;
  else if (s == "euroc")
    f = trajectory_format::euroc;
  else if (s == "kitti")
    f = trajectory_format::kitti;
  else
    return false;
  return true;
}

bool parse_align(const std::string& s, quadnav::metrics::alignment_method& m) {
  using quadnav::metrics::alignment_method;
  if (s == "se3")
    m = alignment_method::se3;
  else if (s == "sim3")
    m = alignment_method::sim3;
  else if (s == "posyaw")
    m = alignment_method::posyaw;
  else if (s == "origin")
    m = alignment_method::origin;
  else if (s == "none")
    m = alignment_method::none;
  else
    return false;
  return true;
}

void print_stats_json(const char* name, const quadnav::metrics::error_statistics& s, bool comma) {
  std::printf(
      "    \"%s\": {\"rmse\": %.17g, \"mean\": %.17g, \"median\": %.17g, \"std\": %.17g, "
      "\"min\": %.17g, \"max\": %.17g, \"sse\": %.17g}%s\n",
      name, s.rmse, s.mean, s.median, s.std, s.min, s.max, s.sse, comma ? "," : "");
}

void print_stats_row(const char* name, const char* unit,
                     const quadnav::metrics::error_statistics& s) {
  std::printf("  %-22s %-4s %12.6f %12.6f %12.6f %12.6f %12.6f %12.6f\n", name, unit, s.rmse,
              s.mean, s.median, s.std, s.min, s.max);
}

bool make_dir(const std::string& d) {
  struct stat st {};
  if (::stat(d.c_str(), &st) == 0) return S_ISDIR(st.st_mode);
  return ::mkdir(d.c_str(), 0755) == 0;
}

int run_evaluate(int argc, char** argv) {
  using namespace quadnav::metrics;
  quadnav_cli::args a(argc, argv,
                      {"format", "gt-format", "align", "align-frames", "assoc", "max-dt",
                       "t-offset", "rpe-delta", "rpe-unit", "rpe-pairs", "plot"},
                      {"json", "rpe-all-pairs"});
  if (const int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  if (a.positional().size() != 2) {
    std::fprintf(stderr, "error: evaluate needs EST and GT\n\n%s", k_usage);
    return 2;
  }
  trajectory_format fmt = trajectory_format::tum;
  if (!parse_format(a.get("format", "tum"), fmt)) a.fail("--format must be tum, euroc or kitti");
  trajectory_format gt_fmt = fmt;
  if (a.has("gt-format") && !parse_format(a.get("gt-format"), gt_fmt))
    a.fail("--gt-format must be tum, euroc or kitti");
  ate_options o;
  if (!parse_align(a.get("align", "se3"), o.alignment))
    a.fail("--align must be se3, sim3, posyaw, origin or none");
  o.align_frames = a.get_int("align-frames", -1, -1, 1000000000);
  const std::string assoc = a.get("assoc", "greedy");
  if (assoc == "greedy")
    o.association.method = association_method::greedy_unique;
  else if (assoc == "nearest")
    o.association.method = association_method::nearest;
  else
    a.fail("--assoc must be greedy or nearest");
  o.association.max_dt = a.get_double("max-dt", 0.02, 1e-9, 1e9);
  o.association.time_offset = a.get_double("t-offset", 0.0, -1e9, 1e9);
  const bool kitti = fmt == trajectory_format::kitti || gt_fmt == trajectory_format::kitti;
  if (kitti) o.association.method = association_method::by_index;
  const double rpe_delta = a.get_double("rpe-delta", 0.0, 0.0, 1e9);
  delta_unit unit = delta_unit::meters;
  const std::string us = a.get("rpe-unit", "m");
  if (us == "frames")
    unit = delta_unit::frames;
  else if (us == "m")
    unit = delta_unit::meters;
  else if (us == "s")
    unit = delta_unit::seconds;
  else
    a.fail("--rpe-unit must be frames, m or s");
  const std::string rp = a.get("rpe-pairs", "est");
  rpe_pair_source pairs_from = rpe_pair_source::estimate;
  if (rp == "gt")
    pairs_from = rpe_pair_source::reference;
  else if (rp != "est")
    a.fail("--rpe-pairs must be est or gt");
  if (const int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;

  error_text err;
  auto est = read_trajectory(a.positional()[0], fmt, &err);
  if (!est) {
    std::fprintf(stderr, "error: %s\n", est.error().message());
    return 1;
  }
  auto gt = read_trajectory(a.positional()[1], gt_fmt, &err);
  if (!gt) {
    std::fprintf(stderr, "error: %s\n", gt.error().message());
    return 1;
  }
  auto r = compute_ate(*est, *gt, o);
  if (!r) {
    std::fprintf(stderr, "error: %s\n", r.error().message());
    return 1;
  }
  quadnav::expected<rpe_result> rpe = quadnav::status(quadnav::errc::not_initialized, "no rpe");
  if (rpe_delta > 0.0) {
    rpe_options ro;
    ro.association = o.association;
    ro.alignment =
        o.alignment == alignment_method::sim3 ? alignment_method::sim3 : alignment_method::none;
    ro.delta = rpe_delta;
    ro.unit = unit;
    ro.pairs_from = pairs_from;
    ro.all_pairs = a.flag("rpe-all-pairs");
    rpe = compute_rpe(*est, *gt, ro);
    if (!rpe) {
      std::fprintf(stderr, "error: rpe: %s\n", rpe.error().message());
      return 1;
    }
  }
  const auto& tf = r->transform;
  if (a.flag("json")) {
    std::printf("{\n  \"pairs\": %zu,\n  \"est_poses\": %zu,\n  \"gt_poses\": %zu,\n",
                r->translation.n, est->size(), gt->size());
    std::printf("  \"ate\": {\n");
    print_stats_json("translation", r->translation, true);
    print_stats_json("rotation_deg", r->rotation_deg, false);
    std::printf("  },\n");
    if (rpe) {
      std::printf(
          "  \"rpe\": {\n    \"delta\": %.17g, \"unit\": \"%s\", \"pairs_from\": \"%s\", "
          "\"all_pairs\": %s, \"pairs\": %zu,\n",
          rpe_delta, us.c_str(), rp.c_str(), a.flag("rpe-all-pairs") ? "true" : "false",
          rpe->translation.n);
      print_stats_json("translation", rpe->translation, true);
      print_stats_json("rotation_deg", rpe->rotation_deg, false);
      std::printf("  },\n");
    }
    std::printf(
        "  \"association\": {\"method\": \"%s\", \"max_dt\": %.17g, \"t_offset\": %.17g},\n",
        kitti ? "index" : assoc.c_str(), o.association.max_dt, o.association.time_offset);
    std::printf("  \"alignment\": {\"method\": \"%s\", \"scale\": %.17g, \"rotation\": [",
                to_string(o.alignment), tf.s);
    for (int i = 0; i < 3; ++i)
      std::printf("[%.17g, %.17g, %.17g]%s", tf.R(i, 0), tf.R(i, 1), tf.R(i, 2), i < 2 ? ", " : "");
    std::printf("], \"translation\": [%.17g, %.17g, %.17g]},\n", tf.t.x(), tf.t.y(), tf.t.z());
    std::printf("  \"gt_path_length_m\": %.17g\n}\n", path_length(*gt));
  } else {
    std::printf("quadnav evaluate: %s against %s\n", a.positional()[0].c_str(),
                a.positional()[1].c_str());
    std::printf(
        "  %zu pairs (%zu estimated, %zu ground-truth poses), association %s, max |dt| %g s\n",
        r->translation.n, est->size(), gt->size(), kitti ? "by index" : assoc.c_str(),
        o.association.max_dt);
    std::printf("  alignment %s, scale %.9f, translation (%.4f, %.4f, %.4f) m\n",
                to_string(o.alignment), tf.s, tf.t.x(), tf.t.y(), tf.t.z());
    std::printf("\n  %-22s %-4s %12s %12s %12s %12s %12s %12s\n", "", "", "rmse", "mean", "median",
                "std", "min", "max");
    print_stats_row("ATE translation", "m", r->translation);
    print_stats_row("ATE rotation", "deg", r->rotation_deg);
    if (rpe) {
      char name[64];
      std::snprintf(name, sizeof name, "RPE trans (%g %s)", rpe_delta, us.c_str());
      print_stats_row(name, "m", rpe->translation);
      std::snprintf(name, sizeof name, "RPE rot (%g %s)", rpe_delta, us.c_str());
      print_stats_row(name, "deg", rpe->rotation_deg);
    }
    std::printf("\n  ground-truth path length %.3f m (matched part %.3f m)\n", path_length(*gt),
                r->gt_path_length);
  }

  if (a.has("plot")) {
    const std::string dir = a.get("plot");
    if (!make_dir(dir)) {
      std::fprintf(stderr, "error: cannot create the plot folder %s\n", dir.c_str());
      return 1;
    }
    const auto& d = r->data;
    std::vector<double> ex, ey, gx, gy, err_cm, t;
    for (std::size_t k = 0; k < d.est_p.size(); ++k) {
      ex.push_back(d.est_p[k].x());
      ey.push_back(d.est_p[k].y());
      err_cm.push_back(100.0 * r->translation_errors[k]);
      t.push_back(d.t[k] - d.t.front());
    }
    for (const auto& p : gt->poses) {
      gx.push_back(p.p.x());
      gy.push_back(p.p.y());
    }
    char sub[160];
    std::snprintf(sub, sizeof sub, "%zu pairs, alignment %s, ATE rmse %.2f cm, max %.2f cm",
                  r->translation.n, to_string(o.alignment), 100.0 * r->translation.rmse,
                  100.0 * r->translation.max);
    quadnav::plot::figure traj("Trajectory (top view), estimate coloured by ATE", "x [m]", "y [m]");
    traj.equal_aspect(true).subtitle(sub);
    traj.line(gx, gy, "ground truth", "#777777", 1.2, true);
    traj.colored(ex, ey, err_cm, "estimate (aligned)", "translation error [cm]");
    quadnav::plot::figure over("Absolute translation error over time", "t [s]", "error [cm]");
    over.subtitle(sub);
    over.line(t, err_cm, "ATE translation");
    bool ok = traj.save(dir + "/trajectory.svg").ok() && over.save(dir + "/ate_over_time.svg").ok();
    if (rpe) {
      std::vector<double> rt, re;
      for (std::size_t k = 0; k < rpe->index_pairs.size(); ++k) {
        rt.push_back(d.t[rpe->index_pairs[k].first] - d.t.front());
        re.push_back(100.0 * rpe->translation_errors[k]);
      }
      quadnav::plot::figure rf("Relative pose error", "t [s]", "translation error [cm]");
      rf.scatter(rt, re, "RPE per segment");
      ok = ok && rf.save(dir + "/rpe.svg").ok();
    }
    if (!ok) {
      std::fprintf(stderr, "error: writing the figures into %s failed\n", dir.c_str());
      return 1;
    }
    if (!a.flag("json")) std::printf("  figures written to %s/\n", dir.c_str());
  }
  return 0;
}

}  // namespace

QUADNAV_COMMAND("evaluate", "trajectory error (ATE/RPE) like evo and rpg_trajectory_evaluation",
                run_evaluate);
