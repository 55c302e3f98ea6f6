// The short soak (sim/soak.hpp): ten simulated minutes of the patrol with outliers, a dropout
// every minute and a night stretch, through fusion::estimator in float and in double: no
// allocation in the loop after the warm-up, no non-finite state, P symmetric positive definite
// at every check, the fused error within the measured bound of the vision's in every block, and
// poses taken again after every dropout and after the night. bench/soak.cpp is the long run.
//
// The bounds were measured on seeds 1, 2 and 3 (bench/RESULTS.md, "Soak"); this test uses
// seeds 11 and 12, which played no part in choosing them.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>

#include "quadnav/sim/soak.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {

long long allocations_so_far() { return quadnav_test::g_allocations.load(); }

/// Ten minutes, a 2-s dropout every minute from 0:30, a 50-s night in the middle (4:35-5:25).
sim::soak_config short_soak() {
  sim::soak_config c = sim::soak_config::of_minutes(10.0);
  c.dropout_first = 30.0;
  c.dropout_every = 60.0;
  return c;
}

// Measured on the development seeds 1-3 (this config, two-minute blocks, float and double):
// fused / vision RMSE against the truth 0.919-1.024 per block (the VO's slow drift and its
// relocalisation steps are common to both), against the truth in the drifting map 0.575-0.706
// by day and 0.476-0.503 in the block holding the night (whose vision error there is 1.9x the
// day's); every return taken at its first pose after the dark stretch.
constexpr double k_ratio_bound = 1.08;
constexpr double k_map_ratio_bound = 0.85;
constexpr double k_night_map_ratio_bound = 0.65;
constexpr double k_return_bound = 1.0;  // s from a dropout's end to the first pose taken

template <class S>
void check_soak(std::uint64_t seed) {
  const sim::soak_config c = short_soak();
  sim::soak_options o;
  o.block_seconds = 120.0;
  o.warmup_seconds = 60.0;
  o.allocations = &allocations_so_far;
  auto r = sim::run_soak<S>(c, seed, sim::soak_params<S>(c), o);
  REQUIRE(r.has_value());
  CHECK(r->imu_samples == 120001);
  CHECK(r->starts >= 1);
  CHECK(r->started_at >= 0.0);
  CHECK(r->started_at < 5.0);
  CHECK(r->allocations_after == 0);
  CHECK(r->non_finite() == 0);
  CHECK(r->p_bad() == 0);
  REQUIRE(r->blocks.size() == 5);
  for (const auto& b : r->blocks) {
    CAPTURE(b.t_begin);
    CHECK(b.p_checks >= 20);
    CHECK(b.p_bad == 0);
    CHECK(b.non_finite == 0);
    CHECK(b.call_errors == 0);
    CHECK(b.scored > 2000);
    CHECK(b.ratio() > 0.0);
    CHECK(b.ratio() < k_ratio_bound);
    CHECK(b.map_ratio() > 0.0);
    CHECK(b.map_ratio() < k_map_ratio_bound);
  }
  // The night (4:35-5:25, in the block 4-6 min): the poses' noise is up, and the filter
  // removes more of it.
  CHECK(r->blocks[2].vision_map_rmse() > 1.5 * r->blocks[1].vision_map_rmse());
  CHECK(r->blocks[2].map_ratio() < k_night_map_ratio_bound);
  // Ten dropouts (0:30, 1:30, ..., 9:30) and the night's end: each one followed by a pose taken.
  REQUIRE(r->returns.size() == 11);
  for (const auto& ret : r->returns) {
    CAPTURE(ret.t);
    CHECK(ret.first_taken >= ret.t);
    CHECK(ret.delay() <= k_return_bound);
  }
}

}  // namespace

TEST_CASE("soak stream: the schedule of dropouts, night and outliers, one seed one stream") {
  const sim::soak_config c = short_soak();
  auto a = sim::soak_stream::make(c, 11);
  auto b = sim::soak_stream::make(c, 11);
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  imu::imu_sample<double> sa, sb;
  sim::body_state ta, tb;
  sim::soak_pose za, zb;
  std::size_t poses = 0, in_dropout = 0, night = 0, outliers = 0, day = 0, differ = 0;
  double last_arrival = -1.0;
  bool ordered = true;
  const quadnav_test::alloc_counter alloc;
  while (a->next(sa, ta)) {
    REQUIRE(b->next(sb, tb));
    if (sa.t_ns != sb.t_ns || sa.accel != sb.accel || sa.gyro != sb.gyro) ++differ;
    while (a->pop_arrived(ta.t, za)) {
      REQUIRE(b->pop_arrived(tb.t, zb));
      if (za.p != zb.p || za.t_arrival != zb.t_arrival) ++differ;
      ++poses;
      if (za.t_arrival < last_arrival || za.t_arrival < za.t_meas) ordered = false;
      last_arrival = za.t_arrival;
      if (c.in_dropout(za.t_meas)) ++in_dropout;
      if (za.night)
        ++night;
      else
        ++day;
      if (za.outlier) {
        ++outliers;
        // 20-50 cm off, plus the pose's own few millimetres
        const double off = (za.p - za.p_map_true).norm();
        CHECK(off > 0.17);
        CHECK(off < 0.53);
      }
    }
  }
  CHECK(alloc.count() == 0);
  CHECK(b->done());
  CHECK(differ == 0);
  CHECK(ordered);
  CHECK(in_dropout == 0);
  CHECK(a->poses_dropped_in_flight() == 0);
  // 600 s at 20 Hz less ten 2-s dropouts; the night (50 s) misses about 10 % of its poses.
  const double night_frames = c.night_length * 20.0;
  CHECK(static_cast<double>(night) > 0.85 * night_frames);
  CHECK(static_cast<double>(night) < 0.95 * night_frames);
  CHECK(day + night > 11000);
  CHECK(day + night < 12000);
  // 0.5 % outliers of ~11 800 poses: about 59.
  CHECK(outliers > 30);
  CHECK(outliers < 95);

  // Another seed, another stream.
  auto d = sim::soak_stream::make(c, 12);
  REQUIRE(d.has_value());
  auto e = sim::soak_stream::make(c, 11);
  REQUIRE(e->next(sa, ta));
  REQUIRE(d->next(sb, tb));
  CHECK(sa.accel != sb.accel);
}

TEST_CASE("soak stream: bad settings are refused") {
  sim::soak_config c = short_soak();
  c.night_noise = 0.5;
  CHECK_FALSE(sim::soak_stream::make(c, 1).has_value());
  c = short_soak();
  c.dropout_every = 1.0;
  CHECK_FALSE(sim::soak_stream::make(c, 1).has_value());
  c = short_soak();
  c.patrol.camera_rate = 30.0;  // 200 / 30 is not whole
  CHECK_FALSE(sim::soak_stream::make(c, 1).has_value());
}

TEST_CASE("soak, ten simulated minutes, float") {
  check_soak<float>(11);
  check_soak<float>(12);
}

TEST_CASE("soak, ten simulated minutes, double") {
  check_soak<double>(11);
  check_soak<double>(12);
}
