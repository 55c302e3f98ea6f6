/// @file
/// Adaptive gamma correction (AGC) as enhancement policies (image/enhance.hpp):
///
/// - `truncated_agc`: the paper's method (section 2.2, eqs. 1-9), the project default;
/// - `agcwd`: adaptive gamma correction with weighting distribution, untruncated
///   (Huang, Cheng and Chiu, IEEE TIP 22(3), 2013);
/// - `iagcwd`: improved AGCWD (Cao, Li, Li and Zhang, Computers & Electrical Engineering 66, 2018):
///   truncated CDF for dimmed images, AGCWD of the negative image for bright ones;
/// - `no_enhancement` (enhance.hpp): the identity.
///
/// All share one pipeline: histogram (eq. 2) -> mean and standard deviation (eqs. 7, 1) ->
/// weighted distribution (eq. 3) -> normalised running sum (eqs. 4-5) -> gamma per level (eq. 6,
/// truncated by eq. 8) -> 256-entry LUT of eq. 9 -> LUT apply (image/lut.hpp, SIMD backends).
/// How each ambiguity of the paper was resolved, and the measurements behind the defaults, are
/// in docs/agc.md.
///
/// Every policy object holds its histogram, scratch and LUT inline (about 9.5 KiB): `apply`
/// never allocates. `in` and `out` may be the same pixels (in place). On an error nothing is
/// written and the report of the previous frame is kept.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>

#include "quadnav/core/status.hpp"
#include "quadnav/image/enhance.hpp"
#include "quadnav/image/histogram.hpp"
#include "quadnav/image/lut.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::image {

/// Contrast class of eq. 1: `low` when lambda = stddev / 255 <= the contrast threshold.
enum class contrast_class : std::uint8_t { low, high };
/// Brightness class: `dim` (eq. 7 / Cao's "dimmed"), `normal`, or `bright` (IAGCWD only).
enum class brightness_class : std::uint8_t { dim, normal, bright };

constexpr const char* to_string(contrast_class c) noexcept {
  return c == contrast_class::low ? "low" : "high";
}
constexpr const char* to_string(brightness_class b) noexcept {
  return b == brightness_class::dim ? "dim" : b == brightness_class::bright ? "bright" : "normal";
}

/// What a policy measured and did on the last frame it accepted.
struct agc_report {
  double mean = 0.0;    ///< mean gray level of the counted pixels (0..255), eq. 7's m_I
  double stddev = 0.0;  ///< standard deviation of the gray level (0..127.5)
  double lambda = 0.0;  ///< stddev / 255, eq. 1's lambda on [0, 1]
  contrast_class contrast = contrast_class::high;
  brightness_class brightness = brightness_class::normal;
  bool applied = false;    ///< false: the frame was passed through unchanged (gate closed)
  bool negative = false;   ///< IAGCWD's bright branch (AGCWD of the negative image)
  double alpha = 0.0;      ///< weighting exponent used (eq. 3), 0 when not applied
  double gamma_min = 1.0;  ///< smallest gamma' over the gray levels present in the frame
  double gamma_max = 1.0;  ///< largest gamma' over the gray levels present in the frame
  std::uint32_t pixels_counted = 0;  ///< pixels in the histogram (fewer with row_step > 1)
};

