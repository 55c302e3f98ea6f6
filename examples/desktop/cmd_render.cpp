// quadnav render: the simulated Go1 patrol seen by a rendered stereo pair, written as an
// EuRoC-format folder (cam0, cam1, imu0, ground truth), images, IMU and ground truth all from
// one trajectory (sim::patrol_motion / sim::simulate_patrol).
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <chrono>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <sys/stat.h>
#include <thread>
#include <vector>

#include "cli.hpp"
#include "hall_textures.hpp"
#include "quadnav/control/route.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/render/euroc_writer.hpp"
#include "quadnav/render/scene.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/patrol_io.hpp"

namespace {

const char* const k_usage =
    "usage: quadnav render --out DIR [--route square3m] [--seconds T] [--seed S] [--night]\n"
    "                      [--light L0,L1,...] [--size WxH] [--rate HZ] [--imu-rate HZ]\n"
    "                      [--subframes N] [--scene hall|room] [--textures DIR] [--threads 1|2]\n"
    "                      [--distort]\n\n"
    "Renders the simulated Go1 patrol of the 3 x 3 m square with a calibrated stereo pair\n"
    "(EuRoC-like pinhole, 11 cm baseline, on the Go1's head, gait vibration included) in a\n"
    "textured scene of real photographs, and writes an EuRoC-format folder:\n"
    "  DIR/mav0/cam0|cam1/data/<t_ns>.png, data.csv, sensor.yaml\n"
    "  DIR/mav0/imu0/data.csv, sensor.yaml      eq. 13 IMU of the same trajectory\n"
    "  DIR/mav0/state_groundtruth_estimate0/data.csv   body (= IMU) poses, v, true biases\n"
    "  DIR/mav0/body.yaml, DIR/groundtruth_tum.txt (body poses at the IMU rate, TUM)\n"
    "  DIR/render_frames.csv   per frame: t_ns, light, exposure [s], collected fraction, night\n"
    "Time stamps are the simulation time + 1 s (EuRoC readers need positive stamps).\n\n"
    "  --seconds T     duration (default 10)\n"
    "  --seed S        seed of the scene dressing, IMU noise and sensor noise (default 1)\n"
    "  --night         dark stretches: light levels 0.12, 0.05, 0.03, 0.08 on the four sides\n"
    "  --light L,...   light level per route segment in (0, 1] (overrides --night; default 1)\n"
    "  --size WxH      image size (default 752x480; the intrinsics scale with it)\n"
    "  --rate HZ       camera rate (default 20)\n"
    "  --imu-rate HZ   IMU rate (default 200, as EuRoC)\n"
    "  --subframes N   renders averaged per frame for motion blur (default 4)\n"
    "  --scene S       hall (ring corridor, room and steps; default) or room (one box room)\n"
    "  --textures DIR  folder of the photo textures (default tests/data/render, from the\n"
    "                 working directory: run it from the project root)\n"
    "  --threads N     render the two cameras in parallel (2) or not (1, default)\n"
    "  --distort       give both cameras the real EuRoC cam0 radial-tangential distortion\n"
    "                  (k1 k2 p1 p2 = -0.2834 0.07396 0.0001936 1.762e-05); default none\n"
    "  --help          this text\n\n"
    "Exit status: 0 on success, 1 on a failure to render or write, 2 on bad arguments.\n";

#ifndef QUADNAV_RENDER_TEXTURE_DIR
#define QUADNAV_RENDER_TEXTURE_DIR "tests/data/render"
#endif

bool make_dir(const std::string& d) {
  if (::mkdir(d.c_str(), 0755) == 0) return true;
  struct stat st {};
  return ::stat(d.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

bool parse_levels(const std::string& s, std::vector<double>& out) {
  std::stringstream ss(s);
  std::string item;
  out.clear();
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !(v > 0.0 && v <= 1.0)) return false;
    out.push_back(v);
  }
  return !out.empty();
}

int run_render(int argc, char** argv) {
  using namespace quadnav;
  quadnav_cli::args a(argc, argv,
                      {"route", "seconds", "seed", "light", "size", "rate", "imu-rate", "subframes",
                       "scene", "textures", "threads", "out"},
                      {"night", "distort"});
  if (const int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  if (!a.has("out")) a.fail("--out DIR is required");
  if (a.get("route", "square3m") != "square3m") a.fail("--route: only square3m is known");
  const double seconds = a.get_double("seconds", 10.0, 0.2, 3600.0);
  const long seed = a.get_int("seed", 1, 0, 2147483647L);
  const double rate = a.get_double("rate", 20.0, 1.0, 100.0);
  const double imu_rate = a.get_double("imu-rate", 200.0, 50.0, 2000.0);
  const long subframes = a.get_int("subframes", 4, 1, 32);
  const long threads = a.get_int("threads", 1, 1, 2);
  int width = 752, height = 480;
  if (a.has("size")) {
    const std::string s = a.get("size");
    if (std::sscanf(s.c_str(), "%dx%d", &width, &height) != 2 || width < 16 || height < 16 ||
        width > 4096 || height > 4096) {
      a.fail("--size expects WxH with sides in [16, 4096]");
    }
  }
  const std::string scene_kind = a.get("scene", "hall");
  if (scene_kind != "hall" && scene_kind != "room") a.fail("--scene expects hall or room");
  render::light_schedule lights;
  if (a.flag("night")) lights.segment_level = {0.12, 0.05, 0.03, 0.08};
  if (a.has("light") && !parse_levels(a.get("light"), lights.segment_level)) {
    a.fail("--light expects comma-separated levels in (0, 1]");
  }
  if (const int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;

  // the trajectory, IMU and ground truth (sim/)
  sim::patrol_config pc;
  pc.duration = seconds;
  pc.imu_rate = imu_rate;
  pc.camera_rate = rate;
  auto motion = sim::patrol_motion::make(pc);
  auto data = sim::simulate_patrol(pc, static_cast<std::uint64_t>(seed));
  if (!motion || !data) {
    std::fprintf(stderr, "error: patrol: %s\n",
                 (!motion ? motion.error() : data.error()).message());
    return 1;
  }
  auto light_route = control::square_route(3.0);
  if (!light_route) return 1;

  // the scene
  render::scene sc;
  render::dressing dress;
  const std::string tex_dir = a.get("textures", QUADNAV_RENDER_TEXTURE_DIR);
  if (std::string err; !quadnav_cli::load_hall_textures(tex_dir, sc, dress, err)) {
    std::fprintf(stderr, "error: %s\n", err.c_str());
    return 1;
  }
  if (scene_kind == "hall") {
    const status st = render::build_patrol_hall(sc, dress, render::hall_params{},
                                                static_cast<std::uint64_t>(seed));
    if (!st) {
      std::fprintf(stderr, "error: scene: %s\n", st.message());
      return 1;
    }
  } else {
    sim::rng r(static_cast<std::uint64_t>(seed), 11);
    render::add_box_room(sc, dress, r, -1.5, -1.5, 4.5, 4.5, 2.6);
    render::add_steps(sc, dress, r, 1.5, 3.6, 0.0, 1.0, 3, 0.15, 0.3, 1.6);
  }

  // the cameras
  camera::stereo_calibration rig = render::go1_stereo_rig(width, height, 0.11, pc.body_p_camera);
  if (a.flag("distort")) {
    // EuRoC V1 cam0 (sensor.yaml of the data set); the coefficients act on normalised
    // coordinates, so they hold at any image size
    for (camera::camera_calibration* c : {&rig.cam0, &rig.cam1}) {
      c->model.params[4] = -0.28340811;
      c->model.params[5] = 0.07395907;
      c->model.params[6] = 0.00019359;
      c->model.params[7] = 1.76187114e-05;
    }
  }
  render::exposure_params ex;
  ex.subframes = static_cast<int>(subframes);
  auto cams = render::stereo_camera::make(sc, rig, ex, static_cast<std::uint64_t>(seed));
  if (!cams) {
    std::fprintf(stderr, "error: cameras: %s\n", cams.error().message());
    return 1;
  }

  // folders and text files
  const std::string dir = a.get("out");
  const std::string mav = dir + "/mav0";
  for (const std::string& d :
       {dir, mav, mav + "/cam0", mav + "/cam0/data", mav + "/cam1", mav + "/cam1/data",
        mav + "/imu0", mav + "/state_groundtruth_estimate0"}) {
    if (!make_dir(d)) {
      std::fprintf(stderr, "error: cannot create %s\n", d.c_str());
      return 1;
    }
  }
  const double period = 1.0 / rate;
  const long frames = static_cast<long>(std::floor((seconds - 0.5 * ex.max_exposure) / period));
  // file stamps are simulation time + 1 s: EuRoC readers take positive nanoseconds only, and the
  // simulation starts at t = 0
  const std::int64_t t0_ns = 1000000000;
  std::vector<std::int64_t> sim_ns, stamps;
  for (long k = 1; k <= frames; ++k) {
    sim_ns.push_back(std::llround(static_cast<double>(k) * period * 1e9));
    stamps.push_back(sim_ns.back() + t0_ns);
  }
  for (auto& smp : data->imu) smp.t_ns += t0_ns;
  for (auto& p : data->ground_truth.poses) p.t += 1.0;
  bool ok =
      render::write_euroc_camera_yaml(mav + "/cam0/sensor.yaml", rig.cam0, "quadnav cam0").ok() &&
      render::write_euroc_camera_yaml(mav + "/cam1/sensor.yaml", rig.cam1, "quadnav cam1").ok() &&
      render::write_euroc_camera_csv(mav + "/cam0/data.csv", stamps).ok() &&
      render::write_euroc_camera_csv(mav + "/cam1/data.csv", stamps).ok() &&
      render::write_euroc_imu_yaml(mav + "/imu0/sensor.yaml", imu_rate, pc.imu_noise).ok() &&
      render::write_euroc_body_yaml(mav + "/body.yaml").ok() &&
      sim::write_euroc_imu_csv(mav + "/imu0/data.csv", data->imu).ok() &&
      metrics::write_euroc_csv(mav + "/state_groundtruth_estimate0/data.csv", data->ground_truth)
          .ok() &&
      metrics::write_tum(dir + "/groundtruth_tum.txt", data->ground_truth).ok();
  std::FILE* info_file = std::fopen((dir + "/render_frames.csv").c_str(), "wb");
  if (!ok || info_file == nullptr) {
    std::fprintf(stderr, "error: cannot write the text files into %s\n", dir.c_str());
    if (info_file != nullptr) std::fclose(info_file);
    return 1;
  }
  std::fprintf(info_file, "#timestamp [ns],light,exposure [s],collected,night\n");

  const sim::patrol_motion& m = *motion;
  auto world_T_body = [&m](double t) { return m.state_at(t).world_T_body(); };
  gray8_image img[2] = {gray8_image(width, height), gray8_image(width, height)};
  const auto t_start = std::chrono::steady_clock::now();
  long night_frames = 0;
  for (std::size_t k = 0; k < stamps.size(); ++k) {
    const double t = static_cast<double>(sim_ns[k]) * 1e-9;
    const Eigen::Isometry3d wb = world_T_body(t);
    const control::route_projection pr =
        light_route->project(control::pose2d{wb.translation().x(), wb.translation().y(), 0.0});
    const double light = lights.level(pr.segment, pr.s - light_route->segment(pr.segment).s0);
    render::capture_info info[2];
    status st[2];
    auto shoot = [&](int c) {
      st[c] = cams->capture(world_T_body, t, light, k, c, img[c].view(), &info[c]);
    };
    if (threads == 2) {
      std::thread other(shoot, 1);
      shoot(0);
      other.join();
    } else {
      shoot(0);
      shoot(1);
    }
    for (int c = 0; c < 2; ++c) {
      if (!st[c]) {
        std::fprintf(stderr, "error: frame %zu cam%d: %s\n", k, c, st[c].message());
        std::fclose(info_file);
        return 1;
      }
      const cv::Mat mat(height, width, CV_8UC1, img[c].data(),
                        static_cast<std::size_t>(img[c].stride()));
      const std::string path =
          mav + "/cam" + std::to_string(c) + "/data/" + std::to_string(stamps[k]) + ".png";
      if (!cv::imwrite(path, mat)) {
        std::fprintf(stderr, "error: cannot write %s\n", path.c_str());
        std::fclose(info_file);
        return 1;
      }
    }
    if (info[0].night) ++night_frames;
    std::fprintf(info_file, "%" PRId64 ",%.6g,%.6g,%.6g,%d\n", stamps[k], light,
                 info[0].exposure_time, info[0].collected, info[0].night ? 1 : 0);
  }
  std::fclose(info_file);
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  std::printf(
      "rendered %zu stereo frames (%ld night) of %dx%d into %s in %.1f s (%.1f ms per pair)\n",
      stamps.size(), night_frames, width, height, dir.c_str(), secs,
      stamps.empty() ? 0.0 : 1e3 * secs / static_cast<double>(stamps.size()));
  return 0;
}

}  // namespace

QUADNAV_COMMAND("render", "render the simulated patrol as EuRoC-format stereo + IMU", run_render);
