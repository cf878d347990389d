#include "render/map_image.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace hexnav {
namespace {

const Rgb kOutside{255, 255, 255};
const Rgb kFree{246, 243, 234};
const Rgb kFreeEdge{212, 203, 178};
const Rgb kOutline{28, 32, 40};
const Rgb kBorder{0, 0, 0};
// Muted fills, one per polygon in turn, so touching polygons stay apart.
const Rgb kFills[] = {{104, 124, 148}, {121, 140, 110}, {150, 122, 104},
                      {128, 112, 150}, {102, 140, 136}, {146, 136, 100}};

Rgb darker(Rgb c, double k) { return {uint8_t(c.r * k), uint8_t(c.g * k), uint8_t(c.b * k)}; }

}  // namespace

Image render_map_image(const Map& map, const MapImageStyle& style) {
  if (style.size_px < 16 || style.size_px > 8192) {
    throw Error("map image size " + std::to_string(style.size_px) + " is outside [16, 8192] pixels");
  }
  // the supersampled canvas stays within Image's 16384 pixels a side: large
  // pictures are drawn at a lower factor (8192: 2)
  const int k = std::max(1, std::min({style.supersample, 8, 16384 / style.size_px}));
  const int size = style.size_px * k;
  const double margin = std::max(4.0, std::round(style.size_px * 0.02)) * k;
  const double scale = size - 2 * margin;
  auto px = [&](Vec2d p) { return Vec2d{margin + p.x * scale, margin + (1.0 - p.y) * scale}; };
  auto pf = [&](Vec2 p) { return px(to_double(p)); };

  Image image(size, size, kOutside);
  fill_rect(image, margin, margin, margin + scale, margin + scale, kFree);

  const ProcessedGeometry& g = map.geometry;
  if (style.free_edges) {
    for (const Triangle& t : g.free_triangles) {
      draw_line(image, pf(t.a), pf(t.b), kFreeEdge, 0.8 * k);
      draw_line(image, pf(t.b), pf(t.c), kFreeEdge, 0.8 * k);
      draw_line(image, pf(t.c), pf(t.a), kFreeEdge, 0.8 * k);
    }
  }
  const std::size_t n_fills = sizeof kFills / sizeof kFills[0];
  auto fill_of = [&](std::size_t t) {
    const std::size_t poly = t < g.obstacle_of_triangle.size() ? std::size_t(g.obstacle_of_triangle[t]) : 0;
    return kFills[poly % n_fills];
  };
  for (std::size_t t = 0; t < g.obstacle_triangles.size(); ++t) {
    const Triangle& tri = g.obstacle_triangles[t];
    fill_triangle(image, pf(tri.a), pf(tri.b), pf(tri.c), fill_of(t));
  }
  // Triangulation edges: thin, a darker shade of their polygon's fill.
  for (std::size_t t = 0; t < g.obstacle_triangles.size(); ++t) {
    const Triangle& tri = g.obstacle_triangles[t];
    const Rgb e = darker(fill_of(t), 0.62);
    draw_line(image, pf(tri.a), pf(tri.b), e, 0.7 * k);
    draw_line(image, pf(tri.b), pf(tri.c), e, 0.7 * k);
    draw_line(image, pf(tri.c), pf(tri.a), e, 0.7 * k);
  }
  // Polygon outlines (outer rings and holes).
  const double outline = std::max(1.0, style.size_px / 600.0) * 1.2 * k;
  for (const Polygon& poly : g.obstacles) {
    auto ring = [&](const Ring& r) {
      for (std::size_t i = 0; i < r.size(); ++i) {
        draw_line(image, px(r[i]), px(r[(i + 1) % r.size()]), kOutline, outline);
      }
    };
    ring(poly.outer);
    for (const Ring& h : poly.holes) ring(h);
  }
  // The border of D.
  const double border = std::max(1.0, style.size_px / 400.0) * 1.5 * k;
  const Vec2d c00 = px({0, 0}), c10 = px({1, 0}), c11 = px({1, 1}), c01 = px({0, 1});
  draw_line(image, c00, c10, kBorder, border);
  draw_line(image, c10, c11, kBorder, border);
  draw_line(image, c11, c01, kBorder, border);
  draw_line(image, c01, c00, kBorder, border);
  return downsample(image, k);
}

}  // namespace hexnav
