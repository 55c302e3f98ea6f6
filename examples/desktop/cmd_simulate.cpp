// quadnav simulate: a Go1-like patrol with the trot's oscillation, an eq. 13 IMU and the
// stereo-SLAM-like visual pose stream, written as EuRoC/TUM files.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "cli.hpp"
#include "quadnav/plot/svg.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/patrol_io.hpp"

namespace {

const char* k_usage =
    "usage: quadnav simulate --out DIR [options]\n"
    "\n"
    "Simulates a Go1-like quadruped walking a route (the paper's 3 x 3 m square by default) with\n"
    "the trot's oscillation measured on a real Go1, an IMU per eq. 13 and a 20 Hz "
    "stereo-SLAM-like\n"
    "pose stream (docs/simulator.md). Seeded and bit-reproducible. Writes into DIR:\n"
    "  imu0.csv             IMU, EuRoC/ASL csv (ns, gyro, accel)\n"
    "  groundtruth.csv      EuRoC ground truth (p, q, v, true biases) at the IMU rate\n"
    "  groundtruth_tum.txt  the same poses, TUM\n"
    "  visual_poses_tum.txt published visual poses at their exposure times, TUM\n"
    "  visual_poses.csv     every frame: exposure and arrival time, validity, flags, pose, camera "
    "z\n"
    "  run.txt              the settings and the seed\n"
    "\n"
    "options:\n"
    "  --route square3m|FILE  the route: the 3 x 3 m square, or a file of 'x y' lines (default "
    "square3m)\n"
    "  --open                 the route FILE is open (walked once, stopping at the end)\n"
    "  --seconds S            duration (default 120)\n"
    "  --seed N               random seed (default 1)\n"
    "  --speed V              walking speed in m/s (default 0.4)\n"
    "  --imu-rate HZ          IMU rate, 200-500 typical (default 400)\n"
    "  --camera-rate HZ       visual pose rate (default 20)\n"
    "  --dark A:B[,C:D...]    explicit dark stretches in seconds (no visual poses)\n"
    "  --perfect-vision       switch every visual error term off\n"
    "  --plot                 also write trajectory.svg and camera_height.svg into DIR\n"
    "  --images               render the patrol as an EuRoC-format stereo folder instead (the\n"
    "                         same as `quadnav render`; the other options are then render's:\n"
    "                         --out --seconds --seed --night --light --size ...; see\n"
    "                         `quadnav render --help`)\n";

bool make_dir(const std::string& d) {
  struct stat st {};
  if (::stat(d.c_str(), &st) == 0) return S_ISDIR(st.st_mode);
  return ::mkdir(d.c_str(), 0755) == 0;
}

/// `simulate --images ...`: hands the remaining options to the registered render command.
int forward_to_render(int argc, char** argv) {
  auto& reg = quadnav_cli::registry();
  const auto it = reg.find("render");
  if (it == reg.end()) {
    std::fprintf(stderr, "error: --images needs the render command, which is not built in\n");
    return 2;
  }
  std::vector<char*> rest;
  static char name[] = "render";
  rest.push_back(name);
  for (int i = 1; i < argc; ++i)
    if (std::string(argv[i]) != "--images") rest.push_back(argv[i]);
  rest.push_back(nullptr);
  return it->second.run(static_cast<int>(rest.size()) - 1, rest.data());
}

int run_simulate(int argc, char** argv) {
  using namespace quadnav;
  for (int i = 1; i < argc; ++i)
    if (std::string(argv[i]) == "--images") return forward_to_render(argc, argv);
  quadnav_cli::args a(
      argc, argv, {"route", "seconds", "seed", "speed", "imu-rate", "camera-rate", "dark", "out"},
      {"open", "perfect-vision", "plot"});
  if (const int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  if (!a.has("out")) a.fail("--out DIR is required");
  sim::patrol_config c;
  c.duration = a.get_double("seconds", 120.0, 0.1, 36000.0);
  const long seed = a.get_int("seed", 1, 0, 2147483647L);
  c.speed = a.get_double("speed", 0.4, 0.01, 3.0);
  c.imu_rate = a.get_double("imu-rate", 400.0, 50.0, 2000.0);
  c.camera_rate = a.get_double("camera-rate", 20.0, 0.1, 200.0);
  if (a.flag("perfect-vision")) c.visual = sim::visual_pose_params::perfect();
  const std::string route = a.get("route", "square3m");
  if (route != "square3m") {
    metrics::error_text err;
    auto pts = sim::read_route_points(route, &err);
    if (pts.has_value())
      c.route = std::move(*pts);
    else
      a.fail(err.c_str());
    c.closed = !a.flag("open");
  }
  if (a.has("dark")) {
    std::stringstream ss(a.get("dark"));
    std::string item;
    while (std::getline(ss, item, ',')) {
      const auto colon = item.find(':');
      char* e1 = nullptr;
      char* e2 = nullptr;
      const double b = std::strtod(item.c_str(), &e1);
      const double e =
          colon == std::string::npos ? 0.0 : std::strtod(item.c_str() + colon + 1, &e2);
      if (colon == std::string::npos || !(e > b) ||
          !c.visual.dark_intervals.push_back(sim::time_interval{b, e})) {
        a.fail("--dark expects up to 16 intervals A:B with B > A");
        break;
      }
    }
  }
  if (const int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  const std::string dir = a.get("out");
  if (!make_dir(dir)) {
    std::fprintf(stderr, "error: cannot create %s\n", dir.c_str());
    return 1;
  }
  auto d = sim::simulate_patrol(c, static_cast<std::uint64_t>(seed));
  if (!d) {
    std::fprintf(stderr, "error: %s\n", d.error().message());
    return 1;
  }
  const metrics::trajectory vis = sim::visual_trajectory(d->visual);
  bool ok = sim::write_euroc_imu_csv(dir + "/imu0.csv", d->imu).ok() &&
            metrics::write_euroc_csv(dir + "/groundtruth.csv", d->ground_truth).ok() &&
            metrics::write_tum(dir + "/groundtruth_tum.txt", d->ground_truth).ok() &&
            metrics::write_tum(dir + "/visual_poses_tum.txt", vis).ok() &&
            sim::write_visual_csv(dir + "/visual_poses.csv", d->visual, d->camera_height).ok();
  std::size_t dark = 0, outliers = 0, relocs = 0;
  for (const auto& m : d->visual) {
    if (!m.valid) ++dark;
    if ((m.flags & sim::visual_flag_outlier) != 0) ++outliers;
    if ((m.flags & sim::visual_flag_relocalised) != 0) ++relocs;
  }
  if (std::FILE* f = std::fopen((dir + "/run.txt").c_str(), "wb")) {
    std::fprintf(
        f,
        "quadnav simulate\nseed %ld\nroute %s (%s)\nseconds %.17g\nspeed %.17g m/s\n"
        "imu_rate %.17g Hz\ncamera_rate %.17g Hz\ngait stride %.17g Hz (Go1, measured)\n"
        "imu noise: gyro %.6g rad/s/sqrt(Hz), accel %.6g m/s^2/sqrt(Hz), gyro walk %.6g, "
        "accel walk %.6g\nvisual frames %zu, dark %zu, outliers %zu, relocalisations %zu\n",
        seed, route.c_str(), c.closed ? "closed" : "open", c.duration, c.speed, c.imu_rate,
        c.camera_rate, c.gait.stride_frequency, c.imu_noise.gyro_noise_density,
        c.imu_noise.accel_noise_density, c.imu_noise.gyro_random_walk,
        c.imu_noise.accel_random_walk, d->visual.size(), dark, outliers, relocs);
    ok = std::fclose(f) == 0 && ok;
  } else {
    ok = false;
  }
  if (a.flag("plot")) {
    std::vector<double> gx, gy, vx, vy, ht, hz;
    for (std::size_t k = 0; k < d->ground_truth.size(); k += 4) {
      gx.push_back(d->ground_truth.poses[k].p.x());
      gy.push_back(d->ground_truth.poses[k].p.y());
    }
    for (const auto& p : vis.poses) {
      vx.push_back(p.p.x());
      vy.push_back(p.p.y());
    }
    // six seconds of steady walking at the IMU rate (20 Hz samples would alias the 4 Hz bob)
    const double t0 = std::min(10.0, 0.5 * c.duration), t1 = std::min(c.duration, t0 + 6.0);
    for (const auto& g : d->ground_truth.poses) {
      if (g.t < t0 || g.t > t1) continue;
      ht.push_back(g.t);
      hz.push_back(100.0 * (g.p + g.q * c.body_p_camera).z());
    }
    plot::figure tf("Simulated patrol (top view)", "x [m]", "y [m]");
    tf.equal_aspect(true).subtitle("seed " + std::to_string(seed));
    tf.scatter(vx, vy, "visual poses", "", 1.6).line(gx, gy, "ground truth", "#222222", 1.0);
    plot::figure hf("Camera height while walking (cf. paper fig. 3)", "t [s]",
                    "camera height [cm]");
    hf.subtitle("six seconds of steady walking, gait measured on the real Go1 log");
    hf.line(ht, hz, "camera z (ground truth)");
    ok = ok && tf.save(dir + "/trajectory.svg").ok() && hf.save(dir + "/camera_height.svg").ok();
  }
  if (!ok) {
    std::fprintf(stderr, "error: writing the files into %s failed\n", dir.c_str());
    return 1;
  }
  std::printf(
      "simulated %.1f s (seed %ld): %zu IMU samples at %.0f Hz, %zu camera frames (%zu dark, "
      "%zu outliers, %zu relocalisation jumps) -> %s/\n",
      c.duration, seed, d->imu.size(), c.imu_rate, d->visual.size(), dark, outliers, relocs,
      dir.c_str());
  return 0;
}

}  // namespace

QUADNAV_COMMAND("simulate", "Go1-like patrol: IMU (eq. 13), visual poses, ground truth",
                run_simulate);
