#pragma once
// Private to runtime/geom and runtime/maps: a GEOS context and owned geometries
// (the reentrant C API, geos_c.h), so that every GEOS object is freed on every
// path, errors included.
#include <geos_c.h>

#include <memory>
#include <string>
#include <vector>

#include "core/error.h"
#include "geom/polygon.h"

namespace hexnav {
namespace geos {

// One GEOS context per use; GEOS reports errors through a handler, which this
// keeps as the last message so that a failed call can say what went wrong.
class Context {
 public:
  Context() : m_handle(GEOS_init_r()) {
    if (!m_handle) throw Error("GEOS: could not create a context");
    GEOSContext_setErrorMessageHandler_r(m_handle, &Context::on_error, this);
  }
  ~Context() { GEOS_finish_r(m_handle); }
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  GEOSContextHandle_t get() const { return m_handle; }
  const std::string& last_error() const { return m_last_error; }

 private:
  static void on_error(const char* message, void* self) {
    static_cast<Context*>(self)->m_last_error = message ? message : "";
  }
  GEOSContextHandle_t m_handle;
  std::string m_last_error;
};

// An owned geometry; null when a GEOS call failed.
class Geometry {
 public:
  Geometry() = default;
  Geometry(const Context& ctx, GEOSGeometry* g) : m_ctx(ctx.get()), m_g(g) {}
  ~Geometry() { reset(); }
  Geometry(Geometry&& o) noexcept : m_ctx(o.m_ctx), m_g(o.m_g) { o.m_g = nullptr; }
  Geometry& operator=(Geometry&& o) noexcept {
    if (this != &o) {
      reset();
      m_ctx = o.m_ctx;
      m_g = o.m_g;
      o.m_g = nullptr;
    }
    return *this;
  }
  Geometry(const Geometry&) = delete;
  Geometry& operator=(const Geometry&) = delete;

  GEOSGeometry* get() const { return m_g; }
  explicit operator bool() const { return m_g != nullptr; }
  // Gives up ownership (for GEOS calls that take it, such as collections).
  GEOSGeometry* release() {
    GEOSGeometry* g = m_g;
    m_g = nullptr;
    return g;
  }
  void reset() {
    if (m_g) GEOSGeom_destroy_r(m_ctx, m_g);
    m_g = nullptr;
  }

 private:
  GEOSContextHandle_t m_ctx = nullptr;
  GEOSGeometry* m_g = nullptr;
};

// Throws hexnav::Error naming `what` and GEOS's last message when g is null.
inline Geometry checked(const Context& ctx, GEOSGeometry* g, const char* what) {
  if (!g) throw Error(std::string("GEOS: ") + what + " failed: " + ctx.last_error());
  return Geometry(ctx, g);
}

// A closed linear ring from a ring of vertices (the closing vertex is added
// when absent). The ring needs at least 3 vertices.
template <class V>
inline Geometry make_linear_ring(const Context& ctx, const std::vector<V>& ring) {
  std::vector<double> xy;
  xy.reserve(2 * ring.size() + 2);
  for (const V& v : ring) {
    xy.push_back(double(v.x));
    xy.push_back(double(v.y));
  }
  if (!ring.empty() && (ring.front().x != ring.back().x || ring.front().y != ring.back().y)) {
    xy.push_back(double(ring.front().x));
    xy.push_back(double(ring.front().y));
  }
  GEOSCoordSequence* seq =
      GEOSCoordSeq_copyFromBuffer_r(ctx.get(), xy.data(), xy.size() / 2, 0, 0);
  if (!seq) throw Error("GEOS: coordinate sequence failed: " + ctx.last_error());
  return checked(ctx, GEOSGeom_createLinearRing_r(ctx.get(), seq), "linear ring");
}

inline Geometry make_polygon(const Context& ctx, const Polygon& polygon) {
  Geometry shell = make_linear_ring(ctx, polygon.outer);
  std::vector<Geometry> holes;
  holes.reserve(polygon.holes.size());
  for (const Ring& h : polygon.holes) holes.push_back(make_linear_ring(ctx, h));
  std::vector<GEOSGeometry*> raw(holes.size());
  for (std::size_t i = 0; i < holes.size(); ++i) raw[i] = holes[i].get();
  GEOSGeometry* g = GEOSGeom_createPolygon_r(ctx.get(), shell.get(), raw.data(),
                                             static_cast<unsigned>(raw.size()));
  if (!g) throw Error("GEOS: polygon failed: " + ctx.last_error());
  // the polygon owns the rings now
  shell.release();
  for (Geometry& h : holes) h.release();
  return Geometry(ctx, g);
}

// A MultiPolygon of the polygons (empty when there are none). Touching or
// overlapping parts make it invalid as a MultiPolygon, which buffer and union
// accept.
inline Geometry make_multipolygon(const Context& ctx, const std::vector<Polygon>& polygons) {
  std::vector<Geometry> parts;
  parts.reserve(polygons.size());
  for (const Polygon& p : polygons) parts.push_back(make_polygon(ctx, p));
  std::vector<GEOSGeometry*> raw(parts.size());
  for (std::size_t i = 0; i < parts.size(); ++i) raw[i] = parts[i].get();
  GEOSGeometry* g = GEOSGeom_createCollection_r(ctx.get(), GEOS_MULTIPOLYGON, raw.data(),
                                                static_cast<unsigned>(raw.size()));
  if (!g) throw Error("GEOS: multipolygon failed: " + ctx.last_error());
  for (Geometry& p : parts) p.release();
  return Geometry(ctx, g);
}

// The axis-aligned box [x0, x1] x [y0, y1] as a polygon.
inline Geometry make_box(const Context& ctx, double x0, double y0, double x1, double y1) {
  Polygon box;
  box.outer = {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
  return make_polygon(ctx, box);
}

}  // namespace geos
}  // namespace hexnav
