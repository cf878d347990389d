#include "cpu/embree_collider.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <utility>

#include "core/error.h"
#include "core/predicates.h"
#include "geom/process.h"
#include "maps/prepared.h"

namespace hexnav {
namespace {

// Embree reports errors through a callback on the thread that made the
// failing call; keep its message for the check that follows the call.
thread_local std::string t_embree_message;

void on_embree_error(void*, RTCError, const char* message) {
  t_embree_message = message ? message : "";
}

const char* embree_error_name(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE: return "RTC_ERROR_NONE";
    case RTC_ERROR_UNKNOWN: return "RTC_ERROR_UNKNOWN";
    case RTC_ERROR_INVALID_ARGUMENT: return "RTC_ERROR_INVALID_ARGUMENT";
    case RTC_ERROR_INVALID_OPERATION: return "RTC_ERROR_INVALID_OPERATION";
    case RTC_ERROR_OUT_OF_MEMORY: return "RTC_ERROR_OUT_OF_MEMORY";
    case RTC_ERROR_UNSUPPORTED_CPU: return "RTC_ERROR_UNSUPPORTED_CPU";
    case RTC_ERROR_CANCELLED: return "RTC_ERROR_CANCELLED";
  }
  return "unknown RTCError";
}

// Throws when the calling thread's last Embree call on `device` failed
// (rtcGetDeviceError keeps one code per thread and clears it on reading).
void check_embree(RTCDevice device, const std::string& where, const char* call) {
  const RTCError code = rtcGetDeviceError(device);
  if (code == RTC_ERROR_NONE) return;
  std::string message = std::move(t_embree_message);
  t_embree_message.clear();
  throw Error(where + ": Embree " + call + " failed: " + embree_error_name(code) +
              (message.empty() ? std::string() : ": " + message));
}

// The process-wide device. Each collider holds a reference, so the device
// outlives every scene even when static destructors run in any order.
class Device {
 public:
  Device() {
    m_device = rtcNewDevice(nullptr);
    if (!m_device) {
      check_embree(nullptr, "EmbreeCollider", "rtcNewDevice");
      throw Error("EmbreeCollider: Embree rtcNewDevice returned no device");
    }
    rtcSetDeviceErrorFunction(m_device, &on_embree_error, nullptr);
    check_embree(m_device, "EmbreeCollider", "rtcSetDeviceErrorFunction");
  }
  ~Device() { rtcReleaseDevice(m_device); }
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;
  RTCDevice get() const { return m_device; }

 private:
  RTCDevice m_device = nullptr;
};

std::shared_ptr<Device> shared_device() {
  // A function-local static is initialised once even under concurrent first
  // calls; if the constructor throws, the next call tries again.
  static const std::shared_ptr<Device> device = std::make_shared<Device>();
  return device;
}

// Bounds are padded by this much (times max(1, |coordinate|)) on every side.
// Embree's float slab tests may round a box that the segment only grazes
// either way, and the ray's direction q - p is rounded; both errors are a few
// float ulps (~1e-7 of the coordinates), far below the pad, so every triangle
// the closed segment meets is a candidate. The pad only adds candidates,
// which the predicate rejects.
constexpr float kBoundsPad = 1e-5f;

std::string format_number(double v) {
  std::ostringstream s;
  s.precision(9);
  s << v;
  return s.str();
}

void validate_triangles(const std::vector<Triangle>& triangles, const std::string& where) {
  if (triangles.size() > std::size_t(std::numeric_limits<int32_t>::max())) {
    throw Error(where + ": " + std::to_string(triangles.size()) +
                " obstacle triangles exceed the int32 triangle ids of a map");
  }
  const std::string limit =
      "[-" + format_number(kCoordinateLimit) + ", " + format_number(kCoordinateLimit) + "]";
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    const Vec2 vertices[3] = {triangles[t].a, triangles[t].b, triangles[t].c};
    for (int k = 0; k < 3; ++k) {
      const float coordinates[2] = {vertices[k].x, vertices[k].y};
      for (int axis = 0; axis < 2; ++axis) {
        const float v = coordinates[axis];
        std::string rule;
        if (!std::isfinite(v)) {
          rule = "is not finite";
        } else if (std::fabs(double(v)) > kCoordinateLimit) {
          rule = "is beyond the coordinate limit " + limit;
        }
        if (!rule.empty()) {
          throw Error(where + ": obstacle triangle " + std::to_string(t) + ", vertex " + "abc"[k] + ": " +
                      "xy"[axis] + " = " + format_number(v) + " " + rule);
        }
      }
    }
  }
}

