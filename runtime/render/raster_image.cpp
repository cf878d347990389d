#include "render/raster_image.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/error.h"
#include "maps/map_io.h"

#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STBI_WRITE_NO_STDIO
#include <stb_image_write.h>
#include <stb_easy_font.h>

namespace hexnav {

Image::Image(int width, int height, Rgb background) : m_width(width), m_height(height) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384) {
    throw Error("image size " + std::to_string(width) + " x " + std::to_string(height) +
                " is outside [1, 16384] pixels per side");
  }
  m_pixels.resize(std::size_t(width) * std::size_t(height) * 3);
  for (std::size_t i = 0; i < m_pixels.size(); i += 3) {
    m_pixels[i] = background.r;
    m_pixels[i + 1] = background.g;
    m_pixels[i + 2] = background.b;
  }
}

Rgb Image::at(int x, int y) const {
  const uint8_t* p = &m_pixels[(std::size_t(y) * m_width + x) * 3];
  return {p[0], p[1], p[2]};
}

void Image::set(int x, int y, Rgb c) {
  if (x < 0 || y < 0 || x >= m_width || y >= m_height) return;
  uint8_t* p = &m_pixels[(std::size_t(y) * m_width + x) * 3];
  p[0] = c.r;
  p[1] = c.g;
  p[2] = c.b;
}

void Image::blend(int x, int y, Rgb c, float alpha) {
  if (x < 0 || y < 0 || x >= m_width || y >= m_height) return;
  alpha = std::min(1.0f, std::max(0.0f, alpha));
  uint8_t* p = &m_pixels[(std::size_t(y) * m_width + x) * 3];
  const uint8_t src[3] = {c.r, c.g, c.b};
  for (int k = 0; k < 3; ++k) p[k] = uint8_t(std::lround(p[k] + alpha * (float(src[k]) - float(p[k]))));
}

namespace {

double edge(Vec2d a, Vec2d b, double px, double py) {
  return (b.x - a.x) * (py - a.y) - (b.y - a.y) * (px - a.x);
}

// stb_easy_font indexes its glyph table by (c - 32): anything outside
// printable ASCII (control bytes, UTF-8) is drawn as '?'.
std::string printable(const std::string& text) {
  std::string out = text;
  for (char& c : out) {
    if (c != '\n' && (c < 32 || c > 126)) c = '?';
  }
  return out;
}

// Pixel range [lo, hi] whose centres may lie in [v0, v1], clipped to [0, n-1].
void centre_range(double v0, double v1, int n, int* lo, int* hi) {
  *lo = int(std::max(0.0, std::ceil(v0 - 0.5)));
  *hi = int(std::min(double(n - 1), std::floor(v1 - 0.5)));
}

}  // namespace

void fill_triangle(Image& image, Vec2d a, Vec2d b, Vec2d c, Rgb color) {
  const double area = edge(a, b, c.x, c.y);
  if (!(std::fabs(area) > 0) || !std::isfinite(area)) return;
  int x0, x1, y0, y1;
  centre_range(std::min({a.x, b.x, c.x}), std::max({a.x, b.x, c.x}), image.width(), &x0, &x1);
  centre_range(std::min({a.y, b.y, c.y}), std::max({a.y, b.y, c.y}), image.height(), &y0, &y1);
  const double s = area > 0 ? 1.0 : -1.0;
  for (int y = y0; y <= y1; ++y) {
    const double py = y + 0.5;
    for (int x = x0; x <= x1; ++x) {
      const double px = x + 0.5;
      if (s * edge(a, b, px, py) >= 0 && s * edge(b, c, px, py) >= 0 && s * edge(c, a, px, py) >= 0) {
        image.set(x, y, color);
      }
    }
  }
}

void fill_rect(Image& image, double x0, double y0, double x1, double y1, Rgb color) {
  int i0, i1, j0, j1;
  centre_range(std::min(x0, x1), std::max(x0, x1), image.width(), &i0, &i1);
  centre_range(std::min(y0, y1), std::max(y0, y1), image.height(), &j0, &j1);
  for (int y = j0; y <= j1; ++y) {
    for (int x = i0; x <= i1; ++x) image.set(x, y, color);
  }
}

