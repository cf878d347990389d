#pragma once
// The observation buffers of each kind, described once: names, element
// types and the shape of one row. The batch environment's buffers, the
// outputs of observe_states, the CUDA kernels' arguments, the CLI and the
// bindings all follow from these descriptions. Plain C++.
#include <cstdint>
#include <vector>

#include "core/buffers.h"
#include "core/task.h"
#include "obs/features.h"
#include "obs/obs_config.h"

namespace hexnav {

// Everything that decides an observation's layout and values.
struct ObsSettings {
  ObsKind kind = ObsKind::hex;
  HexConfig hex;
  TrisConfig tris;
  RasterConfig raster;
  TaskConfig task;  // RASTER: the agent and goal markers' radius (epsilon)
};

// Output pointers of one kind's buffers, rows of environments; host or
// device pointers (the CUDA kernels take these structs by value).
struct HexOutputs {
  float* E = nullptr;            // [rows, M, K_cell, 12] triangle features, cell-centre relative, / s
  uint8_t* tri_mask = nullptr;   // [rows, M, K_cell] 1 where E holds a triangle
  float* centers = nullptr;      // [rows, M, 2] ego-frame cell centres / s
  uint8_t* cell_mask = nullptr;  // [rows, M] 1 where the cell row is occupied
  float* nav = nullptr;          // [rows, 7] nav_features
};
struct TrisOutputs {
  float* T = nullptr;        // [rows, n_max, 12] triangle features, agent relative, / s
  uint8_t* mask = nullptr;   // [rows, n_max] 1 where T holds a triangle
  float* nav = nullptr;      // [rows, 7] nav_features
};
struct RasterOutputs {
  float* global = nullptr;  // [rows, 4, G, G] occupancy, sdf, agent, goal
  float* local = nullptr;   // [rows, 4, P, P] the same channels over the ego crop
  float* nav = nullptr;     // [rows, 7] nav_features
};

// The descriptions (core/buffers.h): buffer order, names and row shapes.
template <class F>
void describe_buffers(HexOutputs& o, const HexConfig& c, F&& f) {
  f("obs/E", o.E, {c.M, c.K_cell, kTriangleFeatures});
  f("obs/tri_mask", o.tri_mask, {c.M, c.K_cell});
  f("obs/centers", o.centers, {c.M, 2});
  f("obs/cell_mask", o.cell_mask, {c.M});
  f("obs/nav", o.nav, {kNavFeatures});
}
template <class F>
void describe_buffers(TrisOutputs& o, const TrisConfig& c, F&& f) {
  f("obs/T", o.T, {c.n_max, kTriangleFeatures});
  f("obs/mask", o.mask, {c.n_max});
  f("obs/nav", o.nav, {kNavFeatures});
}
template <class F>
void describe_buffers(RasterOutputs& o, const RasterConfig& c, F&& f) {
  f("obs/global", o.global, {4, c.G, c.G});
  f("obs/local", o.local, {4, c.P, c.P});
  f("obs/nav", o.nav, {kNavFeatures});
}

// The observation buffers of `s` for `rows` observations (no data), e.g.
// for hex: obs/E [rows,M,K_cell,12], obs/tri_mask [rows,M,K_cell] u8,
// obs/centers [rows,M,2], obs/cell_mask [rows,M] u8, obs/nav [rows,7].
// None for ObsKind::none.
std::vector<BufferView> observation_layout(const ObsSettings& s, int64_t rows);

// The outputs of the settings' kind (the other kinds' pointers stay null).
struct ObservationOutputs {
  HexOutputs hex;
  TrisOutputs tris;
  RasterOutputs raster;
};

// The outputs of `s`'s kind in `buffers` (found by name, as
// observation_layout names them); throws hexnav::Error naming a buffer that
// is missing or of another dtype.
ObservationOutputs bind_observation_outputs(const ObsSettings& s, const std::vector<BufferView>& buffers);

// The one switch over observation kinds: calls visit(outputs, config) with
// the outputs and settings of s.kind (HexOutputs and HexConfig, TrisOutputs
// and TrisConfig, or RasterOutputs and RasterConfig); nothing for none.
template <class Visit>
void visit_observation(const ObsSettings& s, const ObservationOutputs& out, Visit&& visit) {
  switch (s.kind) {
    case ObsKind::none:
      return;
    case ObsKind::hex:
      visit(out.hex, s.hex);
      return;
    case ObsKind::tris:
      visit(out.tris, s.tris);
      return;
    case ObsKind::raster:
      visit(out.raster, s.raster);
      return;
  }
}

// Row e of outputs of one kind (rows_at of its description).
inline HexOutputs outputs_row(const HexOutputs& o, const HexConfig& c, int64_t e) { return rows_at(o, e, c); }
inline TrisOutputs outputs_row(const TrisOutputs& o, const TrisConfig& c, int64_t e) { return rows_at(o, e, c); }
inline RasterOutputs outputs_row(const RasterOutputs& o, const RasterConfig& c, int64_t e) {
  return rows_at(o, e, c);
}

// A visitor made of one lambda per kind: visit_observation(s, out,
// Overloaded{[&](const HexOutputs& o, const HexConfig& c) {...}, ...}).
template <class... F>
struct Overloaded : F... {
  using F::operator()...;
};
template <class... F>
Overloaded(F...) -> Overloaded<F...>;

}  // namespace hexnav