// The query as the occlusion callback sees it. Embree passes the context
// pointer given to rtcOccluded1 unchanged to every callback, so the exact
// float32 endpoints travel with it (the ray's direction is rounded).
struct SegmentQuery {
  RTCIntersectContext context;  // first member
  Vec2 p, q;
};

}  // namespace

struct EmbreeCollider::Impl {
  std::shared_ptr<Device> device;
  RTCScene scene = nullptr;
  std::vector<Triangle> triangles;
  std::vector<RTCBounds> bounds;  // [T] padded boxes, z in [-1, 1]

  ~Impl() {
    if (scene) rtcReleaseScene(scene);
  }

  static void bounds_of(const RTCBoundsFunctionArguments* args) {
    const Impl* self = static_cast<const Impl*>(args->geometryUserPtr);
    *args->bounds_o = self->bounds[args->primID];
  }

  // rtcOccluded1 only (N = 1): the candidate blocks the ray iff the shared
  // predicate says the closed segment meets the closed triangle; a hit ends
  // the traversal (tfar = -inf is Embree's "occluded").
  static void occluded(const RTCOccludedFunctionNArguments* args) {
    if (!args->valid[0]) return;
    const Impl* self = static_cast<const Impl*>(args->geometryUserPtr);
    const SegmentQuery* query = reinterpret_cast<const SegmentQuery*>(args->context);
    const Triangle& t = self->triangles[args->primID];
    if (segment_meets_triangle(query->p, query->q, t.a, t.b, t.c)) {
      RTCRayN_tfar(args->ray, args->N, 0) = -std::numeric_limits<float>::infinity();
    }
  }

  // One occlusion ray from p to q (t in [0, 1]). Chosen over rtcPointQuery
  // (a sphere around the midpoint, radius |q - p|/2 plus the pad): the ray
  // visits only the boxes along the segment, the sphere every box near it,
  // which costs more on dense maps (perf/RESULTS.md, "Moved from code
  // comments").
  bool obstacle_meets(Vec2 p, Vec2 q) const {
    SegmentQuery query;
    rtcInitIntersectContext(&query.context);
    query.p = p;
    query.q = q;
    RTCRay ray;
    ray.org_x = p.x;
    ray.org_y = p.y;
    ray.org_z = 0.0f;
    ray.tnear = 0.0f;
    if (p != q) {
      ray.dir_x = q.x - p.x;
      ray.dir_y = q.y - p.y;
      ray.tfar = 1.0f;
    } else {
      // A zero direction is ill-defined for Embree's slab test. Any short
      // ray from p enters, at t = 0, every padded box that contains p, and
      // the predicate still tests the point segment [p, p] (the ray only
      // finds candidates), so zero-length steps take the same fast path.
      ray.dir_x = 1.0f;
      ray.dir_y = 0.0f;
      ray.tfar = kBoundsPad;
    }
    ray.dir_z = 0.0f;
    ray.time = 0.0f;
    ray.mask = 0xffffffffu;
    ray.id = 0;
    ray.flags = 0;
    // No error check per query: a query on a committed scene with a valid
    // ray sets no error, and the hot path stays free of rtcGetDeviceError.
    rtcOccluded1(scene, &query.context, &ray);
    return ray.tfar < 0.0f;
  }
};