void draw_line(Image& image, Vec2d p, Vec2d q, Rgb color, double width) {
  const double h = 0.5 * std::max(width, 0.0);
  const Vec2d d = q - p;
  const double len = std::sqrt(norm2(d));
  if (!std::isfinite(len)) return;
  if (len == 0) {
    fill_rect(image, p.x - h, p.y - h, p.x + h, p.y + h, color);
    return;
  }
  const Vec2d u = d / len;            // along the segment
  const Vec2d n{-u.y * h, u.x * h};   // across, half the width
  const Vec2d a = p - u * h, b = q + u * h;  // square caps
  const Vec2d c0 = a + n, c1 = b + n, c2 = b - n, c3 = a - n;
  fill_triangle(image, c0, c1, c2, color);
  fill_triangle(image, c0, c2, c3, color);
}

void draw_text(Image& image, int x, int y, const std::string& text, Rgb color, int scale) {
  if (text.empty()) return;
  scale = std::max(scale, 1);
  // stb_easy_font writes 4 vertices of 16 bytes per quad, ~270 bytes per character.
  std::vector<char> buffer(text.size() * 400 + 1024);
  std::string copy = printable(text);
  const int quads = stb_easy_font_print(0, 0, copy.data(), nullptr, buffer.data(), int(buffer.size()));
  for (int qd = 0; qd < quads; ++qd) {
    const float* v = reinterpret_cast<const float*>(buffer.data() + std::size_t(qd) * 64);
    // vertices 0 and 2 are opposite corners (x, y, z, color: 16 bytes each)
    const double qx0 = v[0], qy0 = v[1], qx1 = v[8], qy1 = v[9];
    fill_rect(image, x + scale * std::min(qx0, qx1), y + scale * std::min(qy0, qy1),
              x + scale * std::max(qx0, qx1), y + scale * std::max(qy0, qy1), color);
  }
}

int text_width(const std::string& text, int scale) {
  std::string copy = printable(text);
  return std::max(scale, 1) * stb_easy_font_width(copy.data());
}

int text_height(const std::string& text, int scale) {
  std::string copy = printable(text);
  return std::max(scale, 1) * stb_easy_font_height(copy.data());
}

void blit(Image& dst, const Image& src, int x, int y) {
  for (int sy = 0; sy < src.height(); ++sy) {
    for (int sx = 0; sx < src.width(); ++sx) dst.set(x + sx, y + sy, src.at(sx, sy));
  }
}

Image downsample(const Image& image, int factor) {
  if (factor <= 1) return image;
  const int w = std::max(1, image.width() / factor), h = std::max(1, image.height() / factor);
  Image out(w, h);
  const int n = factor * factor;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      int sum[3] = {0, 0, 0};
      for (int dy = 0; dy < factor; ++dy) {
        for (int dx = 0; dx < factor; ++dx) {
          const int sx = std::min(x * factor + dx, image.width() - 1);
          const int sy = std::min(y * factor + dy, image.height() - 1);
          const Rgb c = image.at(sx, sy);
          sum[0] += c.r;
          sum[1] += c.g;
          sum[2] += c.b;
        }
      }
      out.set(x, y, {uint8_t((sum[0] + n / 2) / n), uint8_t((sum[1] + n / 2) / n), uint8_t((sum[2] + n / 2) / n)});
    }
  }
  return out;
}

void write_png(const Image& image, const std::string& path) {
  std::string png;
  auto append = [](void* context, void* data, int size) {
    static_cast<std::string*>(context)->append(static_cast<const char*>(data), std::size_t(size));
  };
  const int ok = stbi_write_png_to_func(append, &png, image.width(), image.height(), 3, image.data(),
                                        image.width() * 3);
  if (!ok) throw Error(path + ": cannot encode the PNG image");
  write_file_atomically(path, png);
}

}  // namespace hexnav
