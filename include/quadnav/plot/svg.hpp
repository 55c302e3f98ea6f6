/// @file
/// A small dependency-free SVG writer for the figures of evaluations and experiments: line
/// plots, several series with a legend, scatter/line plots coloured by a value with a colour bar,
/// axes with "nice" ticks, titles and labels, optional equal aspect (for trajectories).
///
///     quadnav::plot::figure f("ATE over time", "t [s]", "error [cm]");
///     f.line(t, vision_err, "vision only");
///     f.line(t, fusion_err, "fusion");
///     f.save("error.svg");
///
///     quadnav::plot::figure g("Trajectory", "x [m]", "y [m]");
///     g.equal_aspect(true);
///     g.line(gt_x, gt_y, "ground truth", "#444444");
///     g.colored(x, y, err_cm, "fusion", "position error [cm]");   // coloured path + colour bar
///
/// Colours: a fixed qualitative cycle (Okabe-Ito, colour-blind safe) for series; viridis
/// (matplotlib's perceptually uniform map, sampled at 9 points and interpolated) for values.
/// Non-finite points are skipped (a line is broken there). The figure keeps copies of the data
/// and allocates (not for per-frame paths).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "quadnav/core/status.hpp"

namespace quadnav::plot {

/// An RGB colour as "#rrggbb".
inline std::string rgb_hex(double r, double g, double b) {
  auto c = [](double v) { return static_cast<int>(std::lround(std::clamp(v, 0.0, 1.0) * 255.0)); };
  char buf[8];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", c(r), c(g), c(b));
  return buf;
}

/// Viridis at u in [0, 1].
inline std::string viridis(double u) {
  static constexpr double k[9][3] = {
      {0.267, 0.005, 0.329}, {0.283, 0.141, 0.458}, {0.254, 0.265, 0.530},
      {0.207, 0.372, 0.553}, {0.164, 0.471, 0.558}, {0.128, 0.567, 0.551},
      {0.135, 0.659, 0.518}, {0.478, 0.821, 0.318}, {0.993, 0.906, 0.144}};
  if (!std::isfinite(u)) u = 0.0;
  u = std::clamp(u, 0.0, 1.0) * 8.0;
  const int i = std::min(7, static_cast<int>(u));
  const double f = u - i;
  return rgb_hex(k[i][0] + f * (k[i + 1][0] - k[i][0]), k[i][1] + f * (k[i + 1][1] - k[i][1]),
                 k[i][2] + f * (k[i + 1][2] - k[i][2]));
}

/// The i-th colour of the series cycle (Okabe and Ito, 2008).
inline const char* cycle_color(std::size_t i) {
  static const char* const k[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7",
                                  "#E69F00", "#56B4E9", "#000000", "#F0E442"};
  return k[i % 8];
}

/// Tick positions: about `target` "nice" steps (1, 2, 5 x 10^k) covering [lo, hi].
inline std::vector<double> nice_ticks(double lo, double hi, int target = 6) {
  std::vector<double> ticks;
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) return ticks;
  const double raw = (hi - lo) / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double norm = raw / mag;
  const double step = (norm < 1.5 ? 1.0 : norm < 3.0 ? 2.0 : norm < 7.0 ? 5.0 : 10.0) * mag;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step)
    ticks.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
  return ticks;
}

