#include "render/line_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace hexnav {
namespace {

std::string tick_text(double v) {
  char s[32];
  const double a = std::fabs(v);
  if (a >= 1e4 || (a > 0 && a < 1e-2)) {
    std::snprintf(s, sizeof s, "%.2g", v);
  } else {
    std::snprintf(s, sizeof s, "%.3g", v);
  }
  return s;
}

}  // namespace

Image render_line_plot(const LinePlot& plot) {
  const int W = plot.width, H = plot.height;
  Image image(W, H);
  const int left = 70, right = 20, top = 40, bottom = 50;
  const double x0 = left, x1 = W - right, y0 = H - bottom, y1 = top;
  double xmin = INFINITY, xmax = -INFINITY;
  for (const PlotSeries& s : plot.series) {
    for (double v : s.x) {
      if (std::isfinite(v)) xmin = std::min(xmin, v), xmax = std::max(xmax, v);
    }
  }
  if (!(xmin < xmax)) {
    xmin = std::isfinite(xmin) ? xmin : 0;
    xmax = xmin + 1;
  }
  const double ymin = plot.y_min, ymax = plot.y_max > plot.y_min ? plot.y_max : plot.y_min + 1;
  auto px = [&](double x) { return x0 + (x - xmin) / (xmax - xmin) * (x1 - x0); };
  auto py = [&](double y) { return y0 + (std::clamp(y, ymin, ymax) - ymin) / (ymax - ymin) * (y1 - y0); };
  const Rgb grid{225, 225, 225}, ink{40, 40, 40};
  for (int k = 0; k <= 5; ++k) {
    const double yv = ymin + (ymax - ymin) * k / 5.0, xv = xmin + (xmax - xmin) * k / 5.0;
    draw_line(image, {x0, py(yv)}, {x1, py(yv)}, grid, 1.0);
    draw_line(image, {px(xv), y0}, {px(xv), y1}, grid, 1.0);
    const std::string ys = tick_text(yv), xs = tick_text(xv);
    draw_text(image, int(x0) - 8 - text_width(ys, 2), int(py(yv)) - 6, ys, ink, 2);
    // centred under its tick, but kept inside the image (the last one would overhang the right margin)
    const int xs_width = text_width(xs, 2);
    draw_text(image, std::clamp(int(px(xv)) - xs_width / 2, 0, std::max(0, W - 2 - xs_width)), int(y0) + 8, xs, ink, 2);
  }
  draw_line(image, {x0, y0}, {x1, y0}, ink, 1.5);
  draw_line(image, {x0, y0}, {x0, y1}, ink, 1.5);
  draw_text(image, (W - text_width(plot.title, 2)) / 2, 10, plot.title, ink, 2);
  draw_text(image, (W - text_width(plot.x_label, 2)) / 2, H - 22, plot.x_label, ink, 2);
  draw_text(image, 6, top - 24, plot.y_label, ink, 2);
  int legend_y = top + 6;
  for (const PlotSeries& s : plot.series) {
    bool have = false;
    Vec2d last{};
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      const Vec2d p{px(s.x[i]), py(s.y[i])};
      if (have) draw_line(image, last, p, s.color, 2.0);
      last = p;
      have = true;
    }
    fill_rect(image, x0 + 12, legend_y + 2, x0 + 30, legend_y + 8, s.color);
    draw_text(image, int(x0) + 36, legend_y - 2, s.label, ink, 2);
    legend_y += 18;
  }
  return image;
}

}  // namespace hexnav