EmbreeCollider::EmbreeCollider(const std::vector<Triangle>& obstacle_triangles, const std::string& where)
    : m_impl(std::make_unique<Impl>()) {
  validate_triangles(obstacle_triangles, where);
  Impl& impl = *m_impl;
  impl.device = shared_device();
  impl.triangles = obstacle_triangles;
  impl.bounds.resize(impl.triangles.size());
  for (std::size_t t = 0; t < impl.triangles.size(); ++t) {
    const Triangle& tri = impl.triangles[t];
    const float x0 = std::min({tri.a.x, tri.b.x, tri.c.x}), x1 = std::max({tri.a.x, tri.b.x, tri.c.x});
    const float y0 = std::min({tri.a.y, tri.b.y, tri.c.y}), y1 = std::max({tri.a.y, tri.b.y, tri.c.y});
    const float scale = std::max({1.0f, std::fabs(x0), std::fabs(x1), std::fabs(y0), std::fabs(y1)});
    const float pad = kBoundsPad * scale;
    RTCBounds& b = impl.bounds[t];
    b.lower_x = x0 - pad;
    b.lower_y = y0 - pad;
    b.lower_z = -1.0f;
    b.align0 = 0.0f;
    b.upper_x = x1 + pad;
    b.upper_y = y1 + pad;
    b.upper_z = 1.0f;
    b.align1 = 0.0f;
  }

  const RTCDevice device = impl.device->get();
  rtcGetDeviceError(device);  // forget a stale error of this thread, so the checks below report ours
  impl.scene = rtcNewScene(device);
  check_embree(device, where, "rtcNewScene");
  if (!impl.scene) throw Error(where + ": Embree rtcNewScene returned no scene");
  // Static scene, built once per map and queried for its whole life.
  rtcSetSceneBuildQuality(impl.scene, RTC_BUILD_QUALITY_HIGH);
  check_embree(device, where, "rtcSetSceneBuildQuality");
  if (!impl.triangles.empty()) {
    RTCGeometry geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_USER);
    check_embree(device, where, "rtcNewGeometry(RTC_GEOMETRY_TYPE_USER)");
    if (!geometry) throw Error(where + ": Embree rtcNewGeometry returned no geometry");
    // The scene keeps its own reference once attached; this one is released
    // on every path.
    struct Release {
      RTCGeometry g;
      ~Release() { rtcReleaseGeometry(g); }
    } release{geometry};
    rtcSetGeometryUserPrimitiveCount(geometry, static_cast<unsigned>(impl.triangles.size()));
    check_embree(device, where, "rtcSetGeometryUserPrimitiveCount");
    rtcSetGeometryUserData(geometry, &impl);
    check_embree(device, where, "rtcSetGeometryUserData");
    rtcSetGeometryBoundsFunction(geometry, &Impl::bounds_of, nullptr);
    check_embree(device, where, "rtcSetGeometryBoundsFunction");
    rtcSetGeometryOccludedFunction(geometry, &Impl::occluded);
    check_embree(device, where, "rtcSetGeometryOccludedFunction");
    rtcCommitGeometry(geometry);
    check_embree(device, where, "rtcCommitGeometry");
    rtcAttachGeometry(impl.scene, geometry);
    check_embree(device, where, "rtcAttachGeometry");
  }
  rtcCommitScene(impl.scene);
  check_embree(device, where, "rtcCommitScene");
}

EmbreeCollider::EmbreeCollider(const PreparedMap& map, const std::string& where)
    : EmbreeCollider(map.triangles, where) {}

EmbreeCollider::~EmbreeCollider() = default;
EmbreeCollider::EmbreeCollider(EmbreeCollider&&) noexcept = default;
EmbreeCollider& EmbreeCollider::operator=(EmbreeCollider&&) noexcept = default;

bool EmbreeCollider::blocked(Vec2 p, Vec2 q) const {
  if (!segment_inside_domain(p, q)) return true;
  if (m_impl->triangles.empty()) return false;
  return m_impl->obstacle_meets(p, q);
}

void EmbreeCollider::blocked_batch(const Vec2* p, const Vec2* q, uint8_t* out, int64_t n) const {
  for (int64_t i = 0; i < n; ++i) out[i] = blocked(p[i], q[i]) ? 1 : 0;
}

int64_t EmbreeCollider::num_triangles() const { return int64_t(m_impl->triangles.size()); }

}  // namespace hexnav
