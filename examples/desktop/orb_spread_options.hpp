// The ORB spread options that `quadnav replay` and `quadnav features` share: --spread,
// --spread-by and --anms-pool, their help lines (with features::orb_params's defaults filled
// in, so --help cannot fall out of step with the library) and the words that report them.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <string>

#include "cli.hpp"
#include "quadnav/features/orb.hpp"

namespace quadnav_cli {

inline std::string format_share(float v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", static_cast<double>(v));
  return b;
}

/// The three options' help lines, in the CLI's two-column layout.
inline std::string orb_spread_help() {
  const quadnav::features::orb_params d{};
  const bool anms = d.spread_by == quadnav::features::spread_rule::anms;
  return "  --spread S      share of each pyramid level's ORB budget placed by the spread rule, "
         "in\n"
         "                  (0, 1] (default " +
         format_share(d.spread) +
         "; the strongest other corners fill the rest; 1: the\n"
         "                  rule alone, the quadtree over twice the budget), or orbslam "
         "(ORB-SLAM2's\n"
         "                  rule: the quadtree, one corner per node over the budget);\n"
         "                  docs/features.md measures each rule\n"
         "  --spread-by R   the rule that places the spread share (default " +
         std::string(anms ? "anms" : "quadtree") +
         "): anms\n"
         "                  (adaptive non-maximal suppression, c_robust " +
         format_share(d.anms_robust) +
         "; Brown et al. 2005) or\n"
         "                  quadtree (ORB-SLAM's)\n"
         "  --anms-pool P   ANMS chooses among the strongest P budgets of each level's corners\n"
         "                  (default " +
         format_share(d.anms_pool) + "; 0: among all corners; or in [1, 64])\n";
}

/// `usage` with its "{ORB_SPREAD_HELP}" line replaced by orb_spread_help().
inline std::string with_orb_spread_help(const char* usage) {
  std::string u = usage;
  const std::string key = "{ORB_SPREAD_HELP}";
  const auto at = u.find(key);
  if (at != std::string::npos) u.replace(at, key.size(), orb_spread_help());
  return u;
}

/// Reads --spread, --spread-by and --anms-pool into `orb`, which holds the extractor's
/// defaults on entry; a bad value or a contradictory pair fails `a` with the reason.
inline void read_orb_spread(args& a, quadnav::features::orb_params& orb) {
  using quadnav::features::spread_rule;
  const bool default_anms = orb.spread_by == spread_rule::anms;
  const std::string spread_by = a.get("spread-by", default_anms ? "anms" : "quadtree");
  if (a.ok() && spread_by != "quadtree" && spread_by != "anms")
    a.fail("--spread-by expects quadtree or anms, got '" + spread_by + "'");
  const std::string spread = a.get("spread", "");
  if (a.ok() && spread == "orbslam") {
    if (a.has("spread-by") && spread_by == "anms")
      a.fail("--spread orbslam is a quadtree rule; --spread-by anms takes a share");
    orb.spread = 1.0f;
    orb.oversample = 1.0f;
  } else if (a.ok() && !spread.empty()) {
    char* end = nullptr;
    const double v = std::strtod(spread.c_str(), &end);
    if (end == spread.c_str() || *end != '\0' || !(v > 0.0 && v <= 1.0))
      a.fail("--spread expects a share in (0, 1] or orbslam, got '" + spread + "'");
    orb.spread = static_cast<float>(v);
  }
  orb.spread_by =
      spread == "orbslam" || spread_by == "quadtree" ? spread_rule::quadtree : spread_rule::anms;
  if (a.ok() && a.has("anms-pool")) {
    const double pool = a.get_double("anms-pool", 0.0, 0.0, 64.0);
    if (a.ok() && pool != 0.0 && pool < 1.0) a.fail("--anms-pool expects 0 or a value in [1, 64]");
    if (a.ok() && orb.spread_by != spread_rule::anms)
      a.fail("--anms-pool applies to --spread-by anms");
    orb.anms_pool = static_cast<float>(pool);
  }
}

/// How a spread setting is reported: `share` is "orbslam" for ORB-SLAM2's rule (a JSON string
/// then, a number otherwise), `rule` anms or quadtree, `pool` the ANMS pool (0 for the quadtree).
struct orb_spread_text {
  std::string share, share_json;
  const char* rule = "anms";
  std::string pool;
  std::string pool_words;  ///< " among the strongest P budgets", " among all corners" or empty
};

inline orb_spread_text describe_orb_spread(const quadnav::features::orb_params& orb) {
  orb_spread_text t;
  const bool by_anms = orb.spread_by == quadnav::features::spread_rule::anms;
  const bool orbslam = !by_anms && orb.oversample == 1.0f && orb.spread == 1.0f;
  t.share = orbslam ? std::string("orbslam") : format_share(orb.spread);
  t.share_json = orbslam ? "\"" + t.share + "\"" : t.share;
  t.rule = by_anms ? "anms" : "quadtree";
  t.pool = format_share(by_anms ? orb.anms_pool : 0.0f);
  t.pool_words = !by_anms               ? std::string()
                 : orb.anms_pool > 0.0f ? " among the strongest " + t.pool + " budgets"
                                        : std::string(" among all corners");
  return t;
}

}  // namespace quadnav_cli
