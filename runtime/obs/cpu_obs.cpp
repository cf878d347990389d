// HEX and TRIS builders. Selection follows the exact keys of obs/features.h
// (hex_keep_before, hex_nearer, tris_keep_before); every written float comes
// from triangle_features, hex_center_feature and nav_features.
#include "obs/cpu_obs.h"

#include <algorithm>
#include <string>

#include "core/grid.h"
#include "obs/builder_util.h"
#include "obs/features.h"

namespace hexnav {

using obs_detail::fill_bytes;
using obs_detail::grow;
using obs_detail::zero_floats;

namespace {

// Insertion sort for the short lists that are the common case (a few
// triangles per cell); partial_sort / sort beyond. Only the first `keep`
// need to be in order.
template <class T, class Less>
void sort_first(T* begin, T* end, std::ptrdiff_t keep, const Less& less) {
  const std::ptrdiff_t n = end - begin;
  if (n <= 16) {
    for (std::ptrdiff_t i = 1; i < n; ++i) {
      const T v = begin[i];
      std::ptrdiff_t j = i;
      for (; j > 0 && less(v, begin[j - 1]); --j) begin[j] = begin[j - 1];
      begin[j] = v;
    }
  } else if (keep < n) {
    std::partial_sort(begin, begin + keep, end, less);
  } else {
    std::sort(begin, end, less);
  }
}

// The hot loop of HEX: ego transform of the candidate centroids and their
// hex cell, as box index (r+R)(2R+1) + (q+R), or -1 outside the ring.
HEXNAV_SIMD_CLONES
void bin_candidates(EgoFrame frame, float s, int32_t R, int32_t n, const float* __restrict world_x,
                    const float* __restrict world_y, float* __restrict ego_x, float* __restrict ego_y,
                    int32_t* __restrict box) {
  const int32_t side = 2 * R + 1;
  for (int32_t k = 0; k < n; ++k) {
    const Vec2 e = to_ego(frame, Vec2{world_x[k], world_y[k]});
    ego_x[k] = e.x;
    ego_y[k] = e.y;
    const Axial h = hex_cell_of(e, s);
    box[k] = hex_distance(h) <= R ? (h.r + R) * side + (h.q + R) : -1;
  }
}

// The hot loop of TRIS.
HEXNAV_SIMD_CLONES
void centroid_distances(const Vec2* __restrict centroid, int32_t n, Vec2 agent, TrisEntry* __restrict out) {
  for (int32_t k = 0; k < n; ++k) out[k] = TrisEntry{tris_distance2(centroid[k], agent), k};
}

void check_hex_config(const HexConfig& c) {
  const auto fail = [](const std::string& what) { throw Error("build_hex_observation: HexConfig " + what); };
  if (!(c.s > 0.0f)) fail("s = " + std::to_string(c.s) + " must be > 0");
  if (c.R < 0) fail("R = " + std::to_string(c.R) + " must be >= 0");
  if (c.M < 1) fail("M = " + std::to_string(c.M) + " must be >= 1");
  if (c.K_cell < 1) fail("K_cell = " + std::to_string(c.K_cell) + " must be >= 1");
}

// The cells of the ring, nearest first (hex_nearer), and the box layout.
void build_layout(HexScratch& h, int32_t R) {
  const int32_t count = hex_cell_count(R), side = 2 * R + 1;
  std::vector<Axial> cells(static_cast<std::size_t>(count));
  for (int32_t i = 0; i < count; ++i) cells[i] = hex_cell_at(i, R);
  std::sort(cells.begin(), cells.end(), [](Axial a, Axial b) { return hex_nearer(a, b); });
  h.box_of_rank.resize(cells.size());
  for (std::size_t i = 0; i < cells.size(); ++i) h.box_of_rank[i] = (cells[i].r + R) * side + (cells[i].q + R);
  h.cell_of_box.assign(std::size_t(side) * side, Axial{});
  for (int32_t r = -R; r <= R; ++r) {
    for (int32_t q = -R; q <= R; ++q) h.cell_of_box[std::size_t(r + R) * side + (q + R)] = Axial{q, r};
  }
  h.box_start.assign(std::size_t(side) * side + 1, 0);
  h.layout_R = R;
}

// Candidates: triangles whose world centroid lies in the box of half-width
// rad around the agent. The ring reaches sqrt(3) s R + s from the agent;
// one more s covers every rounding. The cells of one grid row are
// consecutive, so each row is one contiguous run of the centroid list.
int32_t gather_candidates(const MapView& m, Vec2 pos, float s, int32_t R, HexScratch& h) {
  const std::size_t T = std::size_t(m.num_triangles);
  grow(h.id, T);
  grow(h.world_x, T);
  grow(h.world_y, T);
  grow(h.ego_x, T);
  grow(h.ego_y, T);
  grow(h.box, T);
  const float rad = s * (kSqrt3 * float(R) + 2.0f);
  const int32_t n = m.grid_cells;
  const bool have_grid = n >= 1 && m.centroid_cell_start != nullptr;
  const CellRange cr = have_grid ? grid_cells_of_box(pos.x - rad, pos.y - rad, pos.x + rad, pos.y + rad, n)
                                 : CellRange{0, n - 1, 0, n - 1};
  if (!have_grid || (cr.i0 == 0 && cr.j0 == 0 && cr.i1 == n - 1 && cr.j1 == n - 1)) {
    for (int32_t i = 0; i < m.num_triangles; ++i) {
      h.id[i] = i;
      h.world_x[i] = m.centroid[i].x;
      h.world_y[i] = m.centroid[i].y;
    }
    return m.num_triangles;
  }
  int32_t count = 0;
  for (int32_t i = cr.i0; i <= cr.i1; ++i) {
    const int32_t first = m.centroid_cell_start[i * n + cr.j0], last = m.centroid_cell_start[i * n + cr.j1 + 1];
    for (int32_t k = first; k < last; ++k) {
      const int32_t t = m.centroid_cell_triangles[k];
      h.id[count] = t;
      h.world_x[count] = m.centroid[t].x;
      h.world_y[count] = m.centroid[t].y;
      ++count;
    }
  }
  return count;
}

// Counting sort of the candidates inside the ring into their cells.
void bucket_candidates(const MapView& m, int32_t count, HexScratch& h) {
  const std::size_t boxes = h.cell_of_box.size();
  int32_t* start = h.box_start.data();
  std::fill(start, start + boxes + 1, 0);
  for (int32_t k = 0; k < count; ++k) {
    if (h.box[k] >= 0) ++start[h.box[k] + 1];
  }
  for (std::size_t b = 0; b < boxes; ++b) start[b + 1] += start[b];
  grow(h.box_items, std::size_t(count));
  // start[b] serves as the cursor of box b, ending at the old start[b + 1]; shift back after
  for (int32_t k = 0; k < count; ++k) {
    if (h.box[k] >= 0) {
      const int32_t t = h.id[k];
      h.box_items[start[h.box[k]]++] = HexCellEntry{m.area[t], t, k};
    }
  }
  for (std::size_t b = boxes; b > 0; --b) start[b] = start[b - 1];
  start[0] = 0;
}

}  // namespace

void build_hex_observation(const MapView& m, Vec2 pos, Vec2 goal, const HexConfig& c, HexScratch& h, float* E,
                           uint8_t* tri_mask, float* centers, uint8_t* cell_mask, float* nav) {
  check_hex_config(c);
  float L = 0;
  const EgoFrame frame = obs_detail::ego_frame_or_throw(pos, goal, "build_hex_observation", &L);
  const float s = c.s;
  const int32_t R = c.R, M = c.M, K = c.K_cell;
  if (h.layout_R != R) build_layout(h, R);

  const int32_t count = gather_candidates(m, pos, s, R, h);
  bin_candidates(frame, s, R, count, h.world_x.data(), h.world_y.data(), h.ego_x.data(), h.ego_y.data(),
                 h.box.data());
  bucket_candidates(m, count, h);

  // Occupied cells, nearest first, at most M; per cell its K largest
  // triangles, gathered for one feature pass.
  const auto keep_before = [](const HexCellEntry& a, const HexCellEntry& b) {
    return hex_keep_before(a.area, a.id, b.area, b.id);
  };
  const int32_t* start = h.box_start.data();
  grow(h.row_box, std::size_t(M));
  grow(h.row_first, std::size_t(M));
  grow(h.row_kept, std::size_t(M));
  obs_detail::reserve_batch(h.features, std::size_t(count));
  int32_t rows = 0, batch = 0;
  for (std::size_t rank = 0; rank < h.box_of_rank.size() && rows < M; ++rank) {
    const int32_t b = h.box_of_rank[rank];
    const int32_t first = start[b], in_cell = start[b + 1] - first;
    if (in_cell == 0) continue;
    const int32_t kept = in_cell < K ? in_cell : K;
    HexCellEntry* items = h.box_items.data() + first;
    sort_first(items, items + in_cell, kept, keep_before);
    const Vec2 origin = hex_center(h.cell_of_box[b], s);
    for (int32_t j = 0; j < kept; ++j) {
      const HexCellEntry& e = items[j];
      obs_detail::set_batch_entry(h.features, std::size_t(batch + j), m.triangles[e.id], e.area,
                                  Vec2{h.ego_x[e.slot], h.ego_y[e.slot]}, origin);
    }
    h.row_box[rows] = b;
    h.row_first[rows] = batch;
    h.row_kept[rows] = kept;
    batch += kept;
    ++rows;
  }
  h.rows = rows;
  grow(h.features.rows, std::size_t(batch) * kTriangleFeatures);
  obs_detail::feature_rows(frame, s, h.features, batch, h.features.rows.data());

  // Every element of the outputs, padding as zeros.
  const std::size_t row_floats = std::size_t(K) * kTriangleFeatures;
  for (int32_t row = 0; row < rows; ++row) {
    const int32_t kept = h.row_kept[row];
    float* e_row = E + std::size_t(row) * row_floats;
    std::memcpy(e_row, h.features.rows.data() + std::size_t(h.row_first[row]) * kTriangleFeatures,
                std::size_t(kept) * kTriangleFeatures * sizeof(float));
    zero_floats(e_row + std::size_t(kept) * kTriangleFeatures, std::size_t(K - kept) * kTriangleFeatures);
    uint8_t* m_row = tri_mask + std::size_t(row) * K;
    fill_bytes(m_row, 1, std::size_t(kept));
    fill_bytes(m_row + kept, 0, std::size_t(K - kept));
    const Vec2 cf = hex_center_feature(h.cell_of_box[h.row_box[row]], s);
    centers[2 * row] = cf.x;
    centers[2 * row + 1] = cf.y;
    cell_mask[row] = 1;
  }
  const std::size_t empty = std::size_t(M - rows);
  zero_floats(E + std::size_t(rows) * row_floats, empty * row_floats);
  fill_bytes(tri_mask + std::size_t(rows) * K, 0, empty * std::size_t(K));
  zero_floats(centers + 2 * std::size_t(rows), 2 * empty);
  fill_bytes(cell_mask + rows, 0, empty);

  nav_features(frame, goal, L, s, nav);
}

void build_tris_observation(const MapView& m, Vec2 pos, Vec2 goal, const TrisConfig& c, TrisScratch& scratch,
                            float* T, uint8_t* mask, float* nav) {
  if (c.n_max < 1) {
    throw Error("build_tris_observation: TrisConfig n_max = " + std::to_string(c.n_max) + " must be >= 1");
  }
  if (!(c.s > 0.0f)) throw Error("build_tris_observation: TrisConfig s = " + std::to_string(c.s) + " must be > 0");
  float L = 0;
  const EgoFrame frame = obs_detail::ego_frame_or_throw(pos, goal, "build_tris_observation", &L);
  const int32_t count = m.num_triangles, N = c.n_max;
  grow(scratch.order, std::size_t(count));
  TrisEntry* order = scratch.order.data();
  centroid_distances(m.centroid, count, pos, order);

  const auto nearer = [](const TrisEntry& a, const TrisEntry& b) {
    return tris_keep_before(a.distance2, a.id, b.distance2, b.id);
  };
  const int32_t kept = count < N ? count : N;
  if (count > N) std::nth_element(order, order + N, order + count, nearer);
  std::sort(order, order + kept, nearer);

  FeatureBatch& batch = scratch.features;
  obs_detail::reserve_batch(batch, std::size_t(kept));
  for (int32_t j = 0; j < kept; ++j) {
    const int32_t t = order[j].id;
    obs_detail::set_batch_entry(batch, std::size_t(j), m.triangles[t], m.area[t], to_ego(frame, m.centroid[t]),
                                Vec2{0.0f, 0.0f});
  }
  obs_detail::feature_rows(frame, c.s, batch, kept, T);
  zero_floats(T + std::size_t(kept) * kTriangleFeatures, std::size_t(N - kept) * kTriangleFeatures);
  fill_bytes(mask, 1, std::size_t(kept));
  fill_bytes(mask + kept, 0, std::size_t(N - kept));
  nav_features(frame, goal, L, c.s, nav);
}

void hex_kept_triangle_ids(const HexScratch& h, const HexConfig& c, int32_t* triangle, Axial* cell) {
  const int32_t M = c.M, K = c.K_cell;
  std::fill(triangle, triangle + std::size_t(M) * K, -1);
  std::fill(cell, cell + M, Axial{});
  for (int32_t row = 0; row < h.rows && row < M; ++row) {
    const int32_t b = h.row_box[row];
    cell[row] = h.cell_of_box[b];
    const HexCellEntry* items = h.box_items.data() + h.box_start[b];
    for (int32_t j = 0; j < h.row_kept[row] && j < K; ++j) triangle[std::size_t(row) * K + j] = items[j].id;
  }
}

void tris_kept_triangle_ids(const TrisScratch& scratch, const TrisConfig& c, int32_t num_triangles,
                            int32_t* triangle) {
  const int32_t kept = num_triangles < c.n_max ? num_triangles : c.n_max;
  for (int32_t j = 0; j < c.n_max; ++j) triangle[j] = j < kept ? scratch.order[std::size_t(j)].id : -1;
}

void build_observation(const ObsSettings& s, const ObservationOutputs& out, int64_t row, const MapView& m,
                       const RasterStatics* raster, Vec2 pos, Vec2 goal, ObsScratch& scratch, KeptTriangles* kept) {
  visit_observation(
      s, out,
      Overloaded{[&](const HexOutputs& all, const HexConfig& c) {
                   const HexOutputs o = outputs_row(all, c, row);
                   build_hex_observation(m, pos, goal, c, scratch.hex, o.E, o.tri_mask, o.centers, o.cell_mask, o.nav);
                   if (kept) {
                     kept->triangle.resize(std::size_t(c.M) * std::size_t(c.K_cell));
                     kept->cell.resize(std::size_t(c.M));
                     hex_kept_triangle_ids(scratch.hex, c, kept->triangle.data(), kept->cell.data());
                   }
                 },
                 [&](const TrisOutputs& all, const TrisConfig& c) {
                   const TrisOutputs o = outputs_row(all, c, row);
                   build_tris_observation(m, pos, goal, c, scratch.tris, o.T, o.mask, o.nav);
                   if (kept) {
                     kept->triangle.resize(std::size_t(c.n_max));
                     kept->cell.clear();
                     tris_kept_triangle_ids(scratch.tris, c, m.num_triangles, kept->triangle.data());
                   }
                 },
                 [&](const RasterOutputs& all, const RasterConfig& c) {
                   if (!raster) throw Error("build_observation: RASTER needs the map's static grids (raster is null)");
                   const RasterOutputs o = outputs_row(all, c, row);
                   build_raster_observation(m, *raster, pos, goal, c, s.task, o.global, o.local, o.nav);
                   if (kept) {
                     kept->triangle.clear();
                     kept->cell.clear();
                   }
                 }});
}

}  // namespace hexnav
