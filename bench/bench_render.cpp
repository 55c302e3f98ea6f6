// Renderer benchmarks: one camera view of the patrol hall (shipped photo textures, the simulated
// Go1 pose at t = 9.3 s) at 752x480 and 376x240, with and without mip-mapping, and a full night
// capture (4 sub-frames of motion blur + the night sensor model), against two baselines in the
// same binary:
//   - naive: the textbook ray caster (per pixel: the camera model's unprojection, every quad
//     tested with Eigen vectors, no culling, bilinear level-0 sampling);
//   - cv_warp: OpenCV's way of drawing planar textures, cv::warpPerspective of each visible
//     quad's texture through its plane homography onto the frame (INTER_LINEAR, BORDER_WRAP for
//     the tiling), far to near; it has no visibility test and no mip-mapping, so it is a lower
//     bound on what an OpenCV renderer of the same scene costs.
// OpenCV runs single-threaded (cv::setNumThreads(1)). The ratio_* benchmarks time candidate and
// baseline alternately in one benchmark on this thread's CPU clock and report
// ratio = candidate / baseline (below 1 = the candidate is faster).
#include <benchmark/benchmark.h>

#include "bench_support.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <ctime>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "quadnav/image/opencv.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/patrol.hpp"

namespace {

using quadnav::render::scene;

struct fixture {
  scene sc;
  std::vector<cv::Mat> photos;  // level-0 textures for the OpenCV baseline
  std::unique_ptr<quadnav::sim::patrol_motion> motion;
  Eigen::Vector3d body_p_camera;
};

fixture& shared() {
  static fixture* f = [] {
    auto* fx = new fixture;
    quadnav::render::dressing d;
    const char* names[] = {"building", "home",  "graf1", "box_in_scene", "fruits",
                           "leuvenA",  "stuff", "board", "aero1"};
    for (int i = 0; i < 9; ++i) {
      cv::Mat m = cv::imread(std::string(QUADNAV_TEST_DATA_DIR) + "/render/" + names[i] + ".png",
                             cv::IMREAD_GRAYSCALE);
      if (m.empty()) std::abort();
      fx->photos.push_back(m);
      auto t = quadnav::render::mip_texture::make(quadnav::view_of(m));
      const int idx = fx->sc.add_texture(std::move(t.value()));
      if (i < 7) d.wall_textures.push_back(idx);
      if (i == 7) d.floor_texture = idx;
      if (i == 8) d.ceiling_texture = idx;
    }
    if (!quadnav::render::build_patrol_hall(fx->sc, d, quadnav::render::hall_params{}, 1).ok())
      std::abort();
    quadnav::sim::patrol_config pc;
    pc.duration = 20.0;
    fx->motion = std::make_unique<quadnav::sim::patrol_motion>(
        std::move(quadnav::sim::patrol_motion::make(pc).value()));
    fx->body_p_camera = pc.body_p_camera;
    return fx;
  }();
  return *f;
}

Eigen::Isometry3d body_pose(double t) { return shared().motion->state_at(t).world_T_body(); }

/// The naive ray caster (baseline).
void naive_render(const scene& sc, const quadnav::camera::any_camera<double>& cam,
                  const Eigen::Isometry3d& world_T_cam, cv::Mat& out) {
  const Eigen::Matrix3d R = world_T_cam.rotation();
  const Eigen::Vector3d c = world_T_cam.translation();
  for (int y = 0; y < out.rows; ++y) {
    auto* row = out.ptr<std::uint8_t>(y);
    for (int x = 0; x < out.cols; ++x) {
      Eigen::Vector3d b;
      float value = 0.0f;
      if (cam.unproject(Eigen::Vector2d(x, y), b).ok()) {
        const Eigen::Vector3d dir = R * b;
        double best = std::numeric_limits<double>::infinity();
        for (const auto& q : sc.quads) {
          const Eigen::Vector3d n = q.axis_u.cross(q.axis_v);
          const double den = n.dot(dir);
          if (std::abs(den) < 1e-12) continue;
          const double t = n.dot(q.origin - c) / den;
          if (!(t > 0.02) || !(t < best)) continue;
          const Eigen::Vector3d p = c + t * dir - q.origin;
          const double a = p.dot(q.axis_u), bb = p.dot(q.axis_v);
          if (a < 0 || a > q.size_u || bb < 0 || bb > q.size_v) continue;
          best = t;
          const auto& tex = sc.textures[static_cast<std::size_t>(q.texture)];
          value = q.albedo * tex.bilinear(0, (a + q.offset_u) / q.texel_size,
                                          (bb + q.offset_v) / q.texel_size);
        }
      }
      row[x] = cv::saturate_cast<std::uint8_t>(value);
    }
  }
}

/// OpenCV baseline: warpPerspective of every quad fully in front of the camera, far to near.
void cv_warp_render(const fixture& fx, const quadnav::camera::any_camera<double>& cam,
                    const Eigen::Isometry3d& world_T_cam, cv::Mat& out) {
  const Eigen::Isometry3d cam_T_world = world_T_cam.inverse();
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  K(0, 0) = cam.params[0];
  K(1, 1) = cam.params[1];
  K(0, 2) = cam.params[2];
  K(1, 2) = cam.params[3];
  out.setTo(0);
  struct item {
    double depth;
    std::size_t k;
  };
  std::vector<item> order;
  for (std::size_t k = 0; k < fx.sc.quads.size(); ++k) {
    const auto& q = fx.sc.quads[k];
    bool front = true;
    double depth = 0.0;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d p =
          cam_T_world * q.point(i == 1 || i == 2 ? q.size_u : 0.0, i >= 2 ? q.size_v : 0.0);
      front = front && p.z() > 0.05;
      depth += 0.25 * p.z();
    }
    if (front) order.push_back({depth, k});
  }
  std::sort(order.begin(), order.end(),
            [](const item& a, const item& b) { return a.depth > b.depth; });
  for (const item& it : order) {
    const auto& q = fx.sc.quads[it.k];
    // texel (s, t) -> world origin + (s texel - off_u) u + (t texel - off_v) v -> image
    Eigen::Matrix3d M;
    const Eigen::Matrix3d Rcw = cam_T_world.rotation();
    M.col(0) = Rcw * q.axis_u * q.texel_size;
    M.col(1) = Rcw * q.axis_v * q.texel_size;
    M.col(2) = cam_T_world * (q.origin - q.offset_u * q.axis_u - q.offset_v * q.axis_v);
    const Eigen::Matrix3d H = K * M;
    cv::Mat Hcv(3, 3, CV_64F);
    for (int r = 0; r < 3; ++r)
      for (int cc = 0; cc < 3; ++cc) Hcv.at<double>(r, cc) = H(r, cc);
    cv::warpPerspective(fx.photos[static_cast<std::size_t>(q.texture)], out, Hcv, out.size(),
                        cv::INTER_LINEAR, cv::BORDER_WRAP);
  }
}

