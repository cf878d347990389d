#pragma once
// A small software rasteriser for map pictures (`hexnav maps render`): an RGB
// image, filled triangles, thick lines, bitmap text, PNG output. Coordinates
// are pixels: pixel (x, y) covers [x, x+1] x [y, y+1], y grows downwards, and
// a pixel is covered when its centre (x + 0.5, y + 0.5) is.
#include <cstdint>
#include <string>
#include <vector>

#include "core/vec2.h"

namespace hexnav {

struct Rgb {
  uint8_t r = 0, g = 0, b = 0;
};

// An 8-bit RGB image, row-major, no padding.
class Image {
 public:
  Image() = default;
  Image(int width, int height, Rgb background = {255, 255, 255});

  int width() const { return m_width; }
  int height() const { return m_height; }
  const uint8_t* data() const { return m_pixels.data(); }  // [height][width][3]

  Rgb at(int x, int y) const;                     // (x, y) inside the image
  void set(int x, int y, Rgb c);                  // ignored outside the image
  void blend(int x, int y, Rgb c, float alpha);   // c over the pixel, alpha in [0, 1]

 private:
  int m_width = 0, m_height = 0;
  std::vector<uint8_t> m_pixels;
};

// Fills the triangle (either orientation); a degenerate one covers nothing.
// Pixels whose centre lies on an edge are covered, so triangles sharing an
// edge leave no gap.
void fill_triangle(Image& image, Vec2d a, Vec2d b, Vec2d c, Rgb color);
// Fills the axis-aligned box [x0, x1] x [y0, y1].
void fill_rect(Image& image, double x0, double y0, double x1, double y1, Rgb color);
// A segment drawn as a rectangle `width` pixels wide with square caps (so
// polylines close their corners). Not antialiased: draw into a supersampled
// image and downsample() for smooth edges.
void draw_line(Image& image, Vec2d p, Vec2d q, Rgb color, double width = 1.0);

// Text in stb_easy_font's bitmap glyphs (ASCII, about 6 x 7 units per
// character at scale 1, a unit being `scale` pixels), top-left corner at (x, y).
void draw_text(Image& image, int x, int y, const std::string& text, Rgb color, int scale = 1);
int text_width(const std::string& text, int scale = 1);   // pixels
int text_height(const std::string& text, int scale = 1);  // pixels

// Copies `src` into `dst` with its top-left corner at (x, y), clipped.
void blit(Image& dst, const Image& src, int x, int y);
// Box-filter reduction by an integer factor (width and height divided, rounded down).
Image downsample(const Image& image, int factor);

// Writes a PNG atomically (temporary file beside `path`, then rename);
// throws hexnav::Error naming the path.
void write_png(const Image& image, const std::string& path);

}  // namespace hexnav
