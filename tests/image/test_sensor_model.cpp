// The night sensor model: expected level and noise against the physics it states, seeded
// reproducibility, bad input, no allocation.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "quadnav/image/sensor_model.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::image;
using quadnav_test::guarded_image;

namespace {
void stats(const guarded_image& g, double& mean, double& var) {
  auto v = g.cview();
  double s = 0, s2 = 0;
  const double n = static_cast<double>(g.width()) * g.height();
  for (int y = 0; y < g.height(); ++y)
    for (int x = 0; x < g.width(); ++x) s += v(x, y);
  mean = s / n;
  for (int y = 0; y < g.height(); ++y)
    for (int x = 0; x < g.width(); ++x) s2 += (v(x, y) - mean) * (v(x, y) - mean);
  var = s2 / n;
}
}  // namespace

TEST_SUITE("image/sensor_model") {
  TEST_CASE("a flat frame: mean and variance follow linear irradiance, shot and read noise") {
    // Source level 200 -> E = (200/255)^2.2; electrons mu = E * exposure * full_well.
    for (double exposure : {0.05, 0.2}) {
      night_sensor_params p;
      p.exposure = exposure;
      p.full_well = 1000.0;
      p.read_noise = 3.0;
      night_sensor s(p);
      guarded_image clean(400, 300), out(400, 300);
      clean.fill(200);
      quadnav_test::alloc_counter allocs;
      REQUIRE(s.render(clean.cview(), out.view()).ok());
      CHECK(allocs.count() == 0);
      CHECK(out.guards_intact());
      const double mu = std::pow(200.0 / 255.0, 2.2) * exposure * 1000.0;
      const double dn_per_e = 255.0 / 1000.0;
      double m, v;
      stats(out, m, v);
      INFO("exposure " << exposure << " mean " << m << " var " << v);
      CHECK(m == doctest::Approx(mu * dn_per_e).epsilon(0.01));
      // Variance in DN^2: (shot mu + read^2) * gain^2 plus the quantisation's 1/12.
      const double expect_var = (mu + 9.0) * dn_per_e * dn_per_e + 1.0 / 12.0;
      CHECK(v == doctest::Approx(expect_var).epsilon(0.06));
    }
  }

  TEST_CASE("darkening keeps order and a black frame stays near black") {
    guarded_image ramp(256, 40), out(256, 40);
    auto rv = ramp.view();
    for (int y = 0; y < 40; ++y)
      for (int x = 0; x < 256; ++x) rv(x, y) = static_cast<std::uint8_t>(x);
    night_sensor_params p;
    p.read_noise = 0.0;
    night_sensor s(p);
    REQUIRE(s.render(ramp.cview(), out.view()).ok());
    // Column means increase (within noise) along the ramp; the top column is ~ exposure * 255.
    auto col_mean = [&](int x) {
      double sum = 0;
      for (int y = 0; y < 40; ++y) sum += out.cview()(x, y);
      return sum / 40.0;
    };
    CHECK(col_mean(0) == 0.0);
    CHECK(col_mean(255) == doctest::Approx(0.15 * 255.0).epsilon(0.05));
    CHECK(col_mean(200) > col_mean(100));
    CHECK(col_mean(100) > col_mean(30));
  }

  TEST_CASE("the same seed gives the same frame; another seed another") {
    guarded_image clean(97, 31), a(97, 31), b(97, 31), c(97, 31);
    clean.fill_random(4);
    night_sensor_params p;
    p.seed = 42;
    night_sensor s1(p), s2(p);
    REQUIRE(s1.render(clean.cview(), a.view()).ok());
    REQUIRE(s2.render(clean.cview(), b.view()).ok());
    CHECK(a.same_pixels(b));
    p.seed = 43;
    night_sensor s3(p);
    REQUIRE(s3.render(clean.cview(), c.view()).ok());
    CHECK_FALSE(a.same_pixels(c));
    s1.reseed(42);
    REQUIRE(s1.render(clean.cview(), c.view()).ok());
    CHECK(a.same_pixels(c));
    // In place equals out of place.
    s1.reseed(42);
    REQUIRE(s1.render(clean.cview(), clean.view()).ok());
    CHECK(clean.same_pixels(a));
  }

  TEST_CASE("the Poisson sampler has the right mean and variance on both branches") {
    night_sensor s;
    for (double mu : {0.7, 12.0, 80.0}) {
      double sum = 0, sum2 = 0;
      const int n = 40000;
      bool nonneg = true;
      for (int i = 0; i < n; ++i) {
        const double k = s.poisson(mu);
        nonneg = nonneg && k >= 0.0 && k == std::floor(k);
        sum += k;
        sum2 += k * k;
      }
      CHECK(nonneg);
      const double m = sum / n, var = sum2 / n - m * m;
      CHECK(m == doctest::Approx(mu).epsilon(0.03));
      CHECK(var == doctest::Approx(mu).epsilon(0.06));
    }
  }

  TEST_CASE("bad input and parameters are refused, nothing written") {
    guarded_image a(20, 5), b(20, 5), c(21, 5);
    a.fill(100);
    b.fill(9);
    night_sensor s;
    CHECK(s.render(const_gray8_view(), b.view()) == errc::empty_input);
    CHECK(s.render(a.cview(), c.view()) == errc::bad_size);
    gray8_view av = a.view();
    CHECK(s.render(const_gray8_view(av.sub(0, 0, 19, 5)),
                   gray8_view(av.data() + 1, 19, 5, av.stride())) == errc::invalid_argument);
    night_sensor_params p;
    p.exposure = 0.0;
    CHECK(night_sensor(p).render(a.cview(), b.view()) == errc::invalid_argument);
    p.exposure = 0.1;
    p.read_noise = std::nan("");
    CHECK(night_sensor(p).render(a.cview(), b.view()) == errc::invalid_argument);
    guarded_image b9(20, 5);
    b9.fill(9);
    CHECK(b.same_pixels(b9));
  }
}
