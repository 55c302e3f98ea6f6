// quadnav track: closed-loop path tracking in simulation. The robot walks a route under the
// regulated pure-pursuit tracker fed by the vision-only pose or by the fused pose, and the
// command reports the TRUE cross-track and heading errors (sim/loop/closed_loop.hpp).
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <sys/stat.h>

#include "cli.hpp"
#include "experiment_images.hpp"
#include "quadnav/sim/loop/closed_loop.hpp"
#include "quadnav/sim/loop/fused_localiser.hpp"
#include "quadnav/sim/loop/loop_models.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/robot.hpp"

namespace {

const char* const k_usage =
    "usage: quadnav track [--route square3m] [--pose-source fused|vision|truth] [--seed S]\n"
    "                     [--seconds T] [--speed V] [--plant go1|planar] [--json] [--plot DIR]\n"
    "       quadnav track --images [--route square3m|corner] [--pose-source ...] [--seed S]\n"
    "                     [--light L,..|--night] [--enhance none|truncated] [--size WxH]\n"
    "                     [--latency S|--latency-measured] [--no-covariance] [--max-blur PX]\n"
    "                     [--no-recovery] [--no-zero-velocity] [--guide-sigma M|off]\n"
    "                     [--textures DIR] [--json|--table]\n\n"
    "Walks the simulated robot around the route (the paper's 3 x 3 m square) under the\n"
    "regulated pure-pursuit tracker at 20 Hz, fed by the pose the chosen source estimates:\n"
    "  vision  the stereo-SLAM-like visual pose stream alone (latest arrived pose, held)\n"
    "  fused   the visual poses fused with the robot's IMU by quadnav's error-state EKF\n"
    "          (fusion::eskf: delayed updates at the exposure time, gate, dropout coasting)\n"
    "  truth   the true pose (the tracker's own error, for reference)\n"
    "and reports the cross-track error (distance of the TRUE pose to the route) and the heading\n"
    "error, as RMSE and max.\n\n"
    "options:\n"
    "  --route NAME        route (default square3m)\n"
    "  --pose-source SRC   fused (default), vision or truth\n"
    "  --seed S            seed of the robot and camera models (default 1)\n"
    "  --seconds T         duration in seconds (default 120)\n"
    "  --speed V           route speed in m/s (default 0.5)\n"
    "  --plant P           go1: sim::robot, the Go1-like robot with the measured trot and the\n"
    "                      eq. 13 IMU, fused by fusion::eskf (default);\n"
    "                      planar: sim::loop::planar_walker with leg odometry and gyro, fused by\n"
    "                      the small planar EKF of sim/loop/loop_models.hpp (a reference)\n"
    "  --json              print one JSON object\n"
    "  --plot DIR          write DIR/track_<source>_seed<S>.svg (path over the route, and the\n"
    "                      cross-track error over time)\n\n"
    "Driven from images (--images; sim/loop/image_loop.hpp): the Go1 walks the rendered patrol\n"
    "hall; each 20 Hz tick renders the stereo pair its cameras see from the TRUE pose (gait\n"
    "vibration, motion blur, the night sensor at low light), quadnav's stereo VO (optional AGC\n"
    "-> ORB -> sub-pixel stereo -> tracker) measures the pose, and the tracker steers on it:\n"
    "vision = the VO pose alone, fused = VO + IMU (fusion::eskf), truth = the true pose (the VO\n"
    "runs alongside). The run ends at the goal (one lap of square3m, or the end of corner).\n"
    "  --images            drive the tracker from rendered images (about 30 ms CPU per tick at\n"
    "                      376x240; --plant and --plot do not apply)\n"
    "  --route corner      with --images also: 3 m, a corner, 1.5 m (a short run)\n"
    "  --light L0,L1,...   light level per route segment in (0, 1] (default 1: day)\n"
    "  --night             the render's night levels 0.12,0.05,0.03,0.08\n"
    "  --enhance E         truncated (the paper's AGC, default) or none\n"
    "  --size WxH          rendered size (default 376x240)\n"
    "  --latency S         VO pose delay after the exposure midpoint (default 0.05 s)\n"
    "  --latency-measured  use half the exposure + the measured VO compute time instead\n"
    "  --no-covariance     fused: the filter's default R instead of the VO covariance\n"
    "  --max-blur PX       yaw-rate limit from the exposure: PX pixels of blur (default 2, 0 off)\n"
    "  --no-recovery       after a VO loss only stand (default: stand 0.5 s, then back up 0.35 m\n"
    "                      along the recorded path at 0.15 m/s and turn up to 0.8 rad towards\n"
    "                      the route, at most 3 times per loss; control/recovery.hpp)\n"
    "  --no-zero-velocity  fused: no zero-velocity updates while the robot stands\n"
    "  --guide-sigma M|off fused: stop walking on the fused pose while its 1-sigma horizontal\n"
    "                      position exceeds M metres (stand with zero-velocity updates until a\n"
    "                      visual pose brings it back); M in [0.001, 100], default 0.1;\n"
    "                      off (or inf) turns the bound off\n"
    "  --textures DIR      photo textures (default tests/data/render)\n"
    "  --table             all rows: true pose by day; VO alone and VO + IMU by day and at\n"
    "                      --light/--night (default --night) without and with AGC (Markdown)\n";

struct recorder {
  std::vector<quadnav::sim::loop::closed_loop_tick>* ticks;
  void operator()(const quadnav::sim::loop::closed_loop_tick& t) { ticks->push_back(t); }
};

bool write_svg(const std::string& path, const quadnav::control::route& r,
               const std::vector<quadnav::sim::loop::closed_loop_tick>& ticks,
               const std::string& title) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) return false;
  // Left panel: the path over the route (metres); right panel: cross-track over time.
  double xmin = 1e9, xmax = -1e9, ymin = 1e9, ymax = -1e9;
  for (std::size_t i = 0; i < r.segment_count(); ++i) {
    xmin = std::fmin(xmin, r.segment(i).x0);
    xmax = std::fmax(xmax, r.segment(i).x0);
    ymin = std::fmin(ymin, r.segment(i).y0);
    ymax = std::fmax(ymax, r.segment(i).y0);
  }
  for (const auto& t : ticks) {
    xmin = std::fmin(xmin, t.truth.x);
    xmax = std::fmax(xmax, t.truth.x);
    ymin = std::fmin(ymin, t.truth.y);
    ymax = std::fmax(ymax, t.truth.y);
  }
  const double pad = 0.3;
  xmin -= pad, xmax += pad, ymin -= pad, ymax += pad;
  const double side = std::fmax(xmax - xmin, ymax - ymin);
  const double W = 420.0, ox = 50.0, oy = 80.0;
  auto px = [&](double x) { return ox + (x - xmin) / side * W; };
  auto py = [&](double y) { return oy + W - (y - ymin) / side * W; };
  std::fprintf(f,
               "<svg xmlns='http://www.w3.org/2000/svg' width='1000' height='570' "
               "font-family='sans-serif' font-size='13'>\n<rect width='1000' height='570' "
               "fill='white'/>\n<text x='20' y='25' font-size='16'>%s</text>\n",
               title.c_str());
  std::fprintf(f,
               "<rect x='%.1f' y='%.1f' width='%.1f' height='%.1f' fill='none' stroke='#888'/>\n",
               ox, oy, W, W);
  // Route.
  std::fprintf(
      f, "<polyline fill='none' stroke='#999' stroke-width='6' stroke-opacity='0.5' points='");
  for (std::size_t i = 0; i < r.segment_count(); ++i)
    std::fprintf(f, "%.1f,%.1f ", px(r.segment(i).x0), py(r.segment(i).y0));
  if (r.closed()) std::fprintf(f, "%.1f,%.1f", px(r.segment(0).x0), py(r.segment(0).y0));
  std::fprintf(f, "'/>\n");
  // True path and estimate.
  std::fprintf(
      f, "<polyline fill='none' stroke='#d62728' stroke-width='1' stroke-opacity='0.6' points='");
  for (std::size_t i = 0; i < ticks.size(); i += 2)
    if (ticks[i].has_estimate)
      std::fprintf(f, "%.1f,%.1f ", px(ticks[i].estimate.x), py(ticks[i].estimate.y));
  std::fprintf(f, "'/>\n<polyline fill='none' stroke='#1f77b4' stroke-width='1.5' points='");
  for (std::size_t i = 0; i < ticks.size(); i += 2)
    std::fprintf(f, "%.1f,%.1f ", px(ticks[i].truth.x), py(ticks[i].truth.y));
  std::fprintf(f, "'/>\n");
  for (int k = 0; k <= 4; ++k) {
    const double v = xmin + side * k / 4.0;
    std::fprintf(f, "<text x='%.1f' y='%.1f' text-anchor='middle'>%.1f</text>\n", px(v),
                 oy + W + 18, v);
    const double w = ymin + side * k / 4.0;
    std::fprintf(f, "<text x='%.1f' y='%.1f' text-anchor='end'>%.1f</text>\n", ox - 6, py(w) + 4,
                 w);
  }
  std::fprintf(f, "<text x='%.1f' y='%.1f' text-anchor='middle'>x (m)</text>\n", ox + W / 2,
               oy + W + 36);
  std::fprintf(f,
               "<line x1='%.1f' y1='48' x2='%.1f' y2='48' stroke='#1f77b4' stroke-width='2'/>"
               "<text x='%.1f' y='52'>true path</text>\n",
               ox, ox + 25, ox + 30);
  std::fprintf(f,
               "<line x1='%.1f' y1='48' x2='%.1f' y2='48' stroke='#d62728' stroke-width='2'/>"
               "<text x='%.1f' y='52'>pose seen by the tracker</text>\n",
               ox + 120, ox + 145, ox + 150);
  // Right panel: cross-track over time.
  const double gx = 560.0, gy = 80.0, gw = 400.0, gh = W;
  double tmax = ticks.empty() ? 1.0 : ticks.back().t;
  double cmax = 0.05;
  for (const auto& t : ticks) cmax = std::fmax(cmax, t.cross_track);
  cmax *= 1.1;
  std::fprintf(f,
               "<rect x='%.1f' y='%.1f' width='%.1f' height='%.1f' fill='none' stroke='#888'/>\n",
               gx, gy, gw, gh);
  std::fprintf(f, "<polyline fill='none' stroke='#1f77b4' stroke-width='1' points='");
  for (const auto& t : ticks)
    std::fprintf(f, "%.1f,%.1f ", gx + t.t / tmax * gw, gy + gh - t.cross_track / cmax * gh);
  std::fprintf(f, "'/>\n");
  for (int k = 0; k <= 4; ++k) {
    std::fprintf(f, "<text x='%.1f' y='%.1f' text-anchor='middle'>%.0f</text>\n", gx + gw * k / 4.0,
                 gy + gh + 18, tmax * k / 4.0);
    std::fprintf(f, "<text x='%.1f' y='%.1f' text-anchor='end'>%.3f</text>\n", gx - 6,
                 gy + gh - gh * k / 4.0 + 4, cmax * k / 4.0);
  }
  std::fprintf(f, "<text x='%.1f' y='%.1f' text-anchor='middle'>time (s)</text>\n", gx + gw / 2,
               gy + gh + 36);
  std::fprintf(f, "<text x='%.1f' y='%.1f'>cross-track error of the true pose (m)</text>\n", gx,
               gy - 8);
  std::fprintf(f, "</svg>\n");
  return std::fclose(f) == 0;
}

