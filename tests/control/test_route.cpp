#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "quadnav/control/route.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::control;

namespace {

// Brute force: the route sampled every 1 mm; returns the smallest distance and its progress.
struct brute_result {
  double distance;
  double s;
};
brute_result brute_project(const route& r, double x, double y) {
  brute_result best{1e300, 0.0};
  const int n = static_cast<int>(std::ceil(r.length() / 1e-3));
  for (int k = 0; k <= n; ++k) {
    const double s = std::fmin(r.length(), 1e-3 * k);
    const route_sample q = r.sample(s);
    const double d = std::hypot(x - q.x, y - q.y);
    if (d < best.distance) best = {d, s};
  }
  return best;
}

double circular_gap(double a, double b, double lap) {
  double d = std::fmod(std::fabs(a - b), lap);
  return std::fmin(d, lap - d);
}

}  // namespace

TEST_SUITE("control/route") {
  TEST_CASE("the 3 x 3 m square is a closed 12 m loop walked counter-clockwise") {
    auto sq = square_route(3.0, 0.4);
    REQUIRE(sq.has_value());
    const route& r = *sq;
    CHECK(r.closed());
    CHECK(r.segment_count() == 4);
    CHECK(r.length() == doctest::Approx(12.0));
    const double corners[4][2] = {{0, 0}, {3, 0}, {3, 3}, {0, 3}};
    const double headings[4] = {0.0, k_pi / 2, k_pi, -k_pi / 2};
    for (int i = 0; i < 4; ++i) {
      const route_sample q = r.sample(3.0 * i + 1e-9);
      CHECK(q.x == doctest::Approx(corners[i][0]).epsilon(1e-6));
      CHECK(q.y == doctest::Approx(corners[i][1]).epsilon(1e-6));
      CHECK(std::fabs(wrap_angle(q.heading - headings[i])) < 1e-12);
      CHECK(q.speed == 0.4);
    }
    // Wrapping: a lap further is the same point.
    const route_sample a = r.sample(4.2);
    const route_sample b = r.sample(4.2 + 3 * 12.0);
    CHECK(a.x == doctest::Approx(b.x));
    CHECK(a.y == doctest::Approx(b.y));
    CHECK(r.wrap_progress(-1.0) == doctest::Approx(11.0));
    auto named = named_route("square3m");
    REQUIRE(named.has_value());
    CHECK(named->length() == doctest::Approx(12.0));
    CHECK(named_route("circle").error() == errc::invalid_argument);
    CHECK(named_route(nullptr).error() == errc::null_pointer);
    CHECK(square_route(-1.0).error() == errc::invalid_argument);
  }

  TEST_CASE("projection equals a brute-force search and signs the cross-track error") {
    const route_point pts[] = {{0, 0, 0.5}, {4, 0, 0.3}, {5, 2, 0.6}, {2, 4, 0.5}, {-1, 2, 0.5}};
    for (bool closed : {false, true}) {
      auto made = route::make(span<const route_point>(pts, 5), closed);
      REQUIRE(made.has_value());
      const route& r = *made;
      std::mt19937 rng(7);
      std::uniform_real_distribution<double> ux(-2.0, 6.0), uy(-2.0, 5.0);
      for (int k = 0; k < 120; ++k) {
        pose2d p;
        p.x = ux(rng);
        p.y = uy(rng);
        p.yaw = 0.3;
        const route_projection pr = r.project(p);
        const brute_result br = brute_project(r, p.x, p.y);
        CHECK(std::fabs(pr.distance - br.distance) < 1e-3);  // brute force samples every 1 mm
        CHECK(pr.distance <= br.distance + 1e-12);           // exact projection is never worse
        CHECK(std::fabs(pr.cross_track) == doctest::Approx(pr.distance));
        CHECK(std::hypot(pr.x - p.x, pr.y - p.y) == doctest::Approx(pr.distance));
        // The sign: left of the segment's direction is positive.
        const route_segment& g = r.segment(pr.segment);
        const double side = g.ux * (p.y - g.y0) - g.uy * (p.x - g.x0);
        if (std::fabs(side) > 1e-9) CHECK((side > 0) == (pr.cross_track > 0));
        CHECK(pr.heading_error == doctest::Approx(wrap_angle(0.3 - g.heading)));
        const route_sample at = r.sample(pr.s);
        CHECK(std::hypot(at.x - pr.x, at.y - pr.y) < 1e-9);
      }
    }
    // Inside the counter-clockwise square is left of the route.
    auto sq = square_route();
    pose2d centre;
    centre.x = 1.5;
    centre.y = 1.5;
    CHECK(sq->project(centre).cross_track == doctest::Approx(1.5));
    pose2d below;
    below.x = 1.0;
    below.y = -0.25;
    const route_projection pb = sq->project(below);
    CHECK(pb.cross_track == doctest::Approx(-0.25));
    CHECK(pb.s == doctest::Approx(1.0));
    pose2d spun = below;
    spun.yaw = 2 * k_pi + 0.1;
    CHECK(sq->project(spun).heading_error == doctest::Approx(0.1));
  }

  TEST_CASE("projection near a hint stays on its own leg of a hairpin") {
    const route_point pts[] = {{0, 0, 0.5}, {10, 0, 0.5}, {10, 0.5, 0.5}, {0, 0.5, 0.5}};
    auto made = route::make(span<const route_point>(pts, 4), false);
    REQUIRE(made.has_value());
    pose2d p;
    p.x = 5.0;
    p.y = 0.3;  // 0.3 m left of the outbound leg, 0.2 m from the return leg
    const route_projection global = made->project(p);
    CHECK(global.segment == 2);
    CHECK(global.distance == doctest::Approx(0.2));
    const route_projection near = made->project_near(p, 5.0, 0.5, 1.5);
    CHECK(near.segment == 0);
    CHECK(near.s == doctest::Approx(5.0));
    CHECK(near.cross_track == doctest::Approx(0.3));
  }

  TEST_CASE("project_near finds the global answer close to the route, across the seam") {
    auto sq = square_route();
    const route& r = *sq;
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> us(0.0, 12.0), uo(-0.3, 0.3), uh(-0.3, 0.3);
    for (int k = 0; k < 500; ++k) {
      const double s = us(rng);
      const route_sample q = r.sample(s);
      pose2d p;
      const double off = uo(rng);
      p.x = q.x - std::sin(q.heading) * off;
      p.y = q.y + std::cos(q.heading) * off;
      const double hint = s + uh(rng) + 12.0 * 3;  // unwrapped progress three laps on
      const route_projection a = r.project(p);
      const route_projection b = r.project_near(p, hint, 0.5, 1.5);
      CHECK(b.distance == doctest::Approx(a.distance));
      if (std::fabs(a.distance - b.distance) < 1e-12) CHECK(circular_gap(a.s, b.s, 12.0) < 0.7);
    }
  }

  TEST_CASE("bad routes are refused with a reason") {
    CHECK(route::make(span<const route_point>(), false).error() == errc::empty_input);
    const route_point one[] = {{0, 0, 0.5}};
    CHECK(route::make(span<const route_point>(one, 1), false).error() == errc::bad_size);
    const route_point two[] = {{0, 0, 0.5}, {1, 0, 0.5}};
    CHECK(route::make(span<const route_point>(two, 2), false).has_value());
    CHECK(route::make(span<const route_point>(two, 2), true).error() == errc::bad_size);
    const route_point nan_pt[] = {{0, 0, 0.5}, {std::nan(""), 0, 0.5}};
    CHECK(route::make(span<const route_point>(nan_pt, 2), false).error() == errc::not_finite);
    const route_point slow[] = {{0, 0, 0.0}, {1, 0, 0.5}};
    CHECK(route::make(span<const route_point>(slow, 2), false).error() == errc::invalid_argument);
    const route_point dup[] = {{0, 0, 0.5}, {1, 0, 0.5}, {1, 0, 0.5}};
    CHECK(route::make(span<const route_point>(dup, 3), false).error() == errc::invalid_argument);
    std::vector<route_point> many(route::k_max_points + 1);
    for (std::size_t i = 0; i < many.size(); ++i) many[i] = {static_cast<double>(i), 0.0, 0.5};
    CHECK(route::make(span<const route_point>(many.data(), many.size()), false).error() ==
          errc::capacity_exceeded);
    CHECK(
        route::make(span<const route_point>(many.data(), route::k_max_points), false).has_value());
    // A closed loop given with its first point repeated at the end closes itself.
    const route_point loop[] = {{0, 0, 0.5}, {2, 0, 0.5}, {2, 2, 0.5}, {0, 0, 0.5}};
    auto tri = route::make(span<const route_point>(loop, 4), true);
    REQUIRE(tri.has_value());
    CHECK(tri->segment_count() == 3);
    CHECK(tri->length() == doctest::Approx(4.0 + std::sqrt(8.0)));
  }

  TEST_CASE("building and querying a route never allocates") {
    quadnav_test::alloc_counter allocs;
    auto sq = square_route(3.0, 0.5);
    REQUIRE(sq.has_value());
    pose2d p;
    double acc = 0.0;
    for (int k = 0; k < 1000; ++k) {
      p.x = 0.01 * k;
      p.y = 0.5;
      acc += sq->project(p).distance + sq->project_near(p, 0.01 * k, 0.5, 1.5).s +
             sq->sample(0.013 * k).x;
    }
    CHECK(std::isfinite(acc));
    CHECK(allocs.count() == 0);
  }
}