/// A text label for a tick value (no trailing zeros).
inline std::string tick_label(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

/// Escapes &, <, > and quotes for SVG text.
inline std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

/// One figure with one set of axes.
class figure {
 public:
  explicit figure(std::string title = "", std::string xlabel = "", std::string ylabel = "",
                  int width = 860, int height = 560)
      : title_(std::move(title)),
        xlabel_(std::move(xlabel)),
        ylabel_(std::move(ylabel)),
        width_(width),
        height_(height) {}

  /// Same scale on both axes (trajectories).
  figure& equal_aspect(bool on) {
    equal_ = on;
    return *this;
  }
  /// Fixes the y range instead of fitting the data.
  figure& y_range(double lo, double hi) {
    y_lo_ = lo;
    y_hi_ = hi;
    return *this;
  }
  /// A subtitle line under the title (e.g. the settings that produced the figure).
  figure& subtitle(std::string s) {
    subtitle_ = std::move(s);
    return *this;
  }

  /// A polyline. `color` empty: the next colour of the cycle. `dashed`: a dashed stroke.
  figure& line(const std::vector<double>& x, const std::vector<double>& y, std::string label,
               std::string color = "", double width = 1.6, bool dashed = false) {
    series s;
    s.kind = series::line_kind;
    s.x = x;
    s.y = y;
    s.label = std::move(label);
    s.color = color.empty() ? cycle_color(next_color_++) : std::move(color);
    s.width = width;
    s.dashed = dashed;
    series_.push_back(std::move(s));
    return *this;
  }
  /// Points (circles of radius `radius` px).
  figure& scatter(const std::vector<double>& x, const std::vector<double>& y, std::string label,
                  std::string color = "", double radius = 2.5) {
    series s;
    s.kind = series::scatter_kind;
    s.x = x;
    s.y = y;
    s.label = std::move(label);
    s.color = color.empty() ? cycle_color(next_color_++) : std::move(color);
    s.width = radius;
    series_.push_back(std::move(s));
    return *this;
  }
  /// A path coloured segment by segment by `values` (viridis), with a colour bar titled
  /// `value_label` (one colour bar per figure: the range covers every coloured series).
  figure& colored(const std::vector<double>& x, const std::vector<double>& y,
                  const std::vector<double>& values, std::string label, std::string value_label,
                  double width = 2.4) {
    series s;
    s.kind = series::colored_kind;
    s.x = x;
    s.y = y;
    s.v = values;
    s.label = std::move(label);
    s.width = width;
    value_label_ = std::move(value_label);
    series_.push_back(std::move(s));
    return *this;
  }

  /// The SVG document.
  std::string svg() const {
    // data ranges
    const double inf = std::numeric_limits<double>::infinity();
    double x0 = inf, x1 = -inf, y0 = inf, y1 = -inf;
    double v0 = inf, v1 = -inf;
    for (const auto& s : series_) {
      const std::size_t n = std::min(s.x.size(), s.y.size());
      for (std::size_t i = 0; i < n; ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
        x0 = std::min(x0, s.x[i]);
        x1 = std::max(x1, s.x[i]);
        y0 = std::min(y0, s.y[i]);
        y1 = std::max(y1, s.y[i]);
        if (s.kind == series::colored_kind && i < s.v.size() && std::isfinite(s.v[i])) {
          v0 = std::min(v0, s.v[i]);
          v1 = std::max(v1, s.v[i]);
        }
      }
    }
    if (!(x1 >= x0)) x0 = 0, x1 = 1;
    if (!(y1 >= y0)) y0 = 0, y1 = 1;
    if (std::isfinite(y_lo_) && std::isfinite(y_hi_)) y0 = y_lo_, y1 = y_hi_;
    if (x1 - x0 < 1e-12) x0 -= 0.5, x1 += 0.5;
    if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
    const bool has_bar = std::isfinite(v0);
    if (has_bar && v1 - v0 < 1e-12) v1 = v0 + 1.0;
    // margins: 5 % of the range
    {
      const double mx = 0.04 * (x1 - x0), my = 0.05 * (y1 - y0);
      x0 -= mx, x1 += mx;
      if (!std::isfinite(y_lo_)) y0 -= my, y1 += my;
    }
    const double left = 78, right = has_bar ? 120 : 28, top = subtitle_.empty() ? 50 : 68,
                 bottom = 60;
    double pw = width_ - left - right, ph = height_ - top - bottom;
    if (equal_) {
      // widen the range of the axis that is relatively shorter
      const double sx = pw / (x1 - x0), sy = ph / (y1 - y0);
      if (sx > sy) {
        const double c = 0.5 * (x0 + x1), half = 0.5 * pw / sy;
        x0 = c - half, x1 = c + half;
      } else {
        const double c = 0.5 * (y0 + y1), half = 0.5 * ph / sx;
        y0 = c - half, y1 = c + half;
      }
    }
    auto px = [&](double x) { return left + (x - x0) / (x1 - x0) * pw; };
    auto py = [&](double y) { return top + (y1 - y) / (y1 - y0) * ph; };

    std::string o;
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" "
                  "viewBox=\"0 0 %d %d\" font-family=\"Helvetica, Arial, sans-serif\">\n"
                  "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n",
                  width_, height_, width_, height_);
    o += buf;
    // title
    std::snprintf(buf, sizeof buf,
                  "<text x=\"%.1f\" y=\"28\" font-size=\"18\" font-weight=\"bold\" "
                  "text-anchor=\"middle\">",
                  left + pw / 2);
    o += buf + xml_escape(title_) + "</text>\n";
    if (!subtitle_.empty()) {
      std::snprintf(buf, sizeof buf,
                    "<text x=\"%.1f\" y=\"48\" font-size=\"12\" fill=\"#555\" "
                    "text-anchor=\"middle\">",
                    left + pw / 2);
      o += buf + xml_escape(subtitle_) + "</text>\n";
    }
    // grid and ticks
    o += "<g stroke=\"#e4e4e4\" stroke-width=\"1\">\n";
    const std::vector<double> xt = nice_ticks(x0, x1, 8), yt = nice_ticks(y0, y1, 6);
    for (double t : xt) {
      std::snprintf(buf, sizeof buf, "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\"/>\n",
                    px(t), top, px(t), top + ph);
      o += buf;
    }
    for (double t : yt) {
      std::snprintf(buf, sizeof buf, "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\"/>\n",
                    left, py(t), left + pw, py(t));
      o += buf;
    }
    o += "</g>\n<g font-size=\"12\" fill=\"#333\">\n";
    for (double t : xt) {
      std::snprintf(buf, sizeof buf, "<text x=\"%.2f\" y=\"%.2f\" text-anchor=\"middle\">", px(t),
                    top + ph + 18);
      o += buf + tick_label(t) + "</text>\n";
    }
    for (double t : yt) {
      std::snprintf(buf, sizeof buf, "<text x=\"%.2f\" y=\"%.2f\" text-anchor=\"end\">", left - 8,
                    py(t) + 4);
      o += buf + tick_label(t) + "</text>\n";
    }
    o += "</g>\n";
    // axis labels
    std::snprintf(buf, sizeof buf,
                  "<text x=\"%.1f\" y=\"%.1f\" font-size=\"14\" text-anchor=\"middle\">",
                  left + pw / 2, static_cast<double>(height_) - 16);
    o += buf + xml_escape(xlabel_) + "</text>\n";
    std::snprintf(buf, sizeof buf,
                  "<text x=\"18\" y=\"%.1f\" font-size=\"14\" text-anchor=\"middle\" "
                  "transform=\"rotate(-90 18 %.1f)\">",
                  top + ph / 2, top + ph / 2);
    o += buf + xml_escape(ylabel_) + "</text>\n";
    // clip to the plot area
    std::snprintf(buf, sizeof buf,
                  "<defs><clipPath id=\"plotarea\"><rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" "
                  "height=\"%.1f\"/></clipPath></defs>\n<g clip-path=\"url(#plotarea)\">\n",
                  left, top, pw, ph);
    o += buf;
    for (const auto& s : series_) {
      const std::size_t n = std::min(s.x.size(), s.y.size());
      if (s.kind == series::line_kind) {
        std::string d;
        bool pen = false;
        for (std::size_t i = 0; i < n; ++i) {
          if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
            pen = false;
            continue;
          }
          std::snprintf(buf, sizeof buf, "%s%.2f %.2f ", pen ? "L" : "M", px(s.x[i]), py(s.y[i]));
          d += buf;
          pen = true;
        }
        std::snprintf(buf, sizeof buf,
                      "<path fill=\"none\" stroke=\"%s\" stroke-width=\"%.2f\" "
                      "stroke-linejoin=\"round\"%s d=\"",
                      s.color.c_str(), s.width, s.dashed ? " stroke-dasharray=\"6 4\"" : "");
        o += buf + d + "\"/>\n";
      } else if (s.kind == series::scatter_kind) {
        std::snprintf(buf, sizeof buf, "<g fill=\"%s\" fill-opacity=\"0.8\">\n", s.color.c_str());
        o += buf;
        for (std::size_t i = 0; i < n; ++i) {
          if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
          std::snprintf(buf, sizeof buf, "<circle cx=\"%.2f\" cy=\"%.2f\" r=\"%.2f\"/>\n",
                        px(s.x[i]), py(s.y[i]), s.width);
          o += buf;
        }
        o += "</g>\n";
      } else {
        o += "<g stroke-linecap=\"round\">\n";
        for (std::size_t i = 0; i + 1 < n; ++i) {
          if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || !std::isfinite(s.x[i + 1]) ||
              !std::isfinite(s.y[i + 1]))
            continue;
          const double v = i < s.v.size() ? s.v[i] : v0;
          std::snprintf(buf, sizeof buf,
                        "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\" stroke=\"%s\" "
                        "stroke-width=\"%.2f\"/>\n",
                        px(s.x[i]), py(s.y[i]), px(s.x[i + 1]), py(s.y[i + 1]),
                        viridis((v - v0) / (v1 - v0)).c_str(), s.width);
          o += buf;
        }
        o += "</g>\n";
      }
    }
    o += "</g>\n";
    // frame
    std::snprintf(buf, sizeof buf,
                  "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"none\" "
                  "stroke=\"#333\" stroke-width=\"1\"/>\n",
                  left, top, pw, ph);
    o += buf;
    // legend (top right inside the plot)
    std::size_t labelled = 0;
    std::size_t longest = 0;
    for (const auto& s : series_)
      if (!s.label.empty()) ++labelled, longest = std::max(longest, s.label.size());
    if (labelled > 0) {
      const double lw = 40.0 + 7.0 * static_cast<double>(longest),
                   lh = 8.0 + 18.0 * static_cast<double>(labelled);
      const double lx = left + pw - lw - 8, ly = top + 8;
      std::snprintf(buf, sizeof buf,
                    "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"white\" "
                    "fill-opacity=\"0.85\" stroke=\"#bbb\"/>\n",
                    lx, ly, lw, lh);
      o += buf;
      double yy = ly + 17;
      for (const auto& s : series_) {
        if (s.label.empty()) continue;
        const std::string col = s.kind == series::colored_kind ? viridis(0.6) : s.color;
        if (s.kind == series::scatter_kind) {
          std::snprintf(buf, sizeof buf,
                        "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"3.5\" fill=\"%s\"/>\n", lx + 18,
                        yy - 4, col.c_str());
        } else {
          std::snprintf(buf, sizeof buf,
                        "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\" "
                        "stroke-width=\"3\"%s/>\n",
                        lx + 8, yy - 4, lx + 30, yy - 4, col.c_str(),
                        s.dashed ? " stroke-dasharray=\"6 4\"" : "");
        }
        o += buf;
        std::snprintf(buf, sizeof buf, "<text x=\"%.1f\" y=\"%.1f\" font-size=\"12\">", lx + 36,
                      yy);
        o += buf + xml_escape(s.label) + "</text>\n";
        yy += 18;
      }
    }
    // colour bar
    if (has_bar) {
      const double bx = left + pw + 24, bw = 16;
      o += "<defs><linearGradient id=\"cbar\" x1=\"0\" y1=\"1\" x2=\"0\" y2=\"0\">\n";
      for (int i = 0; i <= 8; ++i) {
        std::snprintf(buf, sizeof buf, "<stop offset=\"%.3f\" stop-color=\"%s\"/>\n", i / 8.0,
                      viridis(i / 8.0).c_str());
        o += buf;
      }
      o += "</linearGradient></defs>\n";
      std::snprintf(buf, sizeof buf,
                    "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" "
                    "fill=\"url(#cbar)\" stroke=\"#333\"/>\n",
                    bx, top, bw, ph);
      o += buf;
      for (double t : nice_ticks(v0, v1, 6)) {
        const double yy = top + (v1 - t) / (v1 - v0) * ph;
        std::snprintf(buf, sizeof buf,
                      "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#333\"/>"
                      "<text x=\"%.1f\" y=\"%.1f\" font-size=\"11\">",
                      bx + bw, yy, bx + bw + 4, yy, bx + bw + 6, yy + 4);
        o += buf + tick_label(t) + "</text>\n";
      }
      std::snprintf(buf, sizeof buf,
                    "<text x=\"%.1f\" y=\"%.1f\" font-size=\"12\" text-anchor=\"middle\" "
                    "transform=\"rotate(-90 %.1f %.1f)\">",
                    bx + bw + 52, top + ph / 2, bx + bw + 52, top + ph / 2);
      o += buf + xml_escape(value_label_) + "</text>\n";
    }
    o += "</svg>\n";
    return o;
  }

  /// Writes the SVG to `path`. Errors: `io_error` when the file cannot be written.
  status save(const std::string& path) const {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (f == nullptr) return status(errc::io_error, "plot: cannot create the SVG file");
    const std::string s = svg();
    const bool ok = std::fwrite(s.data(), 1, s.size(), f) == s.size();
    const bool closed = std::fclose(f) == 0;
    if (!ok || !closed) return status(errc::io_error, "plot: writing the SVG file failed");
    return status::success();
  }

  std::size_t series_count() const noexcept { return series_.size(); }

 private:
  struct series {
    enum kind_t { line_kind, scatter_kind, colored_kind } kind = line_kind;
    std::vector<double> x, y, v;
    std::string label, color;
    double width = 1.6;
    bool dashed = false;
  };
  std::string title_, xlabel_, ylabel_, subtitle_, value_label_;
  int width_, height_;
  bool equal_ = false;
  double y_lo_ = std::numeric_limits<double>::quiet_NaN();
  double y_hi_ = std::numeric_limits<double>::quiet_NaN();
  std::vector<series> series_;
  std::size_t next_color_ = 0;
};

}  // namespace quadnav::plot
