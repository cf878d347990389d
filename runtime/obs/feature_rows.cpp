// The vectorised loop over triangle_features shared by HEX and TRIS.
#include "obs/builder_util.h"
#include "obs/features.h"

namespace hexnav {
namespace obs_detail {

namespace {

// flatten: triangle_features is inlined (GCC's -O2 limits would keep it a
// call), so the loop vectorises across triangles; needs -fno-math-errno for
// sqrtf (set on hexnav_obs).
HEXNAV_SIMD_CLONES __attribute__((flatten))
void feature_rows_kernel(EgoFrame frame, float s, int32_t n, const float* __restrict ax, const float* __restrict ay,
                         const float* __restrict bx, const float* __restrict by, const float* __restrict cx,
                         const float* __restrict cy, const float* __restrict area, const float* __restrict ego_x,
                         const float* __restrict ego_y, const float* __restrict origin_x,
                         const float* __restrict origin_y, float* __restrict out) {
  for (int32_t k = 0; k < n; ++k) {
    const Triangle t{{ax[k], ay[k]}, {bx[k], by[k]}, {cx[k], cy[k]}};
    triangle_features(frame, t, area[k], Vec2{ego_x[k], ego_y[k]}, Vec2{origin_x[k], origin_y[k]}, s,
                      out + std::size_t(k) * kTriangleFeatures);
  }
}

}  // namespace

void feature_rows(const EgoFrame& frame, float s, const FeatureBatch& b, int32_t n, float* out) {
  feature_rows_kernel(frame, s, n, b.ax.data(), b.ay.data(), b.bx.data(), b.by.data(), b.cx.data(), b.cy.data(),
                      b.area.data(), b.ego_x.data(), b.ego_y.data(), b.origin_x.data(), b.origin_y.data(), out);
}

}  // namespace obs_detail
}  // namespace hexnav
