#include "eval/saliency_image.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/error.h"
#include "render/map_image.h"

namespace hexnav::eval {
namespace {

constexpr double kPi = 3.14159265358979323846;

// render_map_image's world-to-pixel map: D fills the image but for a margin, y up.
struct Frame {
  double margin, scale;
  explicit Frame(int size) : margin(std::max(4.0, std::round(size * 0.02))), scale(size - 2 * margin) {}
  Vec2d px(Vec2d p) const { return {margin + p.x * scale, margin + (1.0 - p.y) * scale}; }
};

// The world corners of ego-lattice cell h (pointy-top, circumradius s) seen from agent x toward goal g.
std::vector<Vec2d> cell_corners(Axial h, const HexConfig& c, Vec2 x, Vec2 g) {
  const double dx = double(g.x) - x.x, dy = double(g.y) - x.y, L = std::hypot(dx, dy);
  const double ct = dx / L, st = dy / L;
  const double cx = std::sqrt(3.0) * c.s * (h.q + h.r / 2.0), cy = 1.5 * c.s * h.r;
  std::vector<Vec2d> out;
  for (int k = 0; k < 6; ++k) {
    const double a = kPi / 180.0 * (60.0 * k - 30.0);
    const double ex = cx + c.s * std::cos(a), ey = cy + c.s * std::sin(a);
    out.push_back({x.x + ct * ex - st * ey, x.y + st * ex + ct * ey});
  }
  return out;
}

void fill_polygon(Image& image, const std::vector<Vec2d>& p, Rgb color) {
  for (size_t k = 1; k + 1 < p.size(); ++k) fill_triangle(image, p[0], p[k], p[k + 1], color);
}

void outline(Image& image, const std::vector<Vec2d>& p, Rgb color, double width) {
  for (size_t k = 0; k < p.size(); ++k) draw_line(image, p[k], p[(k + 1) % p.size()], color, width);
}

void markers(Image& image, const Frame& f, Vec2 agent, Vec2 goal, double unit) {
  const Vec2d a = f.px(to_double(agent)), g = f.px(to_double(goal));
  const Rgb blue{40, 110, 230}, green{30, 190, 80}, white{255, 255, 255};
  for (double r = 0; r <= 5 * unit; r += 0.5) {
    for (int k = 0; k < 24; ++k) {
      const double t = 2 * kPi * k / 24;
      image.set(int(a.x + r * std::cos(t)), int(a.y + r * std::sin(t)), r > 4 * unit ? white : blue);
    }
  }
  // a five-pointed star
  std::vector<Vec2d> star;
  for (int k = 0; k < 10; ++k) {
    const double t = -kPi / 2 + kPi * k / 5, r = (k % 2 ? 3.0 : 8.0) * unit;
    star.push_back({g.x + r * std::cos(t), g.y + r * std::sin(t)});
  }
  for (size_t k = 0; k < star.size(); ++k) fill_triangle(image, g, star[k], star[(k + 1) % star.size()], green);
  outline(image, star, white, 1);
}

void colour_bar(Image& image, int x, int y, int w, int h, double max_value, const std::string& what) {
  for (int i = 0; i < w; ++i) fill_rect(image, x + i, y, x + i + 1, y + h, inferno(double(i) / std::max(1, w - 1)));
  char buf[96];
  std::snprintf(buf, sizeof buf, "0 .. %.3g  (%s)", max_value, what.c_str());
  draw_text(image, x, y + h + 3, buf, {30, 30, 30}, 1);
}

}  // namespace

Rgb inferno(double u) {
  // matplotlib's inferno at u = 0, 1/8, ..., 1
  static const Rgb stops[9] = {{0, 0, 4},     {31, 12, 72},   {85, 15, 109},  {136, 34, 106}, {186, 54, 85},
                               {227, 89, 51}, {249, 140, 10}, {249, 201, 50}, {252, 255, 164}};
  u = std::isfinite(u) ? std::min(1.0, std::max(0.0, u)) : 0.0;
  const double x = u * 8;
  const int i = std::min(7, int(x));
  const double f = x - i;
  auto mix = [&](uint8_t a, uint8_t b) { return uint8_t(std::lround(a + (b - a) * f)); };
  return {mix(stops[i].r, stops[i + 1].r), mix(stops[i].g, stops[i + 1].g), mix(stops[i].b, stops[i + 1].b)};
}

Image render_saliency(const Map& map, const Saliency& s, const std::string& title, int panel_px) {
  const bool hex = s.obs == "hex";
  if (!hex && s.obs != "tris") throw Error("render_saliency: observation \"" + s.obs + "\" (expected hex or tris)");
  const int panels = hex ? 2 : 1, gap = 12, top = 30, bottom = 40;
  const int size = std::max(64, panel_px);
  Image sheet(panels * size + (panels + 1) * gap, top + size + bottom, {255, 255, 255});
  draw_text(sheet, gap, 8, title, {30, 30, 30}, 1);
  const Frame f(size);
  const double unit = std::max(1.0, size / 400.0);
  MapImageStyle style;
  style.size_px = size;
  const Image base = render_map_image(map, style);
  const auto& tris = map.geometry.obstacle_triangles;
  float tri_max = 0;
  for (size_t i = 0; i < s.triangle.size(); ++i) {
    if (s.triangle_id[i] >= 0) tri_max = std::max(tri_max, s.triangle[i]);
  }
  const Rgb ring_grey{150, 150, 150}, kept_ink{40, 40, 40};
  auto ring_outlines = [&](Image& image) {
    for (int32_t i = 0; i < hex_cell_count(s.hex.R); ++i) {
      std::vector<Vec2d> corners = cell_corners(hex_cell_at(i, s.hex.R), s.hex, s.agent, s.goal);
      for (Vec2d& p : corners) p = f.px(p);
      outline(image, corners, ring_grey, unit);
    }
  };
  auto draw_triangles = [&](Image& image) {
    for (size_t i = 0; i < s.triangle.size(); ++i) {
      const int32_t t = s.triangle_id[i];
      if (t < 0) continue;
      if (size_t(t) >= tris.size()) throw Error("render_saliency: triangle " + std::to_string(t) + " is not on the map");
      const Triangle& tri = tris[size_t(t)];
      fill_triangle(image, f.px(to_double(tri.a)), f.px(to_double(tri.b)), f.px(to_double(tri.c)),
                    inferno(tri_max > 0 ? s.triangle[i] / tri_max : 0.0));
    }
  };
  if (hex) {
    Image cells = base;
    float cell_max = 0;
    for (size_t m = 0; m < s.cell.size(); ++m) {
      if (s.cell_mask[m]) cell_max = std::max(cell_max, s.cell[m]);
    }
    for (size_t m = 0; m < s.cell.size(); ++m) {
      if (!s.cell_mask[m]) continue;
      std::vector<Vec2d> corners = cell_corners(s.cell_of_row[m], s.hex, s.agent, s.goal);
      for (Vec2d& p : corners) p = f.px(p);
      const Rgb c = inferno(cell_max > 0 ? s.cell[m] / cell_max : 0.0);
      Image layer = cells;
      fill_polygon(layer, corners, c);
      for (int y = 0; y < size; ++y) {
        for (int x = 0; x < size; ++x) {
          const Rgb p = layer.at(x, y), q = cells.at(x, y);
          if (p.r != q.r || p.g != q.g || p.b != q.b) cells.blend(x, y, c, 0.75f);
        }
      }
    }
    ring_outlines(cells);
    for (size_t m = 0; m < s.cell.size(); ++m) {
      if (!s.cell_mask[m]) continue;
      std::vector<Vec2d> corners = cell_corners(s.cell_of_row[m], s.hex, s.agent, s.goal);
      for (Vec2d& p : corners) p = f.px(p);
      outline(cells, corners, kept_ink, 1.5 * unit);
    }
    markers(cells, f, s.agent, s.goal, unit);
    blit(sheet, cells, gap, top);
    draw_text(sheet, gap, top - 12, "per cell (kept cells filled, ring outlined)", {30, 30, 30}, 1);
    colour_bar(sheet, gap, top + size + 6, std::min(200, size / 2), 10, cell_max, "cell sum");
    Image triangles = base;
    draw_triangles(triangles);
    ring_outlines(triangles);
    markers(triangles, f, s.agent, s.goal, unit);
    blit(sheet, triangles, 2 * gap + size, top);
    draw_text(sheet, 2 * gap + size, top - 12, "per triangle", {30, 30, 30}, 1);
    colour_bar(sheet, 2 * gap + size, top + size + 6, std::min(200, size / 2), 10, tri_max, "triangle sum");
  } else {
    Image triangles = base;
    draw_triangles(triangles);
    markers(triangles, f, s.agent, s.goal, unit);
    blit(sheet, triangles, gap, top);
    colour_bar(sheet, gap, top + size + 6, std::min(200, size / 2), 10, tri_max, "triangle sum");
  }
  return sheet;
}

}  // namespace hexnav::eval