namespace detail {

/// ln(a / 255) for a = 1..255 (entry 0 unused), computed once.
inline const double* log_level_table() noexcept {
  struct table_t {
    double v[256];
    table_t() noexcept {
      v[0] = 0.0;
      for (int a = 1; a < 256; ++a) v[a] = std::log(static_cast<double>(a) / 255.0);
    }
  };
  static const table_t table;
  return table.v;
}

/// Eqs. 2-6, 8 and 9 on a histogram: builds `lut` and the gamma range over the present levels.
///
/// P(a) = n_a / N (eq. 2); P_wd(a) = P_max ((P(a) - P_min) / (P_max - P_min))^alpha (eq. 3; P_min
/// and P_max over all 256 levels; when P_max == P_min every P_wd = P_max); C_wd(a) = sum_{k<=a}
/// P_wd(k) / sum_k P_wd(k) (eqs. 4-5 as a running sum); gamma(a) = 1 - C_wd(a) (eq. 6), clamped
/// to [0, 1]; gamma'(a) = max(tau, gamma(a)) (eq. 8; tau = 0 is untruncated AGCWD);
/// lut(a) = round(255 (a / 255)^gamma'(a)) (eq. 9), except lut(0) = 0 (0^0 would make a black
/// frame white). Precondition: count > 0, alpha > 0, tau in [0, 1]. No allocation.
inline void build_wd_gamma_lut(const std::uint32_t* bins, std::uint32_t count, double alpha,
                               double tau, lut8& lut, double& gamma_min,
                               double& gamma_max) noexcept {
  const double n = static_cast<double>(count);
  std::uint32_t cmin = bins[0], cmax = bins[0];
  for (int a = 1; a < 256; ++a) {
    cmin = bins[a] < cmin ? bins[a] : cmin;
    cmax = bins[a] > cmax ? bins[a] : cmax;
  }
  const double pmin = static_cast<double>(cmin) / n;
  const double pmax = static_cast<double>(cmax) / n;
  const double range = pmax - pmin;
  double pwd[256];
  double total = 0.0;
  for (int a = 0; a < 256; ++a) {
    const double p = static_cast<double>(bins[a]) / n;
    pwd[a] = range > 0.0 ? pmax * std::pow((p - pmin) / range, alpha) : pmax;
    total += pwd[a];
  }
  const double* ln = log_level_table();
  double run = 0.0;
  gamma_min = 1.0;
  gamma_max = 0.0;
  bool any = false;
  lut.v[0] = 0;
  for (int a = 0; a < 256; ++a) {
    run += pwd[a];
    double g = total > 0.0 ? 1.0 - run / total : 1.0;
    g = g < 0.0 ? 0.0 : (g > 1.0 ? 1.0 : g);
    g = g < tau ? tau : g;
    if (bins[a] != 0) {
      gamma_min = g < gamma_min ? g : gamma_min;
      gamma_max = g > gamma_max ? g : gamma_max;
      any = true;
    }
    if (a == 0) continue;
    const double y = 255.0 * std::exp(g * ln[a]);
    const double r = std::floor(y + 0.5);
    lut.v[a] = static_cast<std::uint8_t>(r > 255.0 ? 255.0 : r);
  }
  if (!any) gamma_min = gamma_max = 1.0;
}

inline bool finite_in(double v, double lo, double hi) noexcept {
  return std::isfinite(v) && v >= lo && v <= hi;
}

/// The state and the final steps every AGC policy shares.
template <class Backend>
class agc_engine {
 public:
  static_assert(simd::is_available_v<Backend>, "this SIMD backend is not compiled in");

  const agc_report& report() const noexcept { return report_; }
  const lut8& lut() const noexcept { return lut_; }
  const histogram256& histogram() const noexcept { return hist_; }

 protected:
  /// Validates the views and fills hist_ and the statistics of `r`.
  status measure(const_gray8_view in, gray8_view out, int row_step, double contrast_threshold,
                 agc_report& r) noexcept {
    QUADNAV_TRY(check_enhance_views(in, out));
    QUADNAV_TRY(compute_histogram<Backend>(in, hist_, scratch_, row_step));
    r.mean = hist_.mean();
    r.stddev = hist_.stddev();
    r.lambda = r.stddev / 255.0;
    r.contrast = r.lambda <= contrast_threshold ? contrast_class::low : contrast_class::high;
    r.pixels_counted = hist_.count;
    return status::success();
  }

