#!/usr/bin/env python3
"""A PyTorch twin of hexnav's HEX-PMA SAC learner (issue 31, "A peer in the same call").

The networks and one SAC update written again in plain PyTorch, exactly as
runtime/learn/ computes them (mlp.cpp, attention.cpp, hex_pma_encoder.cpp,
sac.cpp, device_adam.cpp, model_config.cpp), with the C++ registration names,
so that a state dict maps one to one (actor.encoder.cell_pma.seeds, ...):

  timing (default)   python3 perf/torch_twin.py --device cuda --batches 64,256,1024,4096 \\
                         --variants dense-eager,dense-compile,packed-eager,packed-compile [--bf16] [--json FILE]
                     the median ms of one full update per (variant, batch), with peak GPU memory
  check              python3 perf/torch_twin.py --check FILE [--device cpu]
                     two updates on the weights, batch and noise of a reference archive that
                     hexnav_bench_learn --write-reference wrote, each loss beside hexnav's; exit 1
                     past 1e-4 relative (1e-6 absolute near zero)
  self-test          python3 perf/torch_twin.py --write-selftest FILE [--size small] [--tokens-per-observation T]
                     an archive of the same layout written by the twin itself (then --check it)

Variants: `dense` runs every triangle slot through the triangle MLP and the
masked attention per cell over its K_cell slots (hexnav's dense path);
`packed` keeps static shapes: the occupied slots packed into T_cap = batch *
tokens_per_observation rows and a per-cell segment softmax (pack_triangle_slots,
segment_attention). `eager` runs them as written, `compile` through
torch.compile(mode="reduce-overhead") (torch >= 2 and CUDA only); --bf16 runs
the network forward passes under torch.autocast(bfloat16), weights, optimiser
and losses staying float32.

Runs with torch 2.x and with torch 1.13 (Debian's python3-torch), where the
compile variants are skipped with the reason printed.
"""

import argparse
import copy
import dataclasses
import gc
import importlib
import json
import math
import os
import statistics
import subprocess
import sys
import time
import warnings
from typing import NamedTuple

import torch
import torch.nn as nn
import torch.nn.functional as F

warnings.filterwarnings("ignore", message="scatter_reduce\\(\\) is in beta")  # torch 1.13's note on amax

# ---------------------------------------------------------------- sizes (model_config.cpp)


@dataclasses.dataclass
class ModelConfig:
    """The HEX-PMA and SAC-head fields of hexnav's ModelConfig (defaults: the paper size, Table 5)."""

    M: int = 24  # HEX: cells kept per observation
    K_cell: int = 64  # HEX: triangles kept per cell
    triangle_features: int = 12  # features per triangle
    nav_features: int = 7  # navigation vector length
    action_dim: int = 2  # ego-frame action in [-1, 1]^2
    h_width: int = 256  # width of the encoder output h
    d_model: int = 64  # token width of every attention block
    hex_tri_mlp_width: int = 256  # triangle encoder MLP width; then Linear(width -> d_model)
    hex_tri_mlp_layers: int = 4
    hex_center_mlp_layers: int = 2  # cell-centre encoding: MLP at d_model on (x, y)
    hex_cell_heads: int = 16  # heads of the per-cell PMA
    hex_grid_heads: int = 4  # heads of the grid PMA
    hex_pma_tri_seeds: int = 16  # S_tri, seeds of the per-cell PMA
    hex_pma_grid_seeds: int = 8  # S_grid, seeds of the grid PMA
    hex_nav_mlp_width: int = 256  # navigation encoder MLP width; then Linear(width -> d_model)
    hex_nav_mlp_layers: int = 4
    hex_cross_heads: int = 8  # heads of the nav-query cross-attention
    hex_mix_layers: int = 4  # output mixing: MLP at h_width
    policy_width: int = 256
    policy_layers: int = 2
    critic_action_width: int = 256
    critic_action_layers: int = 2
    critic_mix_width: int = 256
    critic_mix_layers: int = 2


