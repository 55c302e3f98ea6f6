// quadnav-test: labels=reference
// The rpg_trajectory_evaluation / evo reference figures in the shipped EXPECTED.md, to 1e-9
// relative. The numbers are parsed from EXPECTED.md itself, so every figure it states is checked.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "quadnav/metrics/trajectory_error.hpp"
#include "test_support.hpp"

using namespace quadnav::metrics;

namespace {

const std::string k_dir = "trajectories/rpg_vislam_rp_MH_04/";

std::string read_all(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

/// The numbers of the table row whose first cell starts with `label`.
std::vector<double> row_numbers(const std::string& md, const std::string& label) {
  std::vector<double> out;
  std::istringstream lines(md);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind("| " + label, 0) != 0) continue;
    // skip the first cell (it may hold a number, e.g. the Sim(3) scale)
    std::size_t pos = line.find('|', 2);
    while (pos != std::string::npos && pos + 1 < line.size()) {
      const std::size_t next = line.find('|', pos + 1);
      if (next == std::string::npos) break;
      const std::string cell = line.substr(pos + 1, next - pos - 1);
      out.push_back(std::strtod(cell.c_str(), nullptr));
      pos = next;
    }
  }
  return out;
}

/// The number after `key` in the text.
double number_after(const std::string& md, const std::string& key) {
  const std::size_t p = md.find(key);
  REQUIRE(p != std::string::npos);
  return std::strtod(md.c_str() + p + key.size(), nullptr);
}

void check_rel(double got, double want) {
  INFO("got " << got << " want " << want);
  CHECK(std::abs(got - want) <= 1e-9 * std::abs(want));
}

}  // namespace

TEST_SUITE("metrics/ate_reference") {
  TEST_CASE("rpg MH_04 estimate 0: every figure of EXPECTED.md to 1e-9 relative") {
    const std::string md = read_all(quadnav_test::test_data(k_dir + "EXPECTED.md"));
    REQUIRE(!md.empty());
    auto gt = read_tum(quadnav_test::test_data(k_dir + "stamped_groundtruth.txt"));
    auto est = read_tum(quadnav_test::test_data(k_dir + "stamped_traj_estimate0.txt"));
    REQUIRE(gt.has_value());
    REQUIRE(est.has_value());

    // "greedy, unique, |dt| < 0.02 s, 1347 matched pairs"
    const double max_dt = number_after(md, "|dt| < ");
    const auto pairs = static_cast<std::size_t>(number_after(md, "0.02 s, "));
    CHECK(max_dt == 0.02);

    struct row {
      const char* label;
      alignment_method method;
    };
    const row rows[] = {{"SE(3)", alignment_method::se3},
                        {"Sim(3)", alignment_method::sim3},
                        {"position + yaw", alignment_method::posyaw}};
    for (const auto& r : rows) {
      const std::vector<double> want = row_numbers(md, r.label);
      REQUIRE(want.size() == 6);  // rmse mean median std min max
      ate_options o;
      o.association.method = association_method::greedy_unique;
      o.association.max_dt = max_dt;
      o.alignment = r.method;
      auto res = compute_ate(*est, *gt, o);
      REQUIRE(res.has_value());
      INFO(r.label);
      CHECK(res->translation.n == pairs);
      check_rel(res->translation.rmse, want[0]);
      check_rel(res->translation.mean, want[1]);
      check_rel(res->translation.median, want[2]);
      check_rel(res->translation.std, want[3]);
      check_rel(res->translation.min, want[4]);
      check_rel(res->translation.max, want[5]);
      if (r.method == alignment_method::sim3) {
        check_rel(res->transform.s, number_after(md, "Sim(3) (scale "));
      }
      if (r.method == alignment_method::se3) {
        check_rel(res->rotation_deg.rmse, number_after(md, "after SE(3) alignment: "));
        // evo semantics find the same pairs on this data (the estimate is the shorter one)
        ate_options on = o;
        on.association.method = association_method::nearest;
        auto n = compute_ate(*est, *gt, on);
        REQUIRE(n.has_value());
        CHECK(n->translation.n == pairs);
        check_rel(n->translation.rmse, want[0]);
      }
    }
    check_rel(path_length(*gt), number_after(md, "Ground-truth path length: "));
  }

  TEST_CASE("estimate 1 evaluates (no reference figures; sanity only)") {
    auto gt = read_tum(quadnav_test::test_data(k_dir + "stamped_groundtruth.txt"));
    auto est = read_tum(quadnav_test::test_data(k_dir + "stamped_traj_estimate1.txt"));
    REQUIRE(gt.has_value());
    REQUIRE(est.has_value());
    auto se3 = compute_ate(*est, *gt, ate_options{});
    ate_options s;
    s.alignment = alignment_method::sim3;
    auto sim3 = compute_ate(*est, *gt, s);
    REQUIRE(se3.has_value());
    REQUIRE(sim3.has_value());
    // Sim(3) has one more degree of freedom: it can only lower the RMSE.
    CHECK(sim3->translation.rmse <= se3->translation.rmse);
    CHECK(se3->translation.n > 1300);
  }
}