  /// Builds the LUT of eqs. 3-9 from hist_ (reversed for the negative image) and applies it.
  status enhance(const_gray8_view in, gray8_view out, double alpha, double tau, bool negative,
                 agc_report& r) noexcept {
    if (negative) {
      std::uint32_t rev[256];
      for (int a = 0; a < 256; ++a) rev[a] = hist_.bins[255 - a];
      lut8 neg;
      build_wd_gamma_lut(rev, hist_.count, alpha, tau, neg, r.gamma_min, r.gamma_max);
      // Enhance the negative, then negate back: out(a) = 255 - neg(255 - a).
      for (int a = 0; a < 256; ++a) lut_.v[a] = static_cast<std::uint8_t>(255 - neg.v[255 - a]);
    } else {
      build_wd_gamma_lut(hist_.bins, hist_.count, alpha, tau, lut_, r.gamma_min, r.gamma_max);
    }
    r.applied = true;
    r.negative = negative;
    r.alpha = alpha;
    QUADNAV_TRY(apply_lut<Backend>(in, out, lut_));
    report_ = r;
    return status::success();
  }

  /// Passes the frame through (copy, or nothing in place).
  status pass(const_gray8_view in, gray8_view out, agc_report& r) noexcept {
    lut_ = lut8::identity();
    r.applied = false;
    r.negative = false;
    r.alpha = 0.0;
    r.gamma_min = r.gamma_max = 1.0;
    QUADNAV_TRY(no_enhancement{}.apply(in, out));
    report_ = r;
    return status::success();
  }

 private:
  histogram256 hist_{};
  histogram_scratch scratch_{};
  lut8 lut_ = lut8::identity();
  agc_report report_{};
};

/// The parameter checks the policies share (each returns success or invalid_argument).
inline status check_gate_mean(double v) noexcept {
  return finite_in(v, 0.0, 256.0) ? status::success()
                                  : status(errc::invalid_argument, "gate_mean must be in [0, 256]");
}
inline status check_contrast_threshold(double v) noexcept {
  return finite_in(v, 0.0, 1.0)
             ? status::success()
             : status(errc::invalid_argument, "contrast_threshold must be in [0, 1]");
}
inline status check_alpha(double v) noexcept {
  return finite_in(v, 1e-6, 16.0)
             ? status::success()
             : status(errc::invalid_argument, "the weighting exponent must be in (0, 16]");
}
inline status check_tau(double v) noexcept {
  return finite_in(v, 0.0, 1.0) ? status::success()
                                : status(errc::invalid_argument, "tau must be in [0, 1]");
}
inline status check_row_step(int v) noexcept {
  return v >= 1 && v <= 64 ? status::success()
                           : status(errc::invalid_argument, "row_step must be in [1, 64]");
}

/// What every AGC policy class shares: its parameters (validated on set_params and on every
/// apply) and the first step of apply (validate, then measure the frame).
template <class Params, class Backend>
class agc_policy : public agc_engine<Backend> {
 public:
  using params_type = Params;

  agc_policy() noexcept = default;
  /// Invalid parameters are kept and make every apply() fail with invalid_argument.
  explicit agc_policy(const Params& p) noexcept : p_(p) {}

  /// Replaces the parameters; invalid ones are refused (the old ones stay).
  status set_params(const Params& p) noexcept {
    QUADNAV_TRY(p.validate());
    p_ = p;
    return status::success();
  }
  const Params& params() const noexcept { return p_; }

 protected:
  /// Validates the parameters and the views, and measures the frame into `r`.
  status begin(const_gray8_view in, gray8_view out, agc_report& r) noexcept {
    QUADNAV_TRY(p_.validate());
    return this->measure(in, out, p_.row_step, p_.contrast_threshold, r);
  }

  Params p_{};
};

}  // namespace detail

// ---- the paper's truncated AGC -----------------------------------------------------------------

