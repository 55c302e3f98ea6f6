// quadnav-test: scalar-twin
// quadnav-test: imgcodecs
// The adaptive gamma corrections against a double-precision reference of the paper's eqs. 1-9
// on real images, their monotonicity, the gate's edge cases, backends, in-place use, bad input
// and the no-allocation rule.
#include <doctest/doctest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "quadnav/image/agc.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/image/sensor_model.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::image;
using quadnav_test::guarded_image;

namespace {

/// Eqs. 1-9 computed straight from the pixels in double precision with std::pow (no code
/// shared with the library's histogram or LUT build).
struct reference_lut {
  int v[256];
  double mean, stddev;
};
reference_lut reference(const cv::Mat& g, double alpha, double tau, bool negative) {
  std::vector<double> count(256, 0.0);
  double s = 0.0;
  const double n = static_cast<double>(g.total());
  for (int y = 0; y < g.rows; ++y)
    for (int x = 0; x < g.cols; ++x) {
      const int a = g.at<std::uint8_t>(y, x);
      count[static_cast<std::size_t>(negative ? 255 - a : a)] += 1.0;
      s += a;
    }
  reference_lut r{};
  r.mean = s / n;
  double s2 = 0.0;
  for (int y = 0; y < g.rows; ++y)
    for (int x = 0; x < g.cols; ++x) {
      const double d = g.at<std::uint8_t>(y, x) - r.mean;
      s2 += d * d;
    }
  r.stddev = std::sqrt(s2 / n);
  std::vector<double> p(256), pwd(256);
  double pmin = 1.0, pmax = 0.0;
  for (std::size_t a = 0; a < 256; ++a) {
    p[a] = count[a] / n;  // eq. 2
    pmin = std::min(pmin, p[a]);
    pmax = std::max(pmax, p[a]);
  }
  double total = 0.0;
  for (std::size_t a = 0; a < 256; ++a) {  // eqs. 3-4
    pwd[a] = pmax > pmin ? pmax * std::pow((p[a] - pmin) / (pmax - pmin), alpha) : pmax;
    total += pwd[a];
  }
  double run = 0.0;
  int fwd[256];
  for (int a = 0; a < 256; ++a) {
    run += pwd[static_cast<std::size_t>(a)];
    const double cwd = run / total;                                      // eq. 5 as a running sum
    const double gamma = std::max(tau, 1.0 - cwd);                       // eqs. 6 and 8
    const double y = 255.0 * std::pow(a / 255.0, std::max(gamma, 0.0));  // eq. 9
    fwd[a] = a == 0 ? 0 : static_cast<int>(std::floor(y + 0.5));
  }
  for (int a = 0; a < 256; ++a) r.v[a] = negative ? 255 - fwd[255 - a] : fwd[a];
  return r;
}

cv::Mat load_gray(const std::string& path) {
  cv::Mat m = cv::imread(path, cv::IMREAD_GRAYSCALE);
  return m;
}
/// Real test images: the shipped LOL night photos, an EuRoC frame, and a darkened EuRoC frame.
std::vector<cv::Mat> real_images() {
  std::vector<cv::Mat> out;
  for (const char* f : {"lowlight/1.png", "lowlight/22.png", "lowlight/780.png"}) {
    cv::Mat m = load_gray(quadnav_test::test_data(f));
    REQUIRE_MESSAGE(!m.empty(), "missing fixture " << f);
    out.push_back(m);
  }
  cv::Mat e = load_gray(
      quadnav_test::test_data("euroc/V1_01_easy_mini/mav0/cam0/data/1403715274312143104.png"));
  REQUIRE(!e.empty());
  out.push_back(e);
  cv::Mat dark(e.size(), CV_8UC1);
  night_sensor sensor(night_sensor_params{});
  REQUIRE(sensor.render(quadnav::view_of(e), quadnav::view_of(dark)).ok());
  out.push_back(dark);
  return out;
}

/// Compares a policy's LUT with the reference: at most 1 level off anywhere (rounding of a value
/// within an ulp of .5), and at least 250 of 256 entries exact.
void check_lut(const lut8& got, const reference_lut& ref) {
  int exact = 0, worst = 0;
  for (int a = 0; a < 256; ++a) {
    const int d = std::abs(int{got.v[a]} - ref.v[a]);
    exact += d == 0;
    worst = std::max(worst, d);
  }
  CHECK(worst <= 1);
  CHECK(exact >= 250);
}

}  // namespace