def model_config(size):
    """hexnav's model_config(ModelSize): "paper" is Table 5; "small" divides widths and head
    counts by 4 (at least 16 and 1), sets every MLP to 2 layers, M = 8, K_cell = 16."""
    if size == "paper":
        return ModelConfig()
    if size != "small":
        raise ValueError(f"model size '{size}' is not one of paper, small")
    c = ModelConfig()

    def width(w):
        return max(16, w // 4)

    def heads(h):
        return max(1, h // 4)

    c.M, c.K_cell = 8, 16
    for name in ("h_width", "d_model", "hex_tri_mlp_width", "hex_nav_mlp_width", "policy_width",
                 "critic_action_width", "critic_mix_width"):
        setattr(c, name, width(getattr(c, name)))
    for name in ("hex_cell_heads", "hex_grid_heads", "hex_cross_heads"):
        setattr(c, name, heads(getattr(c, name)))
    for name in ("hex_tri_mlp_layers", "hex_center_mlp_layers", "hex_nav_mlp_layers", "hex_mix_layers",
                 "policy_layers", "critic_action_layers", "critic_mix_layers"):
        setattr(c, name, 2)
    return c


@dataclasses.dataclass
class SacConfig:
    """hexnav's SacConfig (Table 4): one learning rate for the three Adam optimisers here."""

    lr: float = 2e-4
    initial_alpha: float = 1e-4
    target_entropy: float = 0.03
    tau: float = 0.005


# ---------------------------------------------------------------- batches


class ObsBatch(NamedTuple):
    """One HEX observation batch, named as the simulator's observation_layout."""

    E: torch.Tensor  # [N, M, K_cell, 12] float32, triangle features
    tri_mask: torch.Tensor  # [N, M, K_cell] uint8, 1 = triangle present (a prefix of each cell's slots)
    centers: torch.Tensor  # [N, M, 2] float32, ego-frame cell centres / s
    cell_mask: torch.Tensor  # [N, M] uint8, 1 = cell present
    nav: torch.Tensor  # [N, 7] float32, navigation vector


class Batch(NamedTuple):
    obs: ObsBatch  # observations of x
    action: torch.Tensor  # [N, A] float32 in [-1, 1]
    reward: torch.Tensor  # [N] float32
    next_obs: ObsBatch  # observations of x'
    terminated: torch.Tensor  # [N] float32, 1 = no bootstrap
    discount: torch.Tensor  # 0-d float32 (or [N])


class UpdateNoise(NamedTuple):
    """The three [N, A] standard normal draws of one update, in the order the update uses them."""

    next: torch.Tensor  # the sample at x' (critic target)
    actor: torch.Tensor  # the actor step's sample
    temperature: torch.Tensor  # the temperature step's fresh sample


def obs_to(obs, device):
    return ObsBatch(*(t.to(device) for t in obs))


def batch_to(batch, device):
    return Batch(obs_to(batch.obs, device), batch.action.to(device), batch.reward.to(device),
                 obs_to(batch.next_obs, device), batch.terminated.to(device), batch.discount.to(device))


def synthetic_obs(config, rows, generator, triangles_per_observation):
    """A HEX batch with the simulator's occupancy: about 90 % of the cells present, each with a
    prefix of its K_cell slots occupied, about `triangles_per_observation` occupied slots in all."""
    N, M, K = rows, config.M, config.K_cell
    present = torch.rand(N, M, generator=generator) < 0.9  # [N, M]
    per_cell = max(triangles_per_observation / (0.9 * M), 1.0)  # mean slots of a present cell
    counts = 1 + torch.poisson(torch.full((N, M), per_cell - 1.0), generator=generator).long()
    counts = torch.where(present, counts.clamp(max=K), torch.zeros_like(counts))  # [N, M]
    tri_mask = torch.arange(K).view(1, 1, K) < counts.unsqueeze(2)  # [N, M, K] prefix of each cell
    E = torch.randn(N, M, K, config.triangle_features, generator=generator) * tri_mask.unsqueeze(3)
    centers = torch.rand(N, M, 2, generator=generator) * 2.0 - 1.0
    nav = torch.randn(N, config.nav_features, generator=generator)
    return ObsBatch(E, tri_mask.to(torch.uint8), centers, present.to(torch.uint8), nav)


def synthetic_batch(config, rows, seed=0, triangles_per_observation=None):
    """A Batch of `rows` transitions and its UpdateNoise, on the CPU. triangles_per_observation:
    occupied slots per observation (default: 138 of 24 x 64, as measured on the simulator's
    forest maps, scaled to M x K_cell)."""
    if triangles_per_observation is None:
        triangles_per_observation = 138.0 * config.M * config.K_cell / (24 * 64)
    g = torch.Generator().manual_seed(seed)
    A = config.action_dim
    batch = Batch(
        obs=synthetic_obs(config, rows, g, triangles_per_observation),
        action=torch.rand(rows, A, generator=g) * 2.0 - 1.0,
        reward=torch.randn(rows, generator=g) * 0.1,
        next_obs=synthetic_obs(config, rows, g, triangles_per_observation),
        terminated=(torch.rand(rows, generator=g) < 0.05).float(),
        discount=torch.tensor(0.99),
    )
    noise = UpdateNoise(*(torch.randn(rows, A, generator=g) for _ in range(3)))
    return batch, noise


# ---------------------------------------------------------------- MLP (mlp.cpp)


def activate(x, act):
    return F.silu(x) if act == "silu" else F.relu(x)


class ResidualLayer(nn.Module):
    """x + Linear(act(LN(x))), width preserved."""

    def __init__(self, width, act):
        super().__init__()
        self.act = act
        self.norm = nn.LayerNorm(width)
        self.linear = nn.Linear(width, width)

    def forward(self, x):  # [..., W] -> [..., W]
        return x + self.linear(activate(self.norm(x), self.act))


class Mlp(nn.Module):
    """Linear(in -> W), layers - 1 pre-LN residual layers, a final LayerNorm."""

    def __init__(self, features, width, layers, act):
        super().__init__()
        if layers < 1:
            raise ValueError(f"Mlp: layers = {layers} must be at least 1")
        self.input = nn.Linear(features, width)
        self.residual = nn.ModuleList([ResidualLayer(width, act) for _ in range(layers - 1)])
        self.final_norm = nn.LayerNorm(width)

    def forward(self, x):  # [..., in] -> [..., W]
        y = self.input(x)
        for layer in self.residual:
            y = layer(y)
        return self.final_norm(y)


class ProjectedMlp(nn.Module):
    """An Mlp, then Linear(width -> out)."""

    def __init__(self, features, width, layers, out, act):
        super().__init__()
        self.mlp = Mlp(features, width, layers, act)
        self.projection = nn.Linear(width, out)

    def forward(self, x):  # [..., in] -> [..., out]
        return self.projection(self.mlp(x))


# ---------------------------------------------------------------- attention (attention.cpp)


def lowest_finite(dtype):
    """The masked score of attention.cpp: the most negative finite value of the dtype (its
    bfloat16 constant as written there)."""
    if dtype == torch.float64:
        return torch.finfo(torch.float64).min
    if dtype == torch.float16:
        return -65504.0
    if dtype == torch.bfloat16:
        return -3.38e38
    return torch.finfo(torch.float32).min


def masked_attention(q, k, v, key_valid):
    """softmax(q k^T / sqrt(d_head)) v over the valid keys.
    q [B, H, L, d], k and v [B, H, S, d], key_valid [B, S] bool (true = attend) -> [B, H, L, d].
    A query whose keys are all invalid attends to nothing: output 0, finite gradients."""
    valid = key_valid.unsqueeze(1).unsqueeze(2)  # [B, 1, 1, S]
    scores = torch.matmul(q, k.transpose(-2, -1)) * (1.0 / math.sqrt(q.size(3)))  # [B, H, L, S]
    scores = scores.masked_fill(valid.logical_not(), lowest_finite(scores.dtype))
    # an all-masked row is uniform here; the product with the mask zeroes it
    weights = torch.softmax(scores, -1) * valid.to(scores.dtype)  # [B, H, L, S]
    return torch.matmul(weights, v)  # [B, H, L, d]


def segment_attention(q, k, v, segment, segments):
    """masked_attention of shared queries over packed keys, one softmax per segment.
    q [H, L, d] (the same queries for every segment), k and v [T, H, d] packed keys and values,
    segment [T] int64 in [0, segments] (segments = a spill segment for unused rows)
    -> [segments, H, L, d]. A segment with no key gets 0, as masked_attention's all-masked row.
    Static shapes: capturable, and torch.compile traces it whole."""
    T, H, L = k.size(0), k.size(1), q.size(1)
    scores = torch.einsum("hld,thd->thl", q, k).float() * (1.0 / math.sqrt(q.size(2)))  # [T, H, L]
    index = segment.view(T, 1, 1).expand(T, H, L)
    with torch.no_grad():  # the shift cancels in the softmax: its gradient is exactly 0
        top = torch.full((segments + 1, H, L), lowest_finite(scores.dtype), dtype=scores.dtype, device=k.device)
        top = top.scatter_reduce(0, index, scores, reduce="amax", include_self=True)  # [segments+1, H, L]
    shifted = torch.exp(scores - top.index_select(0, segment))  # [T, H, L]
    total = torch.zeros(segments + 1, H, L, dtype=scores.dtype, device=k.device).index_add(0, segment, shifted)
    weights = shifted / total.index_select(0, segment)  # [T, H, L], each segment's row sums to 1
    values = weights.unsqueeze(3) * v.unsqueeze(2)  # [T, H, L, d]
    out = torch.zeros(segments + 1, H, L, q.size(2), dtype=values.dtype, device=k.device)
    return out.index_add(0, segment, values)[:segments]  # [segments, H, L, d]


class MultiHeadAttention(nn.Module):
    """Linear q/k/v/out projections around masked_attention."""

    def __init__(self, width, heads):
        super().__init__()
        if heads < 1 or width % heads != 0:
            raise ValueError(f"MultiHeadAttention: heads = {heads} must divide width = {width}")
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.k = nn.Linear(width, width)
        self.v = nn.Linear(width, width)
        self.out = nn.Linear(width, width)

    def forward(self, x, y, key_valid):
        """x [B, L, D] queries, y [B, S, D] keys and values, key_valid [B, S] bool -> [B, L, D]."""
        B, L, D = x.shape
        S, H = y.size(1), self.heads

        def split(t, n):  # [B, n, D] -> [B, H, n, d_head]
            return t.view(B, n, H, D // H).transpose(1, 2)

        o = masked_attention(split(self.q(x), L), split(self.k(y), S), split(self.v(y), S), key_valid)
        return self.out(o.transpose(1, 2).reshape(B, L, D))

    def forward_segments(self, x, y, segment, segments):
        """The same for queries x [L, D] shared by every segment over packed tokens y [T, D] of
        segment [T] -> [segments, L, D]."""
        L, D = x.shape
        T, H = y.size(0), self.heads
        q = self.q(x).view(L, H, D // H).transpose(0, 1)  # [H, L, d_head]
        o = segment_attention(q, self.k(y).view(T, H, D // H), self.v(y).view(T, H, D // H), segment, segments)
        return self.out(o.transpose(1, 2).reshape(segments, L, D))


class AttentionBlock(nn.Module):
    """MAB(X, Y) = LN(H + act(Linear(H))), H = LN(X + MHA(X, Y, Y))."""

    def __init__(self, width, heads, act):
        super().__init__()
        self.act = act
        self.attention = MultiHeadAttention(width, heads)
        self.norm_attention = nn.LayerNorm(width)
        self.feed_forward = nn.Linear(width, width)
        self.norm_output = nn.LayerNorm(width)

    def forward(self, x, y, key_valid):  # x [B, L, D], y [B, S, D], key_valid [B, S] -> [B, L, D]
        return self.finish(x, self.attention(x, y, key_valid))

    def finish(self, x, attended):  # x, attended [B, L, D] -> [B, L, D]
        h = self.norm_attention(x + attended)
        return self.norm_output(h + activate(self.feed_forward(h), self.act))


class PoolingAttention(nn.Module):
    """PMA_k(Z) = MAB(S, Z): k learned seeds S are the queries over the set Z."""

    def __init__(self, width, heads, seeds, act):
        super().__init__()
        self.seeds = nn.Parameter(nn.init.xavier_uniform_(torch.empty(seeds, width)))  # [k, D]
        self.block = AttentionBlock(width, heads, act)

    def forward(self, z, valid):  # z [B, S, D], valid [B, S] bool -> [B, k, D]
        s = self.seeds.unsqueeze(0).expand(z.size(0), -1, -1)
        return self.block(s, z, valid)

    def forward_segments(self, tokens, segment, segments):
        """Over packed tokens [T, D] of segment [T] -> [segments, k, D]; a segment without tokens
        gives the seeds alone, as forward's all-masked set."""
        attended = self.block.attention.forward_segments(self.seeds, tokens, segment, segments)  # [segments, k, D]
        return self.block.finish(self.seeds.unsqueeze(0).expand(segments, -1, -1), attended)


# ---------------------------------------------------------------- packing


class PackedSlots(NamedTuple):
    slot: torch.Tensor  # [T_cap] int64, flat slot index n*M*K + m*K + k of each packed row (0 on unused rows)
    segment: torch.Tensor  # [T_cap] int64, cell index n*M + m of each row; N*M (the spill segment) on unused rows
    dropped: torch.Tensor  # 0-d int64, valid slots that did not fit


def pack_triangle_slots(valid, capacity):
    """The valid slots of valid [N, M, K] bool in `capacity` rows, static shapes only. Overflow
    rule: the valid slots ordered by (slot rank k, observation n, cell m), the first `capacity`
    kept (the lowest-ranked slots of each cell's top-K order are dropped first); the kept ones
    laid out in (n, m, k) order, so each cell's tokens are contiguous."""
    N, M, K = valid.shape
    by_rank = valid.permute(2, 0, 1).reshape(-1)  # [K*N*M], (k, n, m) order
    position = torch.cumsum(by_rank, 0, dtype=torch.int64) - 1  # place among the valid slots in that order
    keep = (by_rank & (position < capacity)).view(K, N, M).permute(1, 2, 0).reshape(-1)  # [N*M*K], (n, m, k)
    dropped = valid.sum(dtype=torch.int64) - keep.sum(dtype=torch.int64)
    row = torch.cumsum(keep, 0, dtype=torch.int64) - 1  # each kept slot's packed row
    row = torch.where(keep, row, torch.full_like(row, capacity))  # the rest to a spill row, cut below
    flat = torch.arange(N * M * K, device=valid.device)
    slot = torch.zeros(capacity + 1, dtype=torch.int64, device=valid.device).scatter(0, row, flat)[:capacity]
    segment = torch.full((capacity + 1,), N * M, dtype=torch.int64, device=valid.device)
    segment = segment.scatter(0, row, torch.div(flat, K, rounding_mode="floor"))[:capacity]
    return PackedSlots(slot, segment, dropped)


# ---------------------------------------------------------------- HEX-PMA (hex_pma_encoder.cpp)


class HexPmaEncoder(nn.Module):
    """Triangle tokens, a masked PMA per cell, the cell-centre encoding, a masked PMA over the
    grid, the navigation query's cross-attention and the output mixing.
    tokens_per_observation: None = dense (every slot); T > 0 = packed into batch * T rows."""

    def __init__(self, c, act, tokens_per_observation=None):
        super().__init__()
        self.config = c
        self.tokens_per_observation = tokens_per_observation
        D = c.d_model
        self.triangle_encoder = ProjectedMlp(c.triangle_features, c.hex_tri_mlp_width, c.hex_tri_mlp_layers, D, act)
        self.cell_pma = PoolingAttention(D, c.hex_cell_heads, c.hex_pma_tri_seeds, act)
        self.center_encoder = Mlp(2, D, c.hex_center_mlp_layers, act)
        self.grid_pma = PoolingAttention(D, c.hex_grid_heads, c.hex_pma_grid_seeds, act)
        self.nav_encoder = ProjectedMlp(c.nav_features, c.hex_nav_mlp_width, c.hex_nav_mlp_layers, D, act)
        self.cross_attention = AttentionBlock(D, c.hex_cross_heads, act)
        self.mixing = Mlp(D, c.h_width, c.hex_mix_layers, act)

    def valid_slots(self, obs):  # [N, M, K] bool: occupied slots of present cells
        return obs.tri_mask.bool() & obs.cell_mask.bool().unsqueeze(2)

    def forward(self, obs):  # -> h [N, h_width]
        c = self.config
        N, M, K, D, S_tri = obs.nav.size(0), c.M, c.K_cell, c.d_model, c.hex_pma_tri_seeds
        cell_valid = obs.cell_mask.bool()  # [N, M]
        if self.tokens_per_observation is None:
            tokens = self.triangle_encoder(obs.E).reshape(N * M, K, D)  # [N*M, K, D]
            cells = self.cell_pma(tokens, obs.tri_mask.bool().reshape(N * M, K))  # [N*M, S_tri, D]
        else:
            packed = pack_triangle_slots(self.valid_slots(obs), N * self.tokens_per_observation)
            rows = obs.E.reshape(N * M * K, -1).index_select(0, packed.slot)  # [T_cap, 12]
            cells = self.cell_pma.forward_segments(self.triangle_encoder(rows), packed.segment, N * M)
        cells = cells.view(N, M, S_tri, D) + self.center_encoder(obs.centers).unsqueeze(2)  # [N, M, S_tri, D]
        grid_valid = cell_valid.unsqueeze(2).expand(N, M, S_tri).reshape(N, M * S_tri)
        grid = self.grid_pma(cells.reshape(N, M * S_tri, D), grid_valid)  # [N, S_grid, D]
        query = self.nav_encoder(obs.nav).unsqueeze(1)  # [N, 1, D]
        all_valid = torch.ones(N, grid.size(1), dtype=torch.bool, device=grid.device)
        summary = self.cross_attention(query, grid, all_valid).squeeze(1)  # [N, D]
        return self.mixing(summary)  # [N, h_width]


# ---------------------------------------------------------------- SAC (sac.cpp)

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


def squash_log_std(raw):
    return LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1.0)


def squashed_gaussian_sample(mean, log_std, noise):
    """(action [N, A], log_prob [N]) of u = mean + exp(log_std) noise, a = tanh(u)."""
    u = mean + log_std.exp() * noise
    action = torch.tanh(u)
    gaussian = -0.5 * noise * noise - log_std - 0.5 * math.log(2.0 * math.pi)
    log_prob = (gaussian - torch.log(1.0 - action * action + 1e-6)).sum(-1)
    return action, log_prob


def soft_q_target(reward, terminated, discount, next_q1, next_q2, alpha, next_log_pi):
    min_qf_next_target = torch.min(next_q1, next_q2) - alpha * next_log_pi
    return reward + (1.0 - terminated.to(reward.dtype)) * discount * min_qf_next_target


def critic_loss(q1, q2, target):
    return F.mse_loss(q1, target) + F.mse_loss(q2, target)


def actor_loss(log_pi, q1_pi, q2_pi, alpha):
    return (alpha * log_pi - torch.min(q1_pi, q2_pi)).mean()


def temperature_loss(log_alpha, log_pi, target_entropy):
    return -(log_alpha.exp() * (log_pi.detach() + target_entropy)).mean()


def polyak_update(target, online, tau):
    with torch.no_grad():
        torch._foreach_mul_(target, 1.0 - tau)
        torch._foreach_add_(target, online, alpha=tau)


class PolicyHead(nn.Module):
    def __init__(self, c, h_width, act):
        super().__init__()
        self.mlp = Mlp(h_width, c.policy_width, c.policy_layers, act)
        self.mean = nn.Linear(c.policy_width, c.action_dim)
        self.log_std = nn.Linear(c.policy_width, c.action_dim)

    def forward(self, h):  # h [N, h_width] -> (mean [N, A], log_std [N, A])
        x = self.mlp(h)
        return self.mean(x), squash_log_std(self.log_std(x))


class QHead(nn.Module):
    def __init__(self, c, h_width, act):
        super().__init__()
        self.action_encoder = Mlp(c.action_dim, c.critic_action_width, c.critic_action_layers, act)
        self.mixing = Mlp(h_width + c.critic_action_width, c.critic_mix_width, c.critic_mix_layers, act)
        self.q = nn.Linear(c.critic_mix_width, 1)

    def forward(self, h, action):  # -> Q [N]
        return self.q(self.mixing(torch.cat([h, self.action_encoder(action)], -1))).squeeze(-1)


class Actor(nn.Module):
    def __init__(self, c, tokens_per_observation):
        super().__init__()
        self.encoder = HexPmaEncoder(c, "silu", tokens_per_observation)
        self.head = PolicyHead(c, c.h_width, "silu")

    def forward(self, obs):
        return self.head(self.encoder(obs))


class Critic(nn.Module):
    """Twin Q heads on one shared encoder (SiLU: HEX-PMA's critic activation)."""

    def __init__(self, c, tokens_per_observation):
        super().__init__()
        self.encoder = HexPmaEncoder(c, "silu", tokens_per_observation)
        self.q1 = QHead(c, c.h_width, "silu")
        self.q2 = QHead(c, c.h_width, "silu")

    def forward(self, obs, action):
        return self.heads(self.encoder(obs), action)

    def heads(self, h, action):
        return self.q1(h, action), self.q2(h, action)


def torch_major():
    return int(torch.__version__.split(".")[0])


def compile_unavailable(device):
    """Why torch.compile(mode="reduce-overhead") cannot run here, or None."""
    if torch_major() < 2 or not hasattr(torch, "compile"):
        return f"torch.compile needs torch >= 2 (this is torch {torch.__version__})"
    if torch.device(device).type != "cuda":
        return "mode reduce-overhead captures CUDA graphs: CUDA only"
    return None


class SacTwin:
    """hexnav's SacAgent::update in PyTorch: actor, critic, target critic, log_alpha and three Adam
    optimisers (torch.optim.Adam, whose maths DeviceAdam copies).
    tokens_per_observation: None = dense, T = packed into batch * T rows;
    compile: the three loss functions through torch.compile(mode="reduce-overhead");
    bf16: network forward passes under autocast(bfloat16)."""

    def __init__(self, model, sac, device, tokens_per_observation=None, compile=False, bf16=False):
        self.model, self.sac, self.device = model, sac, torch.device(device)
        self.actor = Actor(model, tokens_per_observation).to(self.device)
        self.critic = Critic(model, tokens_per_observation).to(self.device)
        self.target_critic = copy.deepcopy(self.critic)
        for p in self.target_critic.parameters():
            p.requires_grad_(False)
        # Polyak pairs, parameter by parameter (loads copy into these tensors, so the lists stay valid)
        self.polyak_target, self.polyak_online = list(self.target_critic.parameters()), list(self.critic.parameters())
        self.log_alpha = torch.tensor(math.log(sac.initial_alpha), device=self.device, requires_grad=True)
        self.bf16 = bf16
        self.compiled = compile
        self.step_functions = (self.critic_step_loss, self.actor_step_loss, self.temperature_log_pi)
        if compile:
            reason = compile_unavailable(self.device)
            if reason:
                raise RuntimeError(reason)
            self.step_functions = tuple(torch.compile(f, mode="reduce-overhead", dynamic=False)
                                        for f in self.step_functions)
        self.reset_optimizers()

    def reset_optimizers(self):
        # fused: one kernel per step where torch has it (2.x on CUDA); else torch's default
        self.adam = "default"
        options = {}
        if self.device.type == "cuda" and torch_major() >= 2:
            options, self.adam = {"fused": True}, "fused"
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=self.sac.lr, **options)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=self.sac.lr, **options)
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=self.sac.lr, **options)

    def networks(self):  # the forward passes' precision
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16)

    def actor_sample(self, obs, noise):
        with self.networks():
            mean, log_std = self.actor(obs)
        return squashed_gaussian_sample(mean.float(), log_std.float(), noise)

    def critic_step_loss(self, batch, noise_next, alpha):
        """The critic's loss and mean Q1, Q2; the target from the actor's sample at x' and the
        target critics, without gradients."""
        with torch.no_grad():
            next_action, next_log_pi = self.actor_sample(batch.next_obs, noise_next)
            with self.networks():
                qf1_next_target, qf2_next_target = self.target_critic(batch.next_obs, next_action)
            next_q_value = soft_q_target(batch.reward, batch.terminated, batch.discount, qf1_next_target.float(),
                                         qf2_next_target.float(), alpha, next_log_pi)
        with self.networks():
            qf1_a_values, qf2_a_values = self.critic(batch.obs, batch.action)
        qf1_a_values, qf2_a_values = qf1_a_values.float(), qf2_a_values.float()
        qf_loss = critic_loss(qf1_a_values, qf2_a_values, next_q_value)
        return qf_loss, qf1_a_values.detach().mean(), qf2_a_values.detach().mean()

    def actor_step_loss(self, obs, noise_actor, alpha):
        """The actor's loss and entropy; the critic's encoding without gradients (only the action
        path carries the actor's gradient)."""
        action, log_pi = self.actor_sample(obs, noise_actor)
        with torch.no_grad(), self.networks():
            critic_h = self.critic.encoder(obs)
        with self.networks():
            qf1_pi, qf2_pi = self.critic.heads(critic_h, action)
        policy_loss = actor_loss(log_pi, qf1_pi.float(), qf2_pi.float(), alpha)
        return policy_loss, -log_pi.detach().mean()

    def temperature_log_pi(self, obs, noise_temperature):
        with torch.no_grad():
            return self.actor_sample(obs, noise_temperature)[1]

    def update(self, batch, noise):
        """One SAC update in hexnav's (CleanRL's) order: critic step, actor step, temperature step
        on a fresh sample of the updated actor, Polyak update of the target critics. Returns the
        UpdateStats as a dict of 0-d tensors (no host read)."""
        critic_step_loss, actor_step_loss, temperature_log_pi = self.step_functions
        if self.compiled and hasattr(torch, "compiler") and hasattr(torch.compiler, "cudagraph_mark_step_begin"):
            torch.compiler.cudagraph_mark_step_begin()  # the last update's graph outputs may be overwritten
        alpha = self.log_alpha.exp().detach()

        qf_loss, q1, q2 = critic_step_loss(batch, noise.next, alpha)
        self.critic_optimizer.zero_grad()
        qf_loss.backward()
        self.critic_optimizer.step()

        policy_loss, entropy = actor_step_loss(batch.obs, noise.actor, alpha)
        self.actor_optimizer.zero_grad()
        policy_loss.backward()
        self.actor_optimizer.step()

        log_pi = temperature_log_pi(batch.obs, noise.temperature)
        alpha_loss = temperature_loss(self.log_alpha, log_pi, self.sac.target_entropy)
        self.alpha_optimizer.zero_grad()
        alpha_loss.backward()
        self.alpha_optimizer.step()

        polyak_update(self.polyak_target, self.polyak_online, self.sac.tau)
        return {"critic_loss": qf_loss.detach(), "actor_loss": policy_loss.detach(),
                "temperature_loss": alpha_loss.detach(), "alpha": alpha, "entropy": entropy, "q1": q1, "q2": q2}

    def dropped_triangles(self, obs):
        """Valid triangle slots the packed encoders drop on obs (0 for dense)."""
        encoder = self.actor.encoder
        if encoder.tokens_per_observation is None:
            return 0
        N = obs.nav.size(0)
        return int(pack_triangle_slots(encoder.valid_slots(obs), N * encoder.tokens_per_observation).dropped)

    def modules(self):
        return {"actor": self.actor, "critic": self.critic, "target_critic": self.target_critic}


STAT_NAMES = ("critic_loss", "actor_loss", "temperature_loss", "alpha", "entropy", "q1", "q2")


# ---------------------------------------------------------------- timing


def parse_variant(name):
    """"dense-eager", "packed-compile", ... -> (layout, mode)."""
    layout, _, mode = name.partition("-")
    if layout not in ("dense", "packed") or mode not in ("eager", "compile"):
        raise ValueError(f"--variants: '{name}' is not one of dense-eager, dense-compile, packed-eager, packed-compile")
    return layout, mode


def synchronize(device):
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def nvml_used_mib(device):
    """(device's used memory, this process's used memory) in MiB from nvidia-smi, None where it
    does not answer (no nvidia-smi, or the process not listed, as in a container's pid namespace)."""
    index = str(device.index if device.index is not None else torch.cuda.current_device())
    try:
        used = subprocess.run(["nvidia-smi", "-i", index, "--query-gpu=memory.used", "--format=csv,noheader,nounits"],
                              capture_output=True, text=True, timeout=10).stdout.split()
        apps = subprocess.run(["nvidia-smi", "-i", index, "--query-compute-apps=pid,used_memory",
                               "--format=csv,noheader,nounits"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    process = None
    for line in apps.splitlines():
        fields = [f.strip() for f in line.split(",")]
        if len(fields) == 2 and fields[0] == str(os.getpid()) and fields[1].isdigit():
            process = int(fields[1])
    return (int(used[0]) if used and used[0].isdigit() else None), process


def is_out_of_memory(error):
    oom = getattr(torch.cuda, "OutOfMemoryError", None)
    return (oom is not None and isinstance(error, oom)) or "out of memory" in str(error)


def free_device_memory(device):
    gc.collect()
    if torch_major() >= 2 and hasattr(torch, "_dynamo"):
        torch._dynamo.reset()  # drops compiled graphs and their CUDA graph pools
    if device.type == "cuda":
        torch.cuda.empty_cache()


def time_variant(args, model, variant, rows, device):
    """One JSON row: the median ms of one SAC update of `variant` at batch `rows`."""
    layout, mode = parse_variant(variant)
    row = {"variant": variant, "batch": rows, "bf16": args.bf16, "size": args.size, "device": str(device),
           "torch": torch.__version__}
    reason = compile_unavailable(device) if mode == "compile" else None
    if args.bf16 and device.type != "cuda" and torch_major() < 2:
        reason = "--bf16 on the CPU needs torch >= 2 (1.13's CPU autocast leaves LayerNorm's float32 weights " \
                 "beside bfloat16 inputs)"
    if reason:
        row["skipped"] = reason
        return row
    tokens = args.tokens_per_observation if layout == "packed" else None
    row["tokens_per_observation"] = tokens
    twin = batch = noise = None
    try:
        if device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(device)
        torch.manual_seed(args.seed)
        twin = SacTwin(model, SacConfig(), device, tokens, compile=mode == "compile", bf16=args.bf16)
        batch, noise = synthetic_batch(model, rows, seed=args.seed)
        batch, noise = batch_to(batch, device), UpdateNoise(*(t.to(device) for t in noise))
        row["triangles_per_obs"] = float(batch.obs.tri_mask.float().sum()) / rows
        row["dropped_triangles"] = twin.dropped_triangles(batch.obs)
        row["adam"] = twin.adam
        row["parameters"] = {name: sum(p.numel() for p in m.parameters()) for name, m in twin.modules().items()}
        t0 = time.perf_counter()
        for _ in range(args.warmup):  # compile, CUDA graph warm-up and recording
            twin.update(batch, noise)
        synchronize(device)
        row["warmup_s"] = time.perf_counter() - t0
        times = []
        t_end = time.perf_counter() + args.seconds
        while time.perf_counter() < t_end or len(times) < 5:
            t = time.perf_counter()
            twin.update(batch, noise)
            synchronize(device)
            times.append(time.perf_counter() - t)
        ms = 1e3 * statistics.median(times)
        row.update(ms_per_update=ms, ms_min=1e3 * min(times), updates_timed=len(times),
                   transitions_per_s=rows / (ms * 1e-3))
    except Exception as error:  # an OOM (or a compile failure) at one batch is a row, not the end of the run
        row["error"] = ("out of memory: " if is_out_of_memory(error) else "") + f"{type(error).__name__}: {error}"
        row["error"] = row["error"][:2000]
    finally:
        if device.type == "cuda":  # also for a row that failed: how far it got
            row["peak_reserved_bytes"] = torch.cuda.max_memory_reserved(device)
            row["peak_allocated_bytes"] = torch.cuda.max_memory_allocated(device)
            row["nvml_device_used_mib"], row["nvml_process_used_mib"] = nvml_used_mib(device)
        del twin, batch, noise
        free_device_memory(device)
    return row


def describe(row):
    head = f"{row['variant']:<15} batch {row['batch']:>6} {'bf16' if row['bf16'] else 'fp32'}"
    if "skipped" in row:
        return f"{head}  skipped: {row['skipped']}"
    if "error" in row:
        return f"{head}  ERROR: {row['error'].splitlines()[0][:300]}"
    line = (f"{head} {row['ms_per_update']:9.3f} ms/update {row['transitions_per_s']:10.4g} transitions/s"
            f"  ({row['updates_timed']} updates, warm-up {row['warmup_s']:.1f} s, {row['triangles_per_obs']:.1f} tri/obs")
    if row.get("tokens_per_observation"):
        line += f", T_cap {row['tokens_per_observation']}/obs, dropped {row['dropped_triangles']}"
    line += ")"
    if "peak_reserved_bytes" in row:
        line += f"  peak reserved {row['peak_reserved_bytes'] / 2**30:.2f} GiB"
        if row.get("nvml_device_used_mib") is not None:
            line += f", nvml device {row['nvml_device_used_mib'] / 1024:.2f} GiB"
        if row.get("nvml_process_used_mib") is not None:
            line += f", process {row['nvml_process_used_mib'] / 1024:.2f} GiB"
    return line


def run_timing(args, device):
    model = model_config(args.size)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        parse_variant(v)
    try:
        batches = [int(b) for b in args.batches.split(",") if b.strip()]
    except ValueError:
        raise SystemExit(f"--batches '{args.batches}': a comma-separated list of integers is expected")
    if not batches or min(batches) < 1:
        raise SystemExit(f"--batches '{args.batches}': every batch must be at least 1")
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    print(f"torch {torch.__version__} on {name}: HEX-PMA {args.size} SAC update, "
          f"{'bf16 autocast' if args.bf16 else 'fp32'}", flush=True)
    rows = []
    for variant in variants:
        for b in batches:
            row = time_variant(args, model, variant, b, device)
            rows.append(row)
            print(describe(row), flush=True)
            if args.json:  # after every row, so that a run cut short keeps what it measured
                with open(args.json, "w") as f:
                    json.dump(rows, f, indent=2)
    return 0


# ---------------------------------------------------------------- reference archives

# The layout of hexnav_bench_learn --write-reference (a torch::serialize::OutputArchive: a
# TorchScript module whose tensors are parameters, nested archives submodules, strings attributes):
#   actor, critic, target_critic   torch::nn::Module::save of each, C++ registration names
#   log_alpha                      0-d
#   batch                          obs_E, obs_tri_mask, obs_centers, obs_cell_mask, obs_nav, the same with
#                                  next_obs_, action, reward, terminated, discount (0-d), noise_next,
#                                  noise_actor, noise_temperature
#   result, result_after           STAT_NAMES as 0-d tensors: the first and the second update
#   config                         JSON {"size", "encoder", "tokens_per_observation", "lr", "tau", "target_entropy"}
OBS_FIELDS = ObsBatch._fields


def torchscript(name):
    """torch.jit.load / torch.jit.script, also from torch versions that deprecated TorchScript and
    no longer export them from torch.jit (they keep them in torch.jit._serialization / _script)."""
    if hasattr(torch.jit, name):
        return getattr(torch.jit, name)
    return getattr(importlib.import_module({"load": "torch.jit._serialization", "script": "torch.jit._script"}[name]), name)


def jit_load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # "torch.jit.load is deprecated"
        return torchscript("load")(path, map_location="cpu")


def member(module, dotted, where):
    """The tensor (or attribute) `dotted` ("encoder.cell_pma.seeds") of a loaded archive."""
    node = module
    for i, part in enumerate(dotted.split(".")):
        if not hasattr(node, part):
            raise KeyError(f"{where}: the archive has no '{'.'.join(dotted.split('.')[:i + 1])}' (looked up for {dotted})")
        node = getattr(node, part)
    return node


def archive_tensor_names(module):
    return {n for n, _ in module.named_parameters()} | {n for n, _ in module.named_buffers()}


def read_config(archive, path):
    if not hasattr(archive, "config"):
        raise KeyError(f"{path}: the archive has no 'config'")
    value = archive.config
    if isinstance(value, torch.Tensor):  # JSON as bytes in a uint8/int8 tensor
        value = bytes(value.to(torch.uint8).tolist()).decode("utf-8")
    try:
        config = json.loads(value)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: config is not JSON ({e}): {value[:200]!r}")
    if config.get("encoder", "hex-pma") != "hex-pma":
        raise ValueError(f"{path}: config.encoder = {config['encoder']!r}; the twin is HEX-PMA only")
    if config.get("size") not in ("small", "paper"):
        raise ValueError(f"{path}: config.size = {config.get('size')!r} is not one of small, paper")
    return config


def load_reference(path):
    """(config, the three network archives {name: module}, log_alpha, batch, noise, results [two dicts])."""
    archive = jit_load(path)
    config = read_config(archive, path)
    weights = {name: member(archive, name, path) for name in ("actor", "critic", "target_critic")}
    log_alpha = member(archive, "log_alpha", path).detach().clone().reshape(())
    b = member(archive, "batch", path)

    def tensor(name):
        return member(b, name, f"{path}: batch").detach().clone()

    def obs(prefix):
        return ObsBatch(*(tensor(prefix + field) for field in OBS_FIELDS))

    batch = Batch(obs("obs_"), tensor("action"), tensor("reward"), obs("next_obs_"), tensor("terminated"),
                  tensor("discount"))
    noise = UpdateNoise(tensor("noise_next"), tensor("noise_actor"), tensor("noise_temperature"))
    results = []
    for key in ("result", "result_after"):
        r = member(archive, key, path)
        results.append({s: float(member(r, s, f"{path}: {key}")) for s in STAT_NAMES})
    return config, weights, log_alpha, batch, noise, results


def load_weights(twin, weights, log_alpha, where):
    """The archive's tensors into the twin, name by name (looked up with getattr, which reads
    parameters, buffers and attributes alike); every name on both sides, shapes equal."""
    with torch.no_grad():
        for name, module in twin.modules().items():
            archive = weights[name]
            ours = dict(module.named_parameters())
            extra = sorted(archive_tensor_names(archive) - set(ours))
            if extra:
                raise KeyError(f"{where}: {name} has {len(extra)} tensors that the twin lacks: {extra[:8]}")
            for n, p in ours.items():
                saved = member(archive, n, f"{where}: {name}")
                if not isinstance(saved, torch.Tensor) or tuple(saved.shape) != tuple(p.shape):
                    shape = list(saved.shape) if isinstance(saved, torch.Tensor) else type(saved).__name__
                    raise ValueError(f"{where}: {name}.{n} is {shape}, the twin's is {list(p.shape)}")
                p.copy_(saved.detach())
        twin.log_alpha.copy_(log_alpha)


def twin_for(config, device, layout):
    model = model_config(config["size"])
    sac = SacConfig(lr=config.get("lr", 2e-4), tau=config.get("tau", 0.005),
                    target_entropy=config.get("target_entropy", 0.03))
    tokens = None
    if layout == "packed":
        tokens = config.get("tokens_per_observation") or model.M * model.K_cell
    return SacTwin(model, sac, device, tokens)


def two_updates(twin, batch, noise):
    results = []
    for _ in range(2):
        stats = twin.update(batch, noise)
        results.append({k: float(v) for k, v in stats.items()})
    return results


def close(ours, reference):
    return abs(ours - reference) <= max(1e-4 * abs(reference), 1e-6)


def relative(ours, reference):
    return abs(ours - reference) / max(abs(reference), 1e-30)


def run_check(path, device):
    config, weights, log_alpha, batch, noise, reference = load_reference(path)
    batch = batch_to(batch, device)
    noise = UpdateNoise(*(t.to(device) for t in noise))
    N = batch.action.size(0)
    outcome, dropped = {}, 0
    for layout in ("dense", "packed"):
        twin = twin_for(config, device, layout)
        load_weights(twin, weights, log_alpha, path)
        if layout == "packed":
            dropped = twin.dropped_triangles(batch.obs) + twin.dropped_triangles(batch.next_obs)
        outcome[layout] = two_updates(twin, batch, noise)
    tokens = config.get("tokens_per_observation") or 0
    print(f"reference {path}: HEX-PMA {config['size']}, batch {N}, tokens_per_observation {tokens}, "
          f"packing drops {dropped} triangles (obs and next_obs); torch {torch.__version__} on {device}")
    # with triangles dropped, hexnav's packed update saw fewer triangles than the dense twin
    gated = ["packed"] + (["dense"] if dropped == 0 else [])
    print(f"{'':10}{'quantity':<18}{'hexnav':>14}{'dense':>14}{'rel':>10}{'packed':>14}{'rel':>10}"
          f"{'dense/packed':>14}")
    failures = 0
    for u, label in enumerate(("update 1", "update 2")):
        for s in STAT_NAMES:
            ref, d, p = reference[u][s], outcome["dense"][u][s], outcome["packed"][u][s]
            marks = []
            for layout, v in (("dense", d), ("packed", p)):
                if layout in gated and not close(v, ref):
                    failures += 1
                    marks.append(layout)
            flag = ("  DIFFERS: " + ", ".join(marks)) if marks else ""
            print(f"{label:<10}{s:<18}{ref:>14.7g}{d:>14.7g}{relative(d, ref):>10.2e}{p:>14.7g}{relative(p, ref):>10.2e}"
                  f"{relative(d, p):>14.2e}{flag}")
    if dropped:
        print("dense not compared: the reference's packing dropped triangles that the dense twin sees")
    print(f"check: {'FAILED, ' + str(failures) + ' values past' if failures else 'passed, every value within'} "
          f"1e-4 relative (1e-6 absolute near zero)")
    return 1 if failures else 0


class _Node(nn.Module):
    """One level of a self-test archive (torch.jit.script keeps parameters, children and str attributes)."""


def _node_of(tensors):
    """A _Node tree of {"a.b.c": tensor}: parameters at the leaves, as Module::save writes them."""
    root = _Node()
    for name, t in tensors.items():
        node, parts = root, name.split(".")
        for part in parts[:-1]:
            if part not in node._modules:
                node.add_module(part, _Node())
            node = node._modules[part]
        node.register_parameter(parts[-1], nn.Parameter(t.detach().clone().cpu(), requires_grad=False))
    return root


def write_selftest(path, size, rows, tokens_per_observation, seed):
    """An archive of hexnav's reference layout from the twin itself: random weights (LayerNorm
    affine and the target critic moved off their defaults, so that a swapped name shows), a
    synthetic batch, and the twin's two updates (packed with T_cap = rows * tokens_per_observation
    where it is > 0, else dense) on the CPU."""
    model = model_config(size)
    torch.manual_seed(seed)
    twin = SacTwin(model, SacConfig(), "cpu", tokens_per_observation or None)
    with torch.no_grad():
        for module in twin.modules().values():
            for name, p in module.named_parameters():
                if "norm" in name:
                    p.add_(0.1 * torch.randn_like(p))
        for t, c in zip(twin.target_critic.parameters(), twin.critic.parameters()):
            t.copy_(c + 0.01 * torch.randn_like(c))
        twin.log_alpha.fill_(math.log(0.05))
    saved = {name: {n: p.detach().clone() for n, p in m.named_parameters()} for name, m in twin.modules().items()}
    log_alpha = twin.log_alpha.detach().clone()
    batch, noise = synthetic_batch(model, rows, seed=seed)
    results = two_updates(twin, batch, noise)

    root = _Node()
    for name, tensors in saved.items():
        root.add_module(name, _node_of(tensors))
    root.register_parameter("log_alpha", nn.Parameter(log_alpha, requires_grad=False))
    fields = {}
    for prefix, obs in (("obs_", batch.obs), ("next_obs_", batch.next_obs)):
        fields.update({prefix + f: t for f, t in zip(OBS_FIELDS, obs)})
    fields.update(action=batch.action, reward=batch.reward, terminated=batch.terminated, discount=batch.discount,
                  noise_next=noise.next, noise_actor=noise.actor, noise_temperature=noise.temperature)
    root.add_module("batch", _node_of(fields))
    for key, r in zip(("result", "result_after"), results):
        root.add_module(key, _node_of({s: torch.tensor(v) for s, v in r.items()}))
    root.config = json.dumps({"size": size, "encoder": "hex-pma", "tokens_per_observation": tokens_per_observation,
                              "lr": 2e-4, "tau": 0.005, "target_entropy": 0.03})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        torchscript("script")(root).save(path)
    dropped = twin.dropped_triangles(batch.obs) + twin.dropped_triangles(batch.next_obs)
    print(f"wrote {path}: HEX-PMA {size}, batch {rows}, tokens_per_observation {tokens_per_observation} "
          f"({'packed' if tokens_per_observation else 'dense'} reference, {dropped} triangles dropped), "
          f"critic_loss {results[0]['critic_loss']:.7g}")
    return 0


# ---------------------------------------------------------------- command line


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--device", default=None, help="cuda or cpu (timing default: cuda where it answers; check: cpu)")
    p.add_argument("--batches", default="64,256,1024,4096", help="batch sizes to time, comma-separated")
    p.add_argument("--variants", default="dense-eager,dense-compile,packed-eager,packed-compile",
                   help="dense|packed - eager|compile, comma-separated")
    p.add_argument("--bf16", action="store_true", help="network forward passes under autocast(bfloat16)")
    p.add_argument("--json", default=None, help="write the timing rows here")
    p.add_argument("--seconds", type=float, default=1.0, help="timed seconds per (variant, batch), after warm-up")
    p.add_argument("--warmup", type=int, default=3, help="updates before timing (compile and CUDA graph capture)")
    p.add_argument("--size", default="paper", choices=("paper", "small"), help="network size (timing, self-test)")
    p.add_argument("--tokens-per-observation", type=int, default=None,
                   help="packed: T_cap = batch * this (timing default 192, at most M * K_cell; "
                        "self-test default 0 = a dense reference)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--check", metavar="FILE", help="compare two updates with a hexnav reference archive")
    p.add_argument("--write-selftest", metavar="FILE", help="write a reference archive from the twin itself")
    p.add_argument("--selftest-batch", type=int, default=16, help="rows of the self-test batch")
    args = p.parse_args(argv)
    if args.tokens_per_observation is not None and args.tokens_per_observation < 0:
        p.error(f"--tokens-per-observation {args.tokens_per_observation} must be at least 0")
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.write_selftest:
        return write_selftest(args.write_selftest, args.size, args.selftest_batch, args.tokens_per_observation or 0,
                              args.seed)
    if args.check:
        return run_check(args.check, torch.device(args.device or "cpu"))
    if args.tokens_per_observation is None:  # hexnav train's 192, or every slot where an observation has fewer
        model = model_config(args.size)
        args.tokens_per_observation = min(192, model.M * model.K_cell)
    if args.tokens_per_observation < 1:
        raise SystemExit("--tokens-per-observation must be at least 1 for the packed variants")
    device = torch.device(args.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit(f"--device {args.device}: no CUDA device answers")
    return run_timing(args, device)


if __name__ == "__main__":
    sys.exit(main())