/// Parameters of the paper's truncated AGC (section 2.2). Defaults: see docs/agc.md for how each
/// was chosen (measured on darkened real images and real night frames).
struct truncated_agc_params {
  /// Eq. 7: enhance only when the mean gray level is below this (8-bit units). 256 = always.
  double gate_mean = 80.0;
  /// Eq. 1: lambda = stddev / 255 <= this is the low-contrast class.
  double contrast_threshold = 0.25;
  /// Eq. 3 weighting exponent for the high-contrast class (Huang et al.'s 0.5; no dim
  /// high-contrast frames were in the measured data, docs/agc.md).
  double alpha_high = 0.5;
  /// Eq. 3 weighting exponent for the low-contrast class (the only thing the class changes);
  /// 1.0 measured best on night frames (bench/RESULTS.md).
  double alpha_low = 1.0;
  /// Eq. 8 truncation: gamma' = max(tau, gamma), in [0, 1]; 0 = untruncated. Every tau > 0
  /// measured lost correct graf1 -> graf3 matches at night; 0 is the default (docs/agc.md).
  double tau = 0.0;
  /// Histogram row subsampling (1 = every row); the LUT error it causes is in bench/RESULTS.md.
  int row_step = 1;

  /// Success when every field is finite and in range.
  status validate() const noexcept {
    QUADNAV_TRY(detail::check_gate_mean(gate_mean));
    QUADNAV_TRY(detail::check_contrast_threshold(contrast_threshold));
    QUADNAV_TRY(detail::check_alpha(alpha_high));
    QUADNAV_TRY(detail::check_alpha(alpha_low));
    QUADNAV_TRY(detail::check_tau(tau));
    return detail::check_row_step(row_step);
  }
};

/// The paper's truncated adaptive gamma correction (eqs. 1-9) as an enhancement policy.
/// @tparam Backend SIMD backend of the histogram and the LUT apply.
template <class Backend = simd::best_backend>
class basic_truncated_agc : public detail::agc_policy<truncated_agc_params, Backend> {
  using base = detail::agc_policy<truncated_agc_params, Backend>;
  using base::p_;

 public:
  using typename base::params_type;
  static constexpr const char* name = "truncated";

  using base::base;  // (), (params): invalid parameters make every apply() fail

  /// Enhances `in` into `out` (same size; in place allowed). No allocation.
  status apply(const_gray8_view in, gray8_view out) noexcept {
    agc_report r;
    QUADNAV_TRY(this->begin(in, out, r));
    r.brightness = r.mean < p_.gate_mean ? brightness_class::dim : brightness_class::normal;
    if (r.brightness != brightness_class::dim) return this->pass(in, out, r);
    const double alpha = r.contrast == contrast_class::low ? p_.alpha_low : p_.alpha_high;
    return this->enhance(in, out, alpha, p_.tau, false, r);
  }
};

// ---- AGCWD (Huang et al. 2013) -----------------------------------------------------------------

/// Parameters of untruncated AGCWD (Huang et al., IEEE TIP 2013).
struct agcwd_params {
  /// Enhance only when the mean is below this; Huang et al. apply AGCWD to every image (256).
  double gate_mean = 256.0;
  /// Reported only (AGCWD has no contrast class).
  double contrast_threshold = 0.25;
  /// Eq. 3 weighting exponent (Huang et al.'s alpha; 0.5 in their experiments).
  double alpha = 0.5;
  int row_step = 1;

  status validate() const noexcept {
    QUADNAV_TRY(detail::check_gate_mean(gate_mean));
    QUADNAV_TRY(detail::check_contrast_threshold(contrast_threshold));
    QUADNAV_TRY(detail::check_alpha(alpha));
    return detail::check_row_step(row_step);
  }
};

/// AGCWD: gamma(a) = 1 - C_wd(a) without truncation.
template <class Backend = simd::best_backend>
class basic_agcwd : public detail::agc_policy<agcwd_params, Backend> {
  using base = detail::agc_policy<agcwd_params, Backend>;
  using base::p_;

 public:
  using typename base::params_type;
  static constexpr const char* name = "agcwd";

  using base::base;  // (), (params): invalid parameters make every apply() fail