bool parse_light_levels(const std::string& s, std::vector<double>& out) {
  out.clear();
  std::size_t pos = 0;
  while (pos <= s.size()) {
    const std::size_t comma = std::min(s.find(',', pos), s.size());
    const std::string item = s.substr(pos, comma - pos);
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !(v > 0.0 && v <= 1.0)) return false;
    out.push_back(v);
    pos = comma + 1;
  }
  return !out.empty();
}

int run_track_images(quadnav_cli::args& a) {
  quadnav_cli::image_track_options o;
  o.route = a.get("route", "square3m");
  o.source = a.get("pose-source", "fused");
  o.seed = a.get_int("seed", 1, 0, 2147483647L);
  o.seconds = a.get_double("seconds", 120.0, 1.0, 36000.0);
  o.speed = a.get_double("speed", 0.5, 0.05, 1.0);
  o.enhance = a.get("enhance", "truncated");
  o.latency = a.get_double("latency", 0.05, 0.0, 0.5);
  o.latency_from_compute = a.flag("latency-measured");
  o.covariance = !a.flag("no-covariance");
  o.max_blur_px = a.get_double("max-blur", 2.0, 0.0, 100.0);
  o.recovery = !a.flag("no-recovery");
  o.zero_velocity = !a.flag("no-zero-velocity");
  if (a.has("guide-sigma")) {
    // A bound in metres, or off / inf: no bound (the default is image_loop_config's 0.1 m).
    const std::string g = a.get("guide-sigma");
    char* end = nullptr;
    const double v = std::strtod(g.c_str(), &end);
    if (g == "off" || g == "inf")
      o.max_guide_sigma = std::numeric_limits<double>::infinity();
    else if (!g.empty() && *end == '\0' && v >= 0.001 && v <= 100.0)
      o.max_guide_sigma = v;
    else
      a.fail("--guide-sigma expects metres in [0.001, 100] or off, got '" + g + "'");
  }
  o.textures = a.get("textures", o.textures);
  if (a.has("size") && (std::sscanf(a.get("size").c_str(), "%dx%d", &o.width, &o.height) != 2 ||
                        o.width < 64 || o.height < 64 || o.width > 4096 || o.height > 4096))
    a.fail("--size expects WxH with sides in [64, 4096]");
  if (a.flag("night")) o.light = {0.12, 0.05, 0.03, 0.08};
  if (a.has("light") && !parse_light_levels(a.get("light"), o.light))
    a.fail("--light expects comma-separated levels in (0, 1]");
  if (o.source != "fused" && o.source != "vision" && o.source != "truth")
    a.fail("--pose-source expects fused, vision or truth, got '" + o.source + "'");
  if (o.enhance != "none" && o.enhance != "truncated")
    a.fail("--enhance expects none or truncated, got '" + o.enhance + "'");
  if (o.route != "square3m" && o.route != "corner")
    a.fail("--route with --images expects square3m or corner, got '" + o.route + "'");
  if (a.has("plot")) a.fail("--plot does not apply with --images");
  if (a.ok() && !a.positional().empty()) a.fail("unexpected argument '" + a.positional()[0] + "'");
  const int early = quadnav_cli::handle_help_and_errors(a, k_usage);
  if (early >= 0) return early;
  std::string err;
  if (a.flag("table")) {
    const std::vector<double> night =
        o.light.empty() ? std::vector<double>{0.12, 0.05, 0.03, 0.08} : o.light;
    const std::string md = quadnav_cli::image_tracking_table(o, night, err);
    if (md.empty()) {
      std::fprintf(stderr, "error: %s\n", err.c_str());
      return 1;
    }
    std::printf("%s", md.c_str());
    return 0;
  }
  quadnav_cli::image_track_result t;
  if (!quadnav_cli::run_image_track(o, t, err)) {
    std::fprintf(stderr, "error: %s\n", err.c_str());
    return 1;
  }
  const auto& r = t.r;
  const std::string light = quadnav_cli::images_detail::light_text(o.light);
  if (a.flag("json")) {
    // The fused guide's largest horizontal 1-sigma (m); null when the localiser reports none.
    char sigma_buf[32] = "null";
    if (std::isfinite(r.guide_sigma_max))
      std::snprintf(sigma_buf, sizeof sigma_buf, "%.4f", r.guide_sigma_max);
    const std::string sigma_max = sigma_buf;
    // The bound in effect (m); null when it is off.
    char bound_buf[32] = "null";
    if (std::isfinite(o.max_guide_sigma))
      std::snprintf(bound_buf, sizeof bound_buf, "%.4f", o.max_guide_sigma);
    const std::string bound = bound_buf;
    std::printf(
        "{\"route\": \"%s\", \"pose_source\": \"%s\", \"images\": true, \"seed\": %ld, "
        "\"size\": \"%dx%d\", \"light\": \"%s\", \"enhance\": \"%s\", \"latency\": %.4f, "
        "\"latency_measured\": %s, "
        "\"cross_track\": {\"rmse\": %.6f, \"max\": %.6f}, "
        "\"heading_error\": {\"rmse\": %.6f, \"max\": %.6f}, "
        "\"estimate_error\": {\"rmse\": %.6f, \"max\": %.6f}, "
        "\"vo_error\": {\"rmse\": %.6f, \"max\": %.6f}, \"completed\": %s, \"goal_reached\": %s, "
        "\"goal_time\": %.3f, \"true_goal_distance\": %.4f, \"progress\": %.3f, "
        "\"frames\": %zu, \"tracked\": %zu, \"lost\": %zu, \"not_started\": %zu, "
        "\"initialized\": %zu, \"relocalized\": %zu, \"reinitialized\": %zu, \"night_frames\": "
        "%zu, "
        "\"held_ticks\": %zu, \"stale_ticks\": %zu, \"ticks_without_estimate\": %zu, "
        "\"recovery\": {\"enabled\": %s, \"corners_rounded\": %zu, \"losses\": %zu, "
        "\"recoveries\": %zu, \"recovered\": %zu, "
        "\"lost_seconds\": %.2f, \"backed_m\": %.3f, \"turned_rad\": %.3f, \"lost_predictions\": "
        "%zu}, "
        "\"zero_velocity\": {\"available\": %s, \"stand_ticks\": %zu, \"updates\": %zu, "
        "\"recovered\": %zu, \"gated\": %zu, \"refused\": %zu}, "
        "\"guide\": {\"bound\": %s, \"sigma_max\": %s, \"untrusted_ticks\": %zu}, "
        "\"vo_ms\": {\"mean\": %.3f, \"max\": %.3f}, "
        "\"localiser\": \"%s\", \"covariance\": \"%s\", "
        "\"filter\": {\"accepted\": %zu, \"rejected\": %zu, \"reanchors\": %zu, \"resets\": %zu}, "
        "\"wall_seconds\": %.2f}\n",
        o.route.c_str(), o.source.c_str(), o.seed, o.width, o.height, light.c_str(),
        o.enhance.c_str(), o.latency, o.latency_from_compute ? "true" : "false",
        r.loop.cross_track.rmse(), r.loop.cross_track.max_abs, r.loop.heading.rmse(),
        r.loop.heading.max_abs, r.loop.estimate_error.rmse(), r.loop.estimate_error.max_abs,
        r.vo_error.rmse(), r.vo_error.max_abs, r.completed() ? "true" : "false",
        r.goal_reached ? "true" : "false", r.goal_reached ? r.goal_time : -1.0,
        r.true_goal_distance, r.loop.progress, r.frames, r.tracked, r.lost, r.not_started,
        r.initialized, r.relocalized, r.reinitialized, r.night_frames, r.held_ticks, r.stale_ticks,
        r.loop.ticks_without_estimate, o.recovery ? "true" : "false", r.corners_rounded,
        r.recovery.losses, r.recovery.recoveries, r.recovery.recovered, r.recovery.lost_seconds,
        r.recovery.backed_distance, r.recovery.turned_angle, r.lost_predictions,
        t.zero_velocity_available ? "true" : "false", r.stand_updates, t.zero_velocity_updates,
        t.zero_velocity_recovered, t.zero_velocity_gated, t.zero_velocity_refused, bound.c_str(),
        sigma_max.c_str(), r.untrusted_ticks, r.mean_compute_ms(), r.compute_ms_max,
        t.localiser.c_str(), t.covariance.c_str(), t.filter_accepted, t.filter_rejected,
        t.filter_reanchors, t.filter_resets, t.wall_seconds);
    return 0;
  }
  std::printf("route %s (%.1f m), pose source %s from rendered images (%dx%d), seed %ld\n",
              o.route.c_str(), t.route_length, o.source.c_str(), o.width, o.height, o.seed);
  std::printf("  light            %s, enhancement %s, latency %.0f ms%s\n", light.c_str(),
              o.enhance.c_str(), 1e3 * o.latency,
              o.latency_from_compute ? " (measured)" : " (configured)");
  std::printf("  localiser        %s; R: %s\n", t.localiser.c_str(), t.covariance.c_str());
  std::printf("  cross-track      RMSE %.4f m   max %.4f m\n", r.loop.cross_track.rmse(),
              r.loop.cross_track.max_abs);
  std::printf("  heading error    RMSE %.4f rad max %.4f rad\n", r.loop.heading.rmse(),
              r.loop.heading.max_abs);
  std::printf("  estimate error   RMSE %.4f m   max %.4f m (planar, what the tracker saw)\n",
              r.loop.estimate_error.rmse(), r.loop.estimate_error.max_abs);
  std::printf("  VO error         RMSE %.4f m   max %.4f m (3-D, route frame, tracked frames)\n",
              r.vo_error.rmse(), r.vo_error.max_abs);
  std::printf("  route            %s (goal %s, truth %.3f m from it), progress %.2f m\n",
              r.completed() ? "completed" : "NOT completed",
              r.goal_reached ? "reached" : "not reached", r.true_goal_distance, r.loop.progress);
  std::printf(
      "  frames           %zu, tracked %zu (%.1f %%), lost %zu, before start %zu, night %zu\n",
      r.frames, r.tracked, 100.0 * r.tracked_share(), r.lost, r.not_started, r.night_frames);
  std::printf(
      "  VO events        initialised %zu, relocalised %zu, re-initialised %zu; held ticks %zu\n",
      r.initialized, r.relocalized, r.reinitialized, r.held_ticks);
  std::printf("  recovery         %s: losses %zu, recoveries %zu, recovered %zu, %.1f s lost\n",
              o.recovery ? "on" : "off", r.recovery.losses, r.recovery.recoveries,
              r.recovery.recovered, r.recovery.lost_seconds);
  if (std::isfinite(r.guide_sigma_max)) {
    char bound_text[32] = "off";
    if (std::isfinite(o.max_guide_sigma))
      std::snprintf(bound_text, sizeof bound_text, "%.3f m", o.max_guide_sigma);
    std::printf("  guide sigma      bound %s, largest %.4f m, untrusted ticks %zu\n", bound_text,
                r.guide_sigma_max, r.untrusted_ticks);
  }
  std::printf("  VO compute       %.2f ms mean, %.2f ms max per frame; run %.1f s wall\n",
              r.mean_compute_ms(), r.compute_ms_max, t.wall_seconds);
  return 0;
}

