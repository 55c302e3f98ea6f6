// The measurement behind gait_params::go1(): the trot's frequency and amplitudes measured on the
// real Go1 IMU log (GPL data, not shipped: the test skips without ../shared/data). It prints the
// measured table (run with -s) and checks that the simulator's defaults are that measurement.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "quadnav/sim/gait.hpp"
#include "test_support.hpp"

using namespace quadnav::sim;

namespace {

struct go1_log {
  std::vector<double> t, ax, ay, az, wx, wy, wz;
};

bool read_go1(const std::string& path, go1_log& log) {
  std::ifstream f(path);
  std::string line;
  if (!std::getline(f, line)) return false;  // header
  while (std::getline(f, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) v.push_back(std::strtod(cell.c_str(), nullptr));
    if (v.size() < 11) return false;
    log.t.push_back(v[0]);
    log.ax.push_back(v[5]);
    log.ay.push_back(v[6]);
    log.az.push_back(v[7]);
    log.wx.push_back(v[8]);
    log.wy.push_back(v[9]);
    log.wz.push_back(v[10]);
  }
  return !log.t.empty();
}

/// The longest run of 1 s windows whose vertical specific force varies by more than 1 m/s^2
/// (standing: < 0.5; walking: 3-5), as [first, last) sample indices.
std::pair<std::size_t, std::size_t> walking_segment(const go1_log& log) {
  std::vector<std::pair<std::size_t, std::size_t>> windows;
  std::size_t i = 0;
  while (i < log.t.size()) {
    std::size_t j = i;
    double s = 0, s2 = 0;
    while (j < log.t.size() && log.t[j] < log.t[i] + 1.0) {
      s += log.az[j];
      s2 += log.az[j] * log.az[j];
      ++j;
    }
    const double n = static_cast<double>(j - i);
    const double sd = std::sqrt(std::max(0.0, s2 / n - (s / n) * (s / n)));
    if (sd > 1.0)
      windows.emplace_back(i, j);
    else
      windows.emplace_back(i, i);  // a break
    i = j;
  }
  std::pair<std::size_t, std::size_t> best{0, 0}, cur{0, 0};
  bool in = false;
  for (const auto& w : windows) {
    if (w.second > w.first) {
      if (!in) cur.first = w.first;
      cur.second = w.second;
      in = true;
      if (cur.second - cur.first > best.second - best.first) best = cur;
    } else {
      in = false;
    }
  }
  return best;
}

const char* channel_name(gait_channel c) {
  switch (c) {
    case gait_channel::height:
      return "height [m]";
    case gait_channel::roll:
      return "roll [rad]";
    case gait_channel::pitch:
      return "pitch [rad]";
    case gait_channel::lateral:
      return "lateral [m]";
  }
  return "?";
}

}  // namespace

TEST_SUITE("sim/go1_gait") {
  TEST_CASE("the Go1 defaults are the measurement of the real Go1 log") {
    const std::string path = quadnav_test::shared_data("go1/go1_walk_400hz.csv");
    QUADNAV_REQUIRE_DATA(path);
    go1_log log;
    REQUIRE(read_go1(path, log));
    const auto seg = walking_segment(log);
    REQUIRE(seg.second > seg.first + 4000);  // at least ~10 s of walking
    const std::size_t a = seg.first, n = seg.second - seg.first;
    MESSAGE("walking segment " << log.t[a] << " .. " << log.t[seg.second - 1] << " s, " << n
                               << " samples");
    const gait_params m =
        measure_gait(&log.t[a], &log.ax[a], &log.ay[a], &log.az[a], &log.wx[a], &log.wy[a], n);
    char buf[160];
    std::snprintf(buf, sizeof buf, "stride frequency %.4f Hz (bob %.4f Hz)", m.stride_frequency,
                  2.0 * m.stride_frequency);
    MESSAGE(buf);
    for (const auto& c : m.components) {
      std::snprintf(buf, sizeof buf, "%-12s k=%d  amplitude %.5f  phase %+.2f rad",
                    channel_name(c.channel), c.harmonic, c.amplitude, c.phase);
      MESSAGE(buf);
    }
    const gait_params d = gait_params::go1();
    CHECK(d.stride_frequency == doctest::Approx(m.stride_frequency).epsilon(0.002));
    // every default component is the measured one (to its rounding: 3 digits, 0.01 rad)
    for (const auto& c : d.components) {
      const gait_component mc = find_component(m, c.channel, c.harmonic);
      INFO(channel_name(c.channel) << " k=" << c.harmonic);
      CHECK(std::abs(c.amplitude - mc.amplitude) <= 0.005 * mc.amplitude + 5e-6);
      CHECK(std::abs(std::remainder(c.phase - mc.phase, 6.283185307179586)) < 0.006);
    }
    CHECK(d.components.size() == m.components.size());
    // fig. 3 of the paper: about 1 cm peak to peak of camera height
    const double h2 = find_component(m, gait_channel::height, 2).amplitude;
    CHECK(2.0 * h2 > 0.004);
    CHECK(2.0 * h2 < 0.02);
  }
}