quadnav::camera::stereo_calibration rig_for(int w) {
  return quadnav::render::go1_stereo_rig(w, w * 480 / 752, 0.11, shared().body_p_camera);
}

void render_frame(benchmark::State& st) {
  const int w = static_cast<int>(st.range(0));
  quadnav::render::render_options o;
  o.mip_mapping = st.range(1) != 0;
  const auto rig = rig_for(w);
  auto r = quadnav::render::renderer::make(shared().sc, rig.cam0.model, rig.cam0.width,
                                           rig.cam0.height, o);
  quadnav::gray8_image img(rig.cam0.width, rig.cam0.height);
  const Eigen::Isometry3d T = body_pose(9.3) * rig.cam0.body_T_cam;
  for (auto _ : st) {
    if (!r->render(quadnav::span<const Eigen::Isometry3d>(&T, 1), img.view()).ok()) std::abort();
    benchmark::ClobberMemory();
  }
  st.counters["Mpix/s"] = benchmark::Counter(
      static_cast<double>(img.width() * img.height()) * static_cast<double>(st.iterations()) * 1e-6,
      benchmark::Counter::kIsRate);
}

void capture_night_stereo(benchmark::State& st) {
  const int w = static_cast<int>(st.range(0));
  const auto rig = rig_for(w);
  quadnav::render::exposure_params ex;  // 4 sub-frames
  auto cams = quadnav::render::stereo_camera::make(shared().sc, rig, ex, 1);
  quadnav::gray8_image a(rig.cam0.width, rig.cam0.height), b(rig.cam0.width, rig.cam0.height);
  std::uint64_t frame = 0;
  for (auto _ : st) {
    if (!cams->capture(body_pose, 9.3, 0.05, frame, 0, a.view()).ok()) std::abort();
    if (!cams->capture(body_pose, 9.3, 0.05, frame, 1, b.view()).ok()) std::abort();
    ++frame;
    benchmark::ClobberMemory();
  }
}

void ratio_render_vs_naive(benchmark::State& st) {
  const int w = static_cast<int>(st.range(0));
  const auto rig = rig_for(w);
  auto r =
      quadnav::render::renderer::make(shared().sc, rig.cam0.model, rig.cam0.width, rig.cam0.height);
  quadnav::gray8_image img(rig.cam0.width, rig.cam0.height);
  cv::Mat base(rig.cam0.height, rig.cam0.width, CV_8UC1);
  const Eigen::Isometry3d T = body_pose(9.3) * rig.cam0.body_T_cam;
  quadnav_bench::paired(
      st,
      [&] {
        static_cast<void>(r->render(quadnav::span<const Eigen::Isometry3d>(&T, 1), img.view()));
      },
      [&] { naive_render(shared().sc, rig.cam0.model, T, base); });
}

void ratio_render_vs_cv_warp(benchmark::State& st) {
  cv::setNumThreads(1);
  const int w = static_cast<int>(st.range(0));
  const auto rig = rig_for(w);
  auto r =
      quadnav::render::renderer::make(shared().sc, rig.cam0.model, rig.cam0.width, rig.cam0.height);
  quadnav::gray8_image img(rig.cam0.width, rig.cam0.height);
  cv::Mat base(rig.cam0.height, rig.cam0.width, CV_8UC1);
  const Eigen::Isometry3d T = body_pose(9.3) * rig.cam0.body_T_cam;
  quadnav_bench::paired(
      st,
      [&] {
        static_cast<void>(r->render(quadnav::span<const Eigen::Isometry3d>(&T, 1), img.view()));
      },
      [&] { cv_warp_render(shared(), rig.cam0.model, T, base); });
}

}  // namespace

BENCHMARK(render_frame)->ArgsProduct({{752, 376}, {1, 0}})->Unit(benchmark::kMillisecond);
BENCHMARK(capture_night_stereo)->Arg(752)->Arg(376)->Unit(benchmark::kMillisecond);
BENCHMARK(ratio_render_vs_naive)->Arg(752)->Arg(376)->Unit(benchmark::kMillisecond);
BENCHMARK(ratio_render_vs_cv_warp)->Arg(752)->Arg(376)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
