#pragma once
// Packed slots (DESIGN section 5, issues 18 and 31): an observation's
// triangle slots are mostly padding (HEX at the defaults holds a triangle in
// 7-13 % of its 24 x 64 slots on forest and ruins; the small wall-gap run in
// about 3 %), and a padded slot is masked everywhere downstream. So the
// encoders run their per-slot networks on the occupied rows only.
// Two layouts:
// - pack_tokens (HEX-PMA's fixed pool): the occupied slots of a whole batch
//   as one token list, cell by cell, for the fused segment attention, in a
//   pool of a fixed number of rows, so a CUDA graph captures it.
// - pack_hex_cells (HEX-PMA's exact eager packing, HEX-ATTN) and on_rows
//   (TRANSFORMER): occupied rows scattered back into zeros, counted on the
//   host (eager only; a captured graph uses the pool or the dense path).
#include <torch/types.h>

namespace hexnav::learn {

// Flat indices [n] int64 of the true entries of `valid` (any shape).
inline torch::Tensor true_indices(const torch::Tensor& valid) {
  return valid.reshape({-1}).nonzero().squeeze(1);
}

// `rows` [R, ...] with the rows `index` [n] replaced by `values` [n, ...]
// and every other row zero; differentiable in `values`.
inline torch::Tensor scatter_rows(const torch::Tensor& values, const torch::Tensor& index, int64_t rows) {
  std::vector<int64_t> shape = values.sizes().vec();
  shape[0] = rows;
  return torch::zeros(shape, values.options()).index_copy(0, index, values);
}

// f(x[index]) scattered back into zeros of x.size(0) rows: f applied to the
// rows `index` of x [R, ...] only.
template <class F>
torch::Tensor on_rows(const torch::Tensor& x, const torch::Tensor& index, F&& f) {
  return scatter_rows(f(x.index_select(0, index)), index, x.size(0));
}

// Triangles a pool of `capacity` rows drops from `valid` [N, M, K] (bool):
// those pack_tokens leaves out. 0-d int64.
inline torch::Tensor dropped_slots(const torch::Tensor& valid, int64_t capacity) {
  return (valid.sum() - capacity).clamp_min(0);
}

// The occupied triangle slots of a HEX batch as one token list.
struct PackedTokens {
  torch::Tensor features;  // [capacity, F] the kept slots' features, cell by cell, slot by slot; zero rows after
  torch::Tensor offsets;   // [N*M + 1] int64: cell n*M + m holds rows offsets[n*M + m] .. offsets[n*M + m + 1] - 1
};

// E [N, M, K, F] and valid [N, M, K] (bool) packed into `capacity` rows
// (> 0: a fixed pool; shapes depend on nothing else). Where the batch holds
// more occupied slots than that, the lowest ranks go first: the slots are
// kept in the order (rank k in its cell, observation, cell), so every
// cell's best triangles stay and the last of each cell's top K drop, across
// the whole batch, before any cell loses its first.
inline PackedTokens pack_tokens(const torch::Tensor& E, const torch::Tensor& valid, int64_t capacity) {
  const int64_t N = E.size(0), M = E.size(1), K = E.size(2), F = E.size(3), slots = N * M * K;
  const torch::Tensor by_rank = valid.permute({2, 0, 1}).reshape({-1});                    // [K*N*M], (k, n, m) order
  const torch::Tensor kept_by_rank = by_rank & (by_rank.cumsum(0) <= capacity);
  const torch::Tensor kept = kept_by_rank.view({K, N, M}).permute({1, 2, 0}).reshape({-1});  // [N*M*K], (n, m, k)
  const torch::Tensor row = kept.cumsum(0) - 1;                                              // [N*M*K] int64
  // slot of each row; the slots that are not kept all land on one extra row, cut off
  torch::Tensor slot_of_row = torch::zeros({capacity + 1}, row.options());
  slot_of_row.scatter_(0, torch::where(kept, row, torch::full_like(row, capacity)), torch::arange(slots, row.options()));
  const torch::Tensor count = kept.sum();                                                    // 0-d int64
  const torch::Tensor used = torch::arange(capacity, row.options()) < count;                 // [capacity]
  PackedTokens p;
  p.features = E.reshape({slots, F}).index_select(0, slot_of_row.narrow(0, 0, capacity)) *
               used.unsqueeze(1).to(E.scalar_type());
  const torch::Tensor per_cell = kept.view({N * M, K}).sum(1);                               // [N*M] int64
  p.offsets = torch::cat({torch::zeros({1}, per_cell.options()), per_cell.cumsum(0)});
  return p;
}

// HEX's occupied cells with their triangle tokens, for the per-cell
// networks of HEX-PMA and HEX-ATTN: of E [N, M, K, F] and the masks
// cell_valid [N, M] and tri_valid [N*M, K] (bool), the occupied cells'
// indices [C] into N*M, their slot masks [C, K], and encode (rows [n, F] ->
// [n, D]) of their occupied slots' features, in zeros elsewhere [C, K, D].
struct PackedCells {
  torch::Tensor index, tri_valid, tokens;
};
template <class Encode>
PackedCells pack_hex_cells(const torch::Tensor& E, const torch::Tensor& cell_valid, const torch::Tensor& tri_valid,
                           int64_t D, Encode&& encode) {
  const int64_t K = E.size(2), F = E.size(3);
  PackedCells p;
  p.index = true_indices(cell_valid);
  p.tri_valid = tri_valid.index_select(0, p.index);
  const int64_t C = p.index.size(0);
  const torch::Tensor features = E.reshape({-1, K, F}).index_select(0, p.index);  // [C, K, F]
  p.tokens = on_rows(features.reshape({C * K, F}), true_indices(p.tri_valid), encode).view({C, K, D});
  return p;
}

}  // namespace hexnav::learn