int run_track(int argc, char** argv) {
  quadnav_cli::args a(argc, argv,
                      {"route", "pose-source", "seed", "seconds", "speed", "plot", "plant", "light",
                       "enhance", "size", "latency", "max-blur", "textures", "guide-sigma"},
                      {"json", "images", "night", "latency-measured", "no-covariance", "table",
                       "no-recovery", "no-zero-velocity"});
  if (a.flag("images")) return run_track_images(a);
  for (const char* o :
       {"light", "enhance", "size", "latency", "max-blur", "textures", "guide-sigma"})
    if (a.has(o)) a.fail(std::string("--") + o + " needs --images");
  for (const char* o :
       {"night", "latency-measured", "no-covariance", "table", "no-recovery", "no-zero-velocity"})
    if (a.flag(o)) a.fail(std::string("--") + o + " needs --images");
  const long seed = a.get_int("seed", 1, 0, 2147483647L);
  const double seconds = a.get_double("seconds", 120.0, 1.0, 36000.0);
  const double speed = a.get_double("speed", 0.5, 0.05, 1.0);
  const std::string source = a.get("pose-source", "fused");
  const std::string route_name = a.get("route", "square3m");
  if (a.ok() && source != "fused" && source != "vision" && source != "truth") {
    a.fail("--pose-source expects fused, vision or truth, got '" + source + "'");
  }
  const std::string plant = a.get("plant", "go1");
  if (a.ok() && plant != "planar" && plant != "go1") {
    a.fail("--plant expects planar or go1, got '" + plant + "'");
  }
  if (a.ok() && !a.positional().empty()) a.fail("unexpected argument '" + a.positional()[0] + "'");
  const int early = quadnav_cli::handle_help_and_errors(a, k_usage);
  if (early >= 0) return early;

  using namespace quadnav;
  using namespace quadnav::control;
  using namespace quadnav::sim::loop;
  auto r = named_route(route_name.c_str(), speed);
  if (!r) {
    std::fprintf(stderr, "error: --route %s: %s\n\n%s", route_name.c_str(), r.error().message(),
                 k_usage);
    return 2;
  }
  pure_pursuit pp;
  if (!pp.set_route(*r).ok()) return 1;
  const auto useed = static_cast<std::uint64_t>(seed);
  const route_segment& s0 = r->segment(0);
  pose2d start;
  start.x = s0.x0;
  start.y = s0.y0;
  start.yaw = s0.heading;
  planar_walker robot(planar_walker_params{}, start, useed);
  sim::robot_params go1_params;
  go1_params.x0 = start.x;
  go1_params.y0 = start.y;
  go1_params.yaw0 = start.yaw;
  sim::robot go1(go1_params, useed);
  const sim::visual_pose_params vp{};
  sim::visual_pose_model camera(vp, useed);
  closed_loop_config cfg;
  cfg.seconds = seconds;
  closed_loop_result res;
  std::vector<closed_loop_tick> ticks;
  ticks.reserve(static_cast<std::size_t>(seconds * cfg.rate_hz) + 1);
  recorder rec{&ticks};
  status st;
  std::string filter_summary;
  if (plant == "go1") {
    if (source == "fused") {
      // The filter assumes the simulated IMU's densities and the visual model's per-frame
      // scatter (white noise plus the rms of the gait-locked vibration).
      eskf_localiser_params lp;
      lp.filter.imu = go1_params.imu_noise;
      lp.filter.gravity = go1_params.gravity;
      lp.filter.pose_position_sigma =
          std::sqrt(vp.position_noise * vp.position_noise +
                    0.5 * vp.vibration_position * vp.vibration_position);
      lp.filter.pose_rotation_sigma =
          std::sqrt(vp.rotation_noise * vp.rotation_noise +
                    0.5 * vp.vibration_rotation * vp.vibration_rotation);
      auto loc = std::make_unique<eskf_localiser<>>(lp);
      st = run_closed_loop(go1, *loc, camera, pp, cfg, res, rec);
      const auto& fs = loc->filter().stats();
      char buf[256];
      std::snprintf(buf, sizeof buf,
                    "{\"accepted\": %u, \"rejected\": %u, \"reanchors\": %u, \"recoveries\": %u, "
                    "\"imu_refused\": %zu, \"poses_refused\": %zu}",
                    fs.poses_accepted, fs.poses_rejected, fs.reanchors, fs.recoveries,
                    loc->stats().imu_refused, loc->stats().poses_refused);
      filter_summary = buf;
    } else if (source == "vision") {
      vision_localiser loc;
      st = run_closed_loop(go1, loc, camera, pp, cfg, res, rec);
    } else {
      truth_localiser<sim::robot> loc{&go1};
      st = run_closed_loop(go1, loc, camera, pp, cfg, res, rec);
    }
  } else if (source == "vision") {
    vision_localiser loc;
    st = run_closed_loop(robot, loc, camera, pp, cfg, res, rec);
  } else if (source == "fused") {
    planar_fusion loc;
    st = run_closed_loop(robot, loc, camera, pp, cfg, res, rec);
  } else {
    truth_localiser<planar_walker> loc{&robot};
    st = run_closed_loop(robot, loc, camera, pp, cfg, res, rec);
  }
  if (!st.ok()) {
    std::fprintf(stderr, "error: the closed loop stopped: %s (%s)\n", st.message(),
                 to_string(st.code()));
    return 1;
  }
  const char* localiser = source == "vision"  ? "vision_localiser (latest visual pose, held)"
                          : source == "truth" ? "ground truth"
                          : plant == "go1"    ? "eskf_localiser (fusion::eskf, IMU + visual poses)"
                                              : "planar_fusion (odometry + gyro + visual EKF)";
  std::string plot_path;
  if (a.has("plot")) {
    const std::string dir = a.get("plot");
    ::mkdir(dir.c_str(), 0755);
    plot_path = dir + "/track_" + source + "_seed" + std::to_string(seed) + ".svg";
    char title[256];
    std::snprintf(
        title, sizeof title,
        "quadnav track: %s, pose source %s, seed %ld: cross-track RMSE %.3f m, max %.3f m",
        route_name.c_str(), source.c_str(), seed, res.cross_track.rmse(), res.cross_track.max_abs);
    if (!write_svg(plot_path, *r, ticks, title)) {
      std::fprintf(stderr, "error: cannot write %s\n", plot_path.c_str());
      return 1;
    }
  }
  const double laps = res.progress / r->length();
  if (a.flag("json")) {
    std::printf(
        "{\"route\": \"%s\", \"pose_source\": \"%s\", \"seed\": %ld, \"seconds\": %.3f, "
        "\"rate_hz\": %.1f, \"cross_track\": {\"rmse\": %.6f, \"max\": %.6f}, "
        "\"heading_error\": {\"rmse\": %.6f, \"max\": %.6f}, "
        "\"estimate_error\": {\"rmse\": %.6f, \"max\": %.6f}, \"progress\": %.3f, "
        "\"laps\": %.3f, \"visual_poses\": %zu, \"ticks_without_estimate\": %zu, "
        "\"plant\": \"%s\", \"localiser\": \"%s\"%s%s%s%s%s}\n",
        route_name.c_str(), source.c_str(), seed, seconds, cfg.rate_hz, res.cross_track.rmse(),
        res.cross_track.max_abs, res.heading.rmse(), res.heading.max_abs, res.estimate_error.rmse(),
        res.estimate_error.max_abs, res.progress, laps, res.visual_received,
        res.ticks_without_estimate, plant == "go1" ? "sim::robot" : "planar_walker", localiser,
        plot_path.empty() ? "" : ", \"plot\": \"", plot_path.c_str(), plot_path.empty() ? "" : "\"",
        filter_summary.empty() ? "" : ", \"filter\": ", filter_summary.c_str());
  } else {
    std::printf("route %s (%.1f m%s), pose source %s, seed %ld, %.0f s at %.0f Hz\n",
                route_name.c_str(), r->length(), r->closed() ? " loop" : "", source.c_str(), seed,
                seconds, cfg.rate_hz);
    std::printf("  plant            %s\n", plant == "go1" ? "sim::robot (Go1-like trot, eq. 13 IMU)"
                                                          : "planar_walker (leg odometry, gyro)");
    std::printf("  localiser        %s\n", localiser);
    std::printf("  cross-track      RMSE %.4f m   max %.4f m\n", res.cross_track.rmse(),
                res.cross_track.max_abs);
    std::printf("  heading error    RMSE %.4f rad max %.4f rad (corners included)\n",
                res.heading.rmse(), res.heading.max_abs);
    std::printf("  estimate error   RMSE %.4f m   max %.4f m\n", res.estimate_error.rmse(),
                res.estimate_error.max_abs);
    std::printf("  progress         %.2f m (%.2f laps), %zu visual poses\n", res.progress, laps,
                res.visual_received);
    if (!filter_summary.empty()) std::printf("  filter poses     %s\n", filter_summary.c_str());
    if (!plot_path.empty()) std::printf("  plot             %s\n", plot_path.c_str());
  }
  return 0;
}

}  // namespace

QUADNAV_COMMAND("track", "closed-loop path tracking on the simulated patrol (vision vs fused pose)",
                run_track);