TEST_SUITE("image/agc") {
  TEST_CASE("the EuRoC fixture frame exists") {
    CHECK(quadnav_test::file_exists(
        quadnav_test::test_data("euroc/V1_01_easy_mini/mav0/cam0/data/1403715274312143104.png")));
  }

  TEST_CASE("truncated AGC and AGCWD match the double reference of eqs. 1-9 on real images") {
    for (const cv::Mat& g : real_images()) {
      cv::Mat out(g.size(), CV_8UC1);
      for (double tau : {0.0, 0.2, 0.5}) {
        for (double alpha : {0.5, 0.75}) {
          truncated_agc_params p;
          p.gate_mean = 256.0;  // always apply, to check the curve on bright frames too
          p.tau = tau;
          p.alpha_low = p.alpha_high = alpha;
          truncated_agc agc(p);
          REQUIRE(agc.apply(quadnav::view_of(g), quadnav::view_of(out)).ok());
          const reference_lut ref = reference(g, alpha, tau, false);
          CHECK(agc.report().applied);
          CHECK(agc.report().mean == doctest::Approx(static_cast<double>(ref.mean)).epsilon(1e-12));
          CHECK(agc.report().stddev ==
                doctest::Approx(static_cast<double>(ref.stddev)).epsilon(1e-9));
          check_lut(agc.lut(), ref);
          CHECK(agc.lut().is_monotonic());
          CHECK(agc.report().gamma_min >= tau);
          CHECK(agc.report().gamma_max <= 1.0);
          // The output really is the LUT applied to the input.
          bool mapped = true;
          for (int y = 0; y < g.rows; y += 7)
            for (int x = 0; x < g.cols; ++x)
              mapped =
                  mapped && out.at<std::uint8_t>(y, x) == agc.lut().v[g.at<std::uint8_t>(y, x)];
          CHECK(mapped);
        }
      }
      agcwd w;
      REQUIRE(w.apply(quadnav::view_of(g), quadnav::view_of(out)).ok());
      check_lut(w.lut(), reference(g, 0.5, 0.0, false));
      CHECK(w.lut().is_monotonic());
    }
  }

  TEST_CASE("IAGCWD: truncated CDF for dimmed frames, negative AGCWD for bright ones") {
    for (const cv::Mat& g : real_images()) {
      cv::Mat out(g.size(), CV_8UC1);
      iagcwd q;
      REQUIRE(q.apply(quadnav::view_of(g), quadnav::view_of(out)).ok());
      const double t = (q.report().mean - 112.0) / 112.0;
      if (t < -0.3) {
        CHECK(q.report().brightness == brightness_class::dim);
        CHECK(q.report().applied);
        check_lut(q.lut(), reference(g, 0.75, 0.5, false));
      } else if (t > 0.3) {
        CHECK(q.report().brightness == brightness_class::bright);
        CHECK(q.report().negative);
        check_lut(q.lut(), reference(g, 0.25, 0.0, true));
      } else {
        CHECK_FALSE(q.report().applied);
      }
      CHECK(q.lut().is_monotonic());
    }
    // A bright synthetic frame takes the negative branch and is checked against the reference.
    cv::Mat bright(40, 64, CV_8UC1);
    for (int y = 0; y < 40; ++y)
      for (int x = 0; x < 64; ++x)
        bright.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(150 + (x * y) % 100);
    cv::Mat out(bright.size(), CV_8UC1);
    iagcwd q;
    REQUIRE(q.apply(quadnav::view_of(bright), quadnav::view_of(out)).ok());
    CHECK(q.report().brightness == brightness_class::bright);
    CHECK(q.report().negative);
    check_lut(q.lut(), reference(bright, 0.25, 0.0, true));
    CHECK(q.lut().is_monotonic());
  }

  TEST_CASE("the dim gate (eq. 7) and the contrast class (eq. 1) at their edges") {
    // 100 pixels: mean exactly 80 -> not dim; one level lower on one pixel -> dim.
    std::vector<std::uint8_t> px(100, 80);
    std::vector<std::uint8_t> out(100, 0);
    truncated_agc agc;
    REQUIRE(agc.apply(const_gray8_view(px.data(), 10, 10), gray8_view(out.data(), 10, 10)).ok());
    CHECK(agc.report().mean == 80.0);
    CHECK_FALSE(agc.report().applied);
    CHECK(out == px);  // passed through unchanged
    CHECK(agc.report().gamma_min == 1.0);
    px[37] = 79;
    REQUIRE(agc.apply(const_gray8_view(px.data(), 10, 10), gray8_view(out.data(), 10, 10)).ok());
    CHECK(agc.report().mean < 80.0);
    CHECK(agc.report().applied);
    CHECK(agc.report().brightness == brightness_class::dim);
    // Half 0, half 100: stddev exactly 50; lambda == threshold is the low class.
    std::vector<std::uint8_t> two(100, 0);
    for (std::size_t i = 50; i < 100; ++i) two[i] = 100;
    truncated_agc_params p;
    p.contrast_threshold = 50.0 / 255.0;
    p.alpha_low = 0.9;
    p.alpha_high = 0.3;
    truncated_agc c(p);
    REQUIRE(c.apply(const_gray8_view(two.data(), 10, 10), gray8_view(out.data(), 10, 10)).ok());
    CHECK(c.report().stddev == 50.0);
    CHECK(c.report().contrast == contrast_class::low);
    CHECK(c.report().alpha == 0.9);
    p.contrast_threshold = 49.9 / 255.0;
    REQUIRE(c.set_params(p).ok());
    REQUIRE(c.apply(const_gray8_view(two.data(), 10, 10), gray8_view(out.data(), 10, 10)).ok());
    CHECK(c.report().contrast == contrast_class::high);
    CHECK(c.report().alpha == 0.3);
  }

  TEST_CASE("degenerate frames: black stays black, a flat frame stays monotonic") {
    std::vector<std::uint8_t> black(64, 0), out(64, 77);
    for (int pol = 0; pol < 3; ++pol) {
      status s =
          pol == 0 ? truncated_agc().apply(const_gray8_view(black.data(), 8, 8),
                                           gray8_view(out.data(), 8, 8))
          : pol == 1
              ? agcwd().apply(const_gray8_view(black.data(), 8, 8), gray8_view(out.data(), 8, 8))
              : iagcwd().apply(const_gray8_view(black.data(), 8, 8), gray8_view(out.data(), 8, 8));
      REQUIRE(s.ok());
      CHECK(out == black);
    }
    std::vector<std::uint8_t> flat(64, 30);
    agcwd w;
    REQUIRE(w.apply(const_gray8_view(flat.data(), 8, 8), gray8_view(out.data(), 8, 8)).ok());
    CHECK(w.lut().is_monotonic());
    CHECK(w.report().stddev == 0.0);
    CHECK(w.report().contrast == contrast_class::low);
  }

  TEST_CASE_TEMPLATE_DEFINE("AGC policies: backends equal scalar, in place, no allocation", B,
                            agc_equiv) {
    std::uint32_t seed = 3;
    for (const auto& sz : quadnav_test::awkward_sizes()) {
      INFO(sz.w << "x" << sz.h << " backend " << std::string(B::name));
      guarded_image src(sz.w, sz.h), ref(sz.w, sz.h), out(sz.w, sz.h);
      src.fill_random(seed++);
      // Darken so the gate opens: v -> v / 4.
      auto sv = src.view();
      for (int y = 0; y < sz.h; ++y)
        for (int x = 0; x < sz.w; ++x) sv(x, y) = static_cast<std::uint8_t>(sv(x, y) / 4);
      basic_truncated_agc<simd::scalar_t> a_ref;
      basic_truncated_agc<B> a;
      REQUIRE(a_ref.apply(src.cview(), ref.view()).ok());
      basic_agcwd<B> w;
      basic_iagcwd<B> q;
      guarded_image o2(sz.w, sz.h), o3(sz.w, sz.h);
      quadnav_test::alloc_counter allocs;
      REQUIRE(a.apply(src.cview(), out.view()).ok());
      REQUIRE(w.apply(src.cview(), o2.view()).ok());
      REQUIRE(q.apply(src.cview(), o3.view()).ok());
      CHECK(allocs.count() == 0);
      CHECK(a.report().applied);
      CHECK(out.same_pixels(ref));
      CHECK(out.guards_intact());
      CHECK(o2.guards_intact());
      CHECK(o3.guards_intact());
      REQUIRE(a.apply(src.cview(), src.view()).ok());  // in place
      CHECK(src.same_pixels(ref));
      CHECK(src.guards_intact());
    }
  }
  TEST_CASE_TEMPLATE_APPLY(agc_equiv, simd::all_backends);

  TEST_CASE("row-subsampled histograms change the LUT little on a real frame") {
    cv::Mat e = load_gray(
        quadnav_test::test_data("euroc/V1_01_easy_mini/mav0/cam0/data/1403715274312143104.png"));
    REQUIRE(!e.empty());
    cv::Mat dark(e.size(), CV_8UC1), out(e.size(), CV_8UC1);
    night_sensor sensor;
    REQUIRE(sensor.render(quadnav::view_of(e), quadnav::view_of(dark)).ok());
    truncated_agc full;
    REQUIRE(full.apply(quadnav::view_of(dark), quadnav::view_of(out)).ok());
    for (int step : {2, 4}) {
      truncated_agc_params p;
      p.row_step = step;
      truncated_agc sub(p);
      REQUIRE(sub.apply(quadnav::view_of(dark), quadnav::view_of(out)).ok());
      CHECK(sub.report().pixels_counted < full.report().pixels_counted);
      int worst = 0;
      for (int a = 0; a < 256; ++a)
        worst = std::max(worst, std::abs(int{sub.lut().v[a]} - int{full.lut().v[a]}));
      CHECK(worst <= 3);
    }
  }

  TEST_CASE("bad input and bad parameters: clear errors, nothing written, report kept") {
    guarded_image a(20, 6), b(20, 6), c(19, 6);
    a.fill(10);
    b.fill(200);
    truncated_agc agc;
    REQUIRE(agc.apply(a.cview(), b.view()).ok());
    const agc_report before = agc.report();
    b.fill(200);
    std::uint8_t buf[64] = {};
    CHECK(agc.apply(const_gray8_view(), b.view()) == errc::empty_input);
    CHECK(agc.apply(const_gray8_view(nullptr, 20, 6, 20), b.view()) == errc::null_pointer);
    CHECK(agc.apply(const_gray8_view(buf, 8, 4, 5), gray8_view(buf, 8, 4, 8)) == errc::bad_stride);
    CHECK(agc.apply(a.cview(), c.view()) == errc::bad_size);
    gray8_view av = a.view();
    CHECK(agc.apply(const_gray8_view(av.sub(0, 0, 19, 6)),
                    gray8_view(av.data() + 1, 19, 6, av.stride())) == errc::invalid_argument);
    truncated_agc_params p;
    p.tau = std::nan("");
    CHECK(agc.set_params(p) == errc::invalid_argument);
    p.tau = 1.5;
    CHECK(agc.set_params(p) == errc::invalid_argument);
    p.tau = 0.3;
    p.alpha_high = 0.0;
    CHECK(agc.set_params(p) == errc::invalid_argument);
    p.alpha_high = 0.5;
    p.row_step = 0;
    CHECK(agc.set_params(p) == errc::invalid_argument);
    truncated_agc bad(p);
    CHECK(bad.apply(a.cview(), b.view()) == errc::invalid_argument);
    iagcwd_params qp;
    qp.mean_ref = -1.0;
    CHECK(iagcwd(qp).apply(a.cview(), b.view()) == errc::invalid_argument);
    agcwd_params wp;
    wp.alpha = std::numeric_limits<double>::infinity();
    CHECK(agcwd(wp).apply(a.cview(), b.view()) == errc::invalid_argument);
    guarded_image b200(20, 6);
    b200.fill(200);
    CHECK(b.same_pixels(b200));
    CHECK(b.guards_intact());
    CHECK(agc.report().mean == before.mean);
    CHECK(agc.report().applied == before.applied);
  }
}
