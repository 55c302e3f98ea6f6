// quadnav-test: labels=reference
// Cross-check against the outside tools: every figure that evo (evo_ape / evo_rpe) and the TUM
// RGB-D benchmark's evaluate_ate.py printed on the public pairs in tests/data/metrics_xcheck/
// (see EXPECTED.md there: which tool, commit, command line), to 1e-9 relative. The reference
// numbers are parsed from EXPECTED.md; quadnav's own output is never the reference.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "quadnav/metrics/trajectory_error.hpp"
#include "test_support.hpp"

using namespace quadnav::metrics;

namespace {

const std::string k_dir = "metrics_xcheck/";

/// One `id=... key=value ...` line of EXPECTED.md.
using record = std::map<std::string, std::string>;

std::vector<record> read_records(const std::string& path) {
  std::vector<record> out;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("id=", 0) != 0) continue;
    record r;
    std::istringstream ss(line);
    std::string kv;
    while (ss >> kv) {
      const std::size_t eq = kv.find('=');
      if (eq != std::string::npos) r[kv.substr(0, eq)] = kv.substr(eq + 1);
    }
    out.push_back(r);
  }
  return out;
}

double num(const record& r, const std::string& key) {
  const auto it = r.find(key);
  REQUIRE(it != r.end());
  return std::strtod(it->second.c_str(), nullptr);
}

std::string str(const record& r, const std::string& key) {
  const auto it = r.find(key);
  REQUIRE(it != r.end());
  return it->second;
}

/// 1e-9 relative; a figure that is zero up to rounding in the reference (the first pose after
/// origin alignment: ~1e-15 m or deg) is compared absolutely to 1e-12.
void check_figure(const char* name, double got, double want) {
  INFO(name << ": got " << got << " want " << want);
  if (std::abs(want) < 1e-9) {
    CHECK(std::abs(got - want) <= 1e-12);
  } else {
    CHECK(std::abs(got - want) <= 1e-9 * std::abs(want));
  }
}

alignment_method parse_align(const std::string& s) {
  if (s == "none") return alignment_method::none;
  if (s == "se3") return alignment_method::se3;
  if (s == "sim3") return alignment_method::sim3;
  if (s == "origin") return alignment_method::origin;
  FAIL("unknown alignment " << s);
  return alignment_method::none;
}

}  // namespace

TEST_SUITE("metrics/xcheck") {
  TEST_CASE("evo and TUM evaluate_ate figures on unseen public pairs, to 1e-9 relative") {
    const std::vector<record> recs = read_records(quadnav_test::test_data(k_dir + "EXPECTED.md"));
    // 3 pairs x (8 APE + 5 RPE) evo cases + 2 TUM cases
    REQUIRE(recs.size() == 41);
    std::size_t evo_cases = 0, tum_cases = 0;
    for (const record& r : recs) {
      INFO(str(r, "id"));
      const std::string tool = str(r, "tool");
      if (tool == "evo") ++evo_cases;
      if (tool == "tum") ++tum_cases;
      auto est =
          read_trajectory(quadnav_test::test_data(k_dir + str(r, "est")), trajectory_format::tum);
      const trajectory_format gf =
          str(r, "gtfmt") == "euroc" ? trajectory_format::euroc : trajectory_format::tum;
      auto gt = read_trajectory(quadnav_test::test_data(k_dir + str(r, "gt")), gf);
      REQUIRE(est.has_value());
      REQUIRE(gt.has_value());

      association_options ao;
      ao.method = str(r, "assoc") == "nearest" ? association_method::nearest
                                               : association_method::greedy_unique;
      ao.max_dt = num(r, "maxdt");
      ao.time_offset = num(r, "offset");
      const alignment_method align = parse_align(str(r, "align"));
      const std::string metric = str(r, "metric");

      error_statistics s;
      if (metric.rfind("ape", 0) == 0) {
        ate_options o;
        o.association = ao;
        o.alignment = align;
        auto res = compute_ate(*est, *gt, o);
        REQUIRE(res.has_value());
        s = metric == "ape_trans" ? res->translation : res->rotation_deg;
      } else {
        rpe_options o;
        o.association = ao;
        o.alignment = align;
        o.delta = num(r, "delta");
        const std::string unit = str(r, "unit");
        o.unit = unit == "frames" ? delta_unit::frames : delta_unit::meters;
        auto res = compute_rpe(*est, *gt, o);
        REQUIRE(res.has_value());
        s = metric == "rpe_trans" ? res->translation : res->rotation_deg;
      }
      CHECK(s.n == static_cast<std::size_t>(num(r, "pairs")));
      check_figure("rmse", s.rmse, num(r, "rmse"));
      check_figure("mean", s.mean, num(r, "mean"));
      check_figure("median", s.median, num(r, "median"));
      check_figure("std", s.std, num(r, "std"));
      check_figure("min", s.min, num(r, "min"));
      check_figure("max", s.max, num(r, "max"));
      check_figure("sse", s.sse, num(r, "sse"));
    }
    CHECK(evo_cases == 39);
    CHECK(tum_cases == 2);
  }

  TEST_CASE("the metre deltas follow the estimate's path: the reference path gives other pairs") {
    // evo's default (pairs from the estimate) is what EXPECTED.md records; measuring the metres on
    // the ground truth instead changes the pairs on this data, so the option is not a no-op.
    auto est = read_tum(quadnav_test::test_data(k_dir + "ba_MH_01_estimate0.txt"));
    auto gt = read_tum(quadnav_test::test_data(k_dir + "MH_01_groundtruth_cut.txt"));
    REQUIRE(est.has_value());
    REQUIRE(gt.has_value());
    rpe_options o;
    o.association.method = association_method::nearest;
    o.association.max_dt = 0.01;
    o.unit = delta_unit::meters;
    o.delta = 1.0;
    auto from_est = compute_rpe(*est, *gt, o);
    o.pairs_from = rpe_pair_source::reference;
    auto from_gt = compute_rpe(*est, *gt, o);
    REQUIRE(from_est.has_value());
    REQUIRE(from_gt.has_value());
    CHECK(from_est->index_pairs != from_gt->index_pairs);
  }
}
