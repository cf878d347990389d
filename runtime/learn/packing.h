#pragma once
// Packed slots (DESIGN section 5, issue 18): an observation's triangle slots
// are mostly padding (HEX at the defaults holds a triangle in 7-13 % of its
// 24 x 64 slots on forest and ruins; the small wall-gap run in about 3 %),
// and a padded slot is masked everywhere downstream. So the encoders run
// their per-slot networks on the occupied rows only and scatter the results
// back into zeros: the masked attention that follows sees the same valid
// tokens, and masked tokens, whatever their values, change nothing.
// Eager only: the number of occupied rows is read on the host, so a
// captured CUDA graph uses the dense path (ModelConfig::pack_slots).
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
