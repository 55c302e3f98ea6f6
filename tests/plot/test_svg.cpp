// The SVG figure writer: tick choice, document structure, colour bar, escaping, bad values.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <unistd.h>
#include <vector>

#include "quadnav/plot/svg.hpp"
#include "test_support.hpp"

using namespace quadnav::plot;

namespace {
std::size_t count(const std::string& s, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}
}  // namespace

TEST_SUITE("plot/svg") {
  TEST_CASE("nice ticks cover the range with 1-2-5 steps") {
    struct range {
      double lo, hi;
    };
    for (const range r : {range{0.0, 1.0}, range{-3.7, 12.2}, range{0.0012, 0.0093},
                          range{1403638158.0, 1403638260.0}, range{-5.0, -4.0}}) {
      const std::vector<double> t = nice_ticks(r.lo, r.hi, 6);
      REQUIRE(t.size() >= 3);
      CHECK(t.size() <= 13);
      CHECK(t.front() >= r.lo - 1e-9 * std::abs(r.lo));
      CHECK(t.back() <= r.hi + 1e-9 * std::abs(r.hi));
      const double step = t[1] - t[0];
      const double mant = step / std::pow(10.0, std::floor(std::log10(step) + 1e-12));
      const bool nice = std::abs(mant - 1) < 1e-6 || std::abs(mant - 2) < 1e-6 ||
                        std::abs(mant - 5) < 1e-6 || std::abs(mant - 10) < 1e-6;
      CHECK(nice);
      CHECK(t.front() - r.lo < step * (1 + 1e-9));  // no uncovered gap wider than a step
      CHECK(r.hi - t.back() < step * (1 + 1e-9));
    }
    CHECK(nice_ticks(1.0, 1.0).empty());
    CHECK(nice_ticks(0.0, std::numeric_limits<double>::quiet_NaN()).empty());
  }

  TEST_CASE("a figure is a complete SVG document with its series, legend and labels") {
    figure f("Error <over> time & more", "t [s]", "error [cm]");
    std::vector<double> x, y1, y2;
    for (int i = 0; i < 50; ++i) {
      x.push_back(i * 0.1);
      y1.push_back(std::sin(i * 0.1));
      y2.push_back(i == 25 ? std::numeric_limits<double>::quiet_NaN() : std::cos(i * 0.1));
    }
    f.line(x, y1, "vision only").line(x, y2, "fusion", "", 2.0, true).scatter(x, y1, "samples");
    const std::string s = f.svg();
    CHECK(s.rfind("<svg ", 0) == 0);
    CHECK(s.find("</svg>") == s.size() - 7);
    CHECK(count(s, "<g") == count(s, "</g>"));
    CHECK(count(s, "<text") == count(s, "</text>"));
    CHECK(s.find("Error &lt;over&gt; time &amp; more") != std::string::npos);
    CHECK(s.find("vision only") != std::string::npos);
    CHECK(s.find("stroke-dasharray") != std::string::npos);
    CHECK(count(s, "<circle") >= 50);
    CHECK(s.find("nan") == std::string::npos);   // the NaN point is skipped, not printed
    CHECK(s.find("cbar") == std::string::npos);  // no colour bar without coloured series
    // the NaN breaks the dashed line into two sub-paths
    const std::size_t p = s.find("stroke-dasharray=\"6 4\" d=\"");
    REQUIRE(p != std::string::npos);
    const std::string d = s.substr(p, s.find('"', p + 26) - p);
    CHECK(count(d, "M") == 2);
  }

  TEST_CASE("coloured paths get viridis colours and a colour bar") {
    figure f("Trajectory", "x [m]", "y [m]");
    f.equal_aspect(true);
    std::vector<double> x, y, v;
    for (int i = 0; i <= 100; ++i) {
      x.push_back(std::cos(i * 0.0628));
      y.push_back(std::sin(i * 0.0628));
      v.push_back(i);
    }
    f.colored(x, y, v, "fusion", "position error [cm]");
    const std::string s = f.svg();
    CHECK(s.find("linearGradient id=\"cbar\"") != std::string::npos);
    CHECK(s.find("position error [cm]") != std::string::npos);
    CHECK(s.find(viridis(0.0)) != std::string::npos);
    CHECK(s.find(viridis(1.0)) != std::string::npos);
    CHECK(viridis(0.0) == "#440154");
    CHECK(viridis(1.0) == "#fde725");
    CHECK(viridis(-1.0) == viridis(0.0));
    CHECK(count(s, "<line x1") >= 100);
  }

  TEST_CASE("save writes the file; a bad path is an io_error") {
    figure f("t", "x", "y");
    f.line({0, 1, 2}, {1, 3, 2}, "a");
    const std::string path = "/tmp/quadnav_test_svg_" + std::to_string(::getpid()) + ".svg";
    REQUIRE(f.save(path).ok());
    std::FILE* fp = std::fopen(path.c_str(), "rb");
    REQUIRE(fp != nullptr);
    std::fseek(fp, 0, SEEK_END);
    CHECK(std::ftell(fp) == static_cast<long>(f.svg().size()));
    std::fclose(fp);
    std::remove(path.c_str());
    CHECK(f.save("/nonexistent/dir/x.svg").code() == quadnav::errc::io_error);
    // an empty figure still renders
    CHECK(figure().svg().find("</svg>") != std::string::npos);
  }
}