  /// Enhances `in` into `out` (same size; in place allowed). No allocation.
  status apply(const_gray8_view in, gray8_view out) noexcept {
    agc_report r;
    QUADNAV_TRY(this->begin(in, out, r));
    r.brightness = r.mean < p_.gate_mean ? brightness_class::dim : brightness_class::normal;
    if (r.brightness != brightness_class::dim) return this->pass(in, out, r);
    return this->enhance(in, out, p_.alpha, 0.0, false, r);
  }
};

// ---- IAGCWD (Cao et al. 2018) ------------------------------------------------------------------

/// Parameters of IAGCWD (Cao et al. 2018). The image is dimmed when
/// (mean - mean_ref) / mean_ref < -dim_threshold and bright when it is > bright_threshold;
/// other images pass unchanged.
struct iagcwd_params {
  double mean_ref = 112.0;           ///< Cao et al.'s expected global mean
  double dim_threshold = 0.3;        ///< dimmed below mean_ref (1 - 0.3) = 78.4
  double bright_threshold = 0.3;     ///< bright above mean_ref (1 + 0.3) = 145.6
  double alpha_dimmed = 0.75;        ///< eq. 3 exponent for dimmed images
  double tau_dimmed = 0.5;           ///< truncation of gamma for dimmed images
  double alpha_bright = 0.25;        ///< eq. 3 exponent for the negative of bright images
  double contrast_threshold = 0.25;  ///< reported only
  int row_step = 1;

  status validate() const noexcept {
    if (!detail::finite_in(mean_ref, 1.0, 255.0))
      return status(errc::invalid_argument, "mean_ref must be in [1, 255]");
    if (!detail::finite_in(dim_threshold, 0.0, 1.0) ||
        !detail::finite_in(bright_threshold, 0.0, 4.0))
      return status(errc::invalid_argument, "IAGCWD brightness thresholds out of range");
    QUADNAV_TRY(detail::check_alpha(alpha_dimmed));
    QUADNAV_TRY(detail::check_alpha(alpha_bright));
    QUADNAV_TRY(detail::check_tau(tau_dimmed));
    QUADNAV_TRY(detail::check_contrast_threshold(contrast_threshold));
    return detail::check_row_step(row_step);
  }
};

/// IAGCWD: truncated AGCWD for dimmed images, AGCWD of the negative for bright ones.
template <class Backend = simd::best_backend>
class basic_iagcwd : public detail::agc_policy<iagcwd_params, Backend> {
  using base = detail::agc_policy<iagcwd_params, Backend>;
  using base::p_;

 public:
  using typename base::params_type;
  static constexpr const char* name = "iagcwd";

  using base::base;  // (), (params): invalid parameters make every apply() fail

  /// Enhances `in` into `out` (same size; in place allowed). No allocation.
  status apply(const_gray8_view in, gray8_view out) noexcept {
    agc_report r;
    QUADNAV_TRY(this->begin(in, out, r));
    const double t = (r.mean - p_.mean_ref) / p_.mean_ref;
    if (t < -p_.dim_threshold) {
      r.brightness = brightness_class::dim;
      return this->enhance(in, out, p_.alpha_dimmed, p_.tau_dimmed, false, r);
    }
    if (t > p_.bright_threshold) {
      r.brightness = brightness_class::bright;
      return this->enhance(in, out, p_.alpha_bright, 0.0, true, r);
    }
    r.brightness = brightness_class::normal;
    return this->pass(in, out, r);
  }
};

/// The policies with the best compiled backend: the names the feature module uses.
using truncated_agc = basic_truncated_agc<>;
using agcwd = basic_agcwd<>;
using iagcwd = basic_iagcwd<>;

static_assert(is_enhancement_policy_v<truncated_agc>);
static_assert(is_enhancement_policy_v<agcwd>);
static_assert(is_enhancement_policy_v<iagcwd>);

}  // namespace quadnav::image
