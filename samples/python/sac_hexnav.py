#!/usr/bin/env python3
"""Soft actor-critic on hexnav.VectorEnv, in one file (the manner of CleanRL's sac_continuous_action.py).

    PYTHONPATH=build/ci/bindings python3 samples/python/sac_hexnav.py --device cpu --size small --envs 16 \\
        --steps 20000 --run runs/sac-py
    python3 samples/python/sac_hexnav.py --resume runs/sac-py --steps 40000   # continue it to 40000 steps
    python3 -m hexnav.plots train runs/sac-py                                 # its training curves

B environments step in one call of hexnav's C++ or CUDA backend. Their buffers reach PyTorch through DLPack
without a copy (torch CUDA tensors on device="cuda"; on the CPU, NumPy arrays over the simulator's memory that
torch.utils.dlpack wraps), and the actions go back the same way. The agent is SAC (a tanh-Gaussian actor, twin
critics, target critics, a learned temperature) over a small set encoder of the HEX observation: each triangle a
token, their mean over each cell's triangles, the cell's centre added, the mean over the cells, beside an encoding
of the navigation vector.

What it shares with `hexnav train` (runtime/learn/trainer.cpp):
- the environment with its reward (1 on reaching the goal, else 0) and its adaptive curriculum (the env's own;
  --fixed-difficulty turns it off), under the settings of the same names and Table 4's defaults;
- the replay: compact transitions (map id, x, g, a, r, x', terminated) whose maps stay pinned in the env's map
  store while the rows live, their observations rebuilt by observe_states at update time. x' of an episode that
  ended is its final state (info["final_state"]; the same-step autoreset has begun the next episode already): a
  truncated (timed-out) transition bootstraps from the observation of where it stopped, and only a success or a
  collision (terminated) stops the bootstrap;
- uniform actions for --learning-starts transitions, then updates_per_transition * B updates after each vector
  step (the replay ratio holds at any B), the discount schedule, one update's order and losses (critic, actor,
  temperature, Polyak, all four in every update, where CleanRL delays the actor by its policy_frequency);
- metrics.csv's columns, computed the same way (hexnav.plots draws either), and checkpoints that a resume reads.
What differs: the networks (this small encoder instead of HEX-PMA), PyTorch's Adam and random streams (runs are
reproducible on one machine, not bit-identical to the C++ learner), no hindsight goals or n-step returns, and the
resume: Python cannot save the env's state, so a resumed run goes on in a fresh env (new episodes, the curriculum
from 0 again) with an empty replay, which it refills with --learning-starts transitions of its policy before the
updates start again. Networks, optimisers, temperature, random streams and counters are restored.

Run folder: config.json (the settings), metrics.csv (the header, then one row a --log-every; rows are appended
whole), checkpoints/step-N.pt (torch.save, written to a temporary file and renamed; the last --keep-checkpoints
kept), throughput.json (env-steps/s of this process). A bad setting is named on stderr, exit status 2, before
anything is written; a run that cannot go on (a loss that is not finite, a folder that holds a run already),
exit status 1. SIGINT or SIGTERM stops after the vector step in flight, with a checkpoint (exit status
130); a second one at once.
"""
from __future__ import annotations

import argparse
import copy
import fcntl
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import hexnav
from hexnav.plots import METRIC_COLUMNS  # metrics.csv's header, that of `hexnav train`

RUN_FORMAT = "hexnav-sac-example/1"  # in config.json and every checkpoint
# `hexnav train`'s two sizes (DESIGN section 5): the HEX observation's cells M and triangles a cell K_cell, Table 4's
# batch, replay and warm-up (small: small_train_config's), and this example's network widths.
SIZES = {
    "paper": dict(M=24, K_cell=64, batch=64, replay=200_000, learning_starts=10_000, width=256, token_width=64),
    "small": dict(M=8, K_cell=16, batch=32, replay=20_000, learning_starts=1_000, width=64, token_width=16),
}
# VectorEnv settings this script passes on where given (else the env's defaults, those of `hexnav train`).
ENV_SETTINGS = ("regime", "generators", "budget", "pool_size", "refresh_steps", "bounded_seeds", "t_max",
                "fixed_difficulty", "no_sight_probability")
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # CleanRL's (and runtime/learn/sac.h's) log-std range
ACTION_DIM = 2  # ego-frame action in [-1, 1]^2
MAX_UPDATES_PER_TRANSITION = 1024  # as `hexnav train` (kMaxUpdatesPerTransition)


class UsageError(Exception):
    """A bad setting (exit status 2): the message names the flag, its value and the rule."""


class RunError(Exception):
    """A run that cannot start or go on (exit status 1)."""


# ------------------------------------------------------------------------------------------- settings


def parse_settings(argv: list[str]) -> tuple[dict, set[str]]:
    """The command line as a settings dict (size-dependent defaults filled in), and the flags given on it."""
    p = argparse.ArgumentParser(prog="sac_hexnav.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    run = p.add_argument_group("run")
    run.add_argument("--run", help="the run folder (created; must not hold a run yet)")
    run.add_argument("--resume", metavar="RUN", help="continue RUN from its newest checkpoint to --steps in all")
    run.add_argument("--device", choices=["cpu", "cuda"], help="default: cuda where hexnav and torch see one")
    run.add_argument("--seed", type=int, default=0, help="network initialisation, episodes, sampling")
    run.add_argument("--steps", type=int, default=2_000_000, help="environment steps (transitions) in all")
    run.add_argument("--envs", type=int, default=64, help="B, the environments stepped together")
    run.add_argument("--size", choices=sorted(SIZES), default="paper",
                     help="observation size and the defaults of batch, replay, learning-starts and widths")
    run.add_argument("--threads", type=int, default=0, help="CPU threads of the simulator and torch, 0 = all cores")
    run.add_argument("--log-every", type=int, default=10_000, help="environment steps between metrics rows")
    run.add_argument("--checkpoint-every", type=int, default=100_000, help="environment steps between checkpoints")
    run.add_argument("--keep-checkpoints", type=int, default=3, help="checkpoints kept")
    run.add_argument("--no-progress", action="store_true", help="no line per metrics row on stdout")
    sac = p.add_argument_group("SAC (Table 4; None: the --size's value)")
    sac.add_argument("--batch", type=int, help="transitions per update")
    sac.add_argument("--replay", type=int, help="replay capacity, transitions")
    sac.add_argument("--learning-starts", "--warmup", type=int, dest="learning_starts",
                     help="transitions of uniform actions before the first update")
    sac.add_argument("--updates-per-transition", type=float, default=1.0, help="replay ratio / batch")
    sac.add_argument("--actor-lr", type=float, default=2e-4)
    sac.add_argument("--critic-lr", type=float, default=2e-4)
    sac.add_argument("--alpha-lr", type=float, default=2e-4, help="the temperature's learning rate")
    sac.add_argument("--initial-alpha", type=float, default=1e-4)
    sac.add_argument("--target-entropy", type=float, default=0.03)
    sac.add_argument("--tau", type=float, default=0.005, help="Polyak factor of the target critics")
    sac.add_argument("--discount-start", type=float, default=0.975, help="discount at environment step 0")
    sac.add_argument("--discount-end", type=float, default=0.99, help="discount from --discount-steps on")
    sac.add_argument("--discount-steps", type=int, default=2_000_000, help="length of the linear schedule")
    sac.add_argument("--width", type=int, help="width of the encoder output and the MLPs")
    sac.add_argument("--token-width", type=int, help="width of the triangle and cell tokens")
    env = p.add_argument_group("environment (hexnav.VectorEnv's settings; None: the env's default)")
    env.add_argument("--regime", choices=["unbounded", "bounded"])
    env.add_argument("--generators", type=lambda s: [g for g in s.split(",") if g], help="comma-separated families")
    env.add_argument("--budget")
    env.add_argument("--pool-size", type=int)
    env.add_argument("--refresh-steps", type=int)
    env.add_argument("--bounded-seeds", type=int)
    env.add_argument("--t-max", type=int, help="steps before an episode is truncated")
    env.add_argument("--fixed-difficulty", type=float, help="every reset at this difficulty (no curriculum)")
    env.add_argument("--no-sight-probability", type=float)
    args = p.parse_args(argv)
    # argparse sets a default only where the namespace has no value yet: what still holds `unset` was not given
    unset = object()
    probe = p.parse_args(argv, argparse.Namespace(**{k: unset for k in vars(args)}))
    given = {k for k, v in vars(probe).items() if v is not unset}
    cfg = vars(args)
    for k, v in SIZES[cfg["size"]].items():
        if cfg.get(k) is None:
            cfg[k] = v
    return cfg, given


def check_settings(cfg: dict) -> None:
    """Raises UsageError naming the first setting that breaks its rule."""
    def finite(name: str) -> bool:
        return math.isfinite(cfg[name])

    rules = [
        (0 <= cfg["seed"] < 2**64, "--seed {seed} must lie in [0, 2^64)"),
        (cfg["steps"] >= 1, "--steps {steps} must be >= 1"),
        (cfg["envs"] >= 1, "--envs {envs} must be >= 1"),
        (cfg["threads"] >= 0, "--threads {threads} must be >= 0 (0 = all cores)"),
        (cfg["batch"] >= 1, "--batch {batch} must be >= 1"),
        (cfg["replay"] >= cfg["envs"], "--replay {replay} must hold at least one vector step (--envs {envs})"),
        (cfg["batch"] <= cfg["replay"], "--batch {batch} must be <= --replay {replay} (it is sampled from it)"),
        (cfg["learning_starts"] >= 0, "--learning-starts {learning_starts} must be >= 0"),
        (finite("updates_per_transition") and 0 < cfg["updates_per_transition"] <= MAX_UPDATES_PER_TRANSITION,
         "--updates-per-transition {updates_per_transition} must be a number in (0, %d]" % MAX_UPDATES_PER_TRANSITION),
        *[(finite(k) and cfg[k] > 0, "--%s {%s} must be a finite number > 0" % (k.replace("_", "-"), k))
          for k in ("actor_lr", "critic_lr", "alpha_lr", "initial_alpha", "tau")],
        (cfg["tau"] <= 1, "--tau {tau} must be <= 1"),
        (finite("target_entropy"), "--target-entropy {target_entropy} must be finite"),
        *[(0 < cfg[k] < 1, "--%s {%s} must lie in (0, 1)" % (k.replace("_", "-"), k))
          for k in ("discount_start", "discount_end")],
        *[(cfg[k] >= 1, "--%s {%s} must be >= 1" % (k.replace("_", "-"), k))
          for k in ("discount_steps", "log_every", "checkpoint_every", "keep_checkpoints", "width", "token_width")],
    ]
    for ok, message in rules:
        if not ok:
            raise UsageError(message.format(**cfg))


def choose_device(cfg: dict) -> None:
    """Fills in --device (cuda where both hexnav and torch see a device) and checks a given one."""
    if cfg["device"] is None:
        cfg["device"] = "cuda" if hexnav.cuda_available() and torch.cuda.is_available() else "cpu"
    elif cfg["device"] == "cuda":
        if not hexnav.cuda_available():
            raise UsageError("--device cuda: hexnav sees no CUDA device (or its extension was built without CUDA)")
        if not torch.cuda.is_available():
            raise UsageError(f"--device cuda: torch {torch.__version__} sees no CUDA device (or was built without)")


# ------------------------------------------------------------------------------------ the environment


def make_env(cfg: dict) -> "hexnav.VectorEnv":
    settings = {k: cfg[k] for k in ENV_SETTINGS if cfg[k] is not None}
    try:
        return hexnav.VectorEnv(cfg["envs"], device=cfg["device"], obs="hex", M=cfg["M"], K_cell=cfg["K_cell"],
                                seed=cfg["seed"], num_threads=cfg["threads"], **settings)
    except hexnav.Error as e:
        raise UsageError(f"environment settings: {e}") from None


def as_torch(array) -> torch.Tensor:
    """`array` as a torch tensor over the same memory (DLPack, no copy): the env's CUDA buffers are torch tensors
    already, its CPU buffers NumPy arrays. DLPack also works where torch's NumPy bridge does not (torch 1.13 with
    NumPy 2)."""
    return array if isinstance(array, torch.Tensor) else torch.utils.dlpack.from_dlpack(array)


def copy_of_state(array) -> torch.Tensor:
    """A copy of one of the env's state/ buffers (on the CPU read-only NumPy views, which DLPack cannot export)."""
    return array.clone() if isinstance(array, torch.Tensor) else torch.utils.dlpack.from_dlpack(np.array(array))


def host_int32(t: torch.Tensor) -> np.ndarray:
    """Map ids as the contiguous int32 NumPy array on the CPU that pin_maps and unpin_maps take."""
    return np.ascontiguousarray(np.from_dlpack(t.to("cpu", torch.int32).contiguous()))


def observe(env: "hexnav.VectorEnv", map_id: torch.Tensor, x: torch.Tensor, x2: torch.Tensor, g: torch.Tensor):
    """The observations of states x and x' (goal g, map map_id; [N] and [N, 2] on the env's device), rebuilt by
    the env (observe_states: bit for bit the step's own) in one call of 2N rows. The dicts are views of env memory
    that the next call overwrites: an update uses them before then."""
    # x' exactly at its goal has no ego frame: observed from x instead (such a transition is terminated, so its
    # x' is never bootstrapped from), as `hexnav train` does
    x2 = torch.where((x2 == g).all(1, keepdim=True), x, x2)
    o = env.batch_env.observe_states(torch.cat([map_id, map_id]).contiguous(), torch.cat([x, x2]).contiguous(),
                                     torch.cat([g, g]).contiguous())
    n = map_id.shape[0]
    o = {k: as_torch(v) for k, v in o.items()}
    return {k: v[:n] for k, v in o.items()}, {k: v[n:] for k, v in o.items()}


class Replay:
    """Compact transitions on the training device, a ring of whole vector steps (B rows each): map id, x, g, a, r,
    x', terminated, 44 bytes a row where the two observations would take about 150 KB at the paper size. The maps
    a row names stay pinned in the env's map store while the row lives, so that observe() can rebuild its
    observations at update time after the pool has replaced them."""

    def __init__(self, capacity: int, num_envs: int, device: torch.device, env: "hexnav.VectorEnv"):
        self.num_envs, self.slots, self.env = num_envs, max(1, capacity // num_envs), env
        rows = self.slots * num_envs
        f32 = dict(dtype=torch.float32, device=device)
        self.columns = {"map_id": torch.zeros(rows, dtype=torch.int32, device=device), "x": torch.zeros(rows, 2, **f32),
                        "g": torch.zeros(rows, 2, **f32), "a": torch.zeros(rows, ACTION_DIM, **f32),
                        "r": torch.zeros(rows, **f32), "x2": torch.zeros(rows, 2, **f32),
                        "terminated": torch.zeros(rows, **f32)}
        self.pinned: list[np.ndarray | None] = [None] * self.slots  # per slot: the map ids its rows pinned
        self.written = 0  # vector steps added

    def __len__(self) -> int:
        return min(self.written, self.slots) * self.num_envs

    def nbytes(self) -> int:
        return sum(t.numel() * t.element_size() for t in self.columns.values())

    def add(self, map_ids_on_host: np.ndarray, **step: torch.Tensor) -> None:
        """One vector step's B transitions (the columns' names as keywords, each [B, ...])."""
        slot = self.written % self.slots
        if self.pinned[slot] is not None:
            self.env.batch_env.unpin_maps(self.pinned[slot])
        self.env.batch_env.pin_maps(map_ids_on_host)
        self.pinned[slot] = map_ids_on_host
        rows = slice(slot * self.num_envs, (slot + 1) * self.num_envs)
        for name, column in self.columns.items():
            column[rows] = step[name]
        self.written += 1

    def sample(self, batch: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        index = torch.randint(len(self), (batch,), generator=generator, device=self.columns["x"].device)
        return {name: column[index] for name, column in self.columns.items()}


# ----------------------------------------------------------------------------------------- networks


def mlp(inputs: int, width: int, outputs: int) -> nn.Sequential:
    """Linear -> LayerNorm -> SiLU -> Linear: the one hidden layer that every part below is built from."""
    return nn.Sequential(nn.Linear(inputs, width), nn.LayerNorm(width), nn.SiLU(), nn.Linear(width, outputs))


def mean_over_present(values: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """The mean of `values` [..., S, D] over the set elements whose `present` [..., S] is 1 (uint8 or bool, as the
    env writes its masks) -> [..., D]; an empty set gives 0. Absent elements, whatever their values, add nothing."""
    weight = present.to(values.dtype).unsqueeze(-1)                       # [..., S, 1]
    return (values * weight).sum(-2) / weight.sum(-2).clamp(min=1.0)


class HexSetEncoder(nn.Module):
    """The HEX observation -> h [N, width]. E [N, M, K_cell, 12] holds each kept cell's triangles (tri_mask
    [N, M, K_cell] says which are present), centers [N, M, 2] the cells' ego-frame centres (cell_mask [N, M]: which
    cells are present), nav [N, 7] the navigation vector."""

    def __init__(self, width: int, token_width: int, triangle_features: int = 12, nav_features: int = 7):
        super().__init__()
        self.triangle = mlp(triangle_features, token_width, token_width)  # a token per triangle
        self.center = nn.Linear(2, token_width)                           # where its cell lies
        self.cell = mlp(token_width, token_width, token_width)           # a token per cell
        self.nav = mlp(nav_features, width, width)
        self.mixing = mlp(token_width + width, width, width)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        tokens = self.triangle(obs["E"])                                  # [N, M, K_cell, d]
        cells = mean_over_present(tokens, obs["tri_mask"])                # [N, M, d]
        cells = self.cell(cells + self.center(obs["centers"]))            # [N, M, d]
        grid = mean_over_present(cells, obs["cell_mask"])                 # [N, d]
        return self.mixing(torch.cat([grid, self.nav(obs["nav"])], -1))  # [N, width]


class Actor(nn.Module):
    """A tanh-squashed Gaussian policy on its own encoder."""

    def __init__(self, width: int, token_width: int):
        super().__init__()
        self.encoder = HexSetEncoder(width, token_width)
        self.fc = nn.Sequential(nn.SiLU(), nn.Linear(width, width), nn.LayerNorm(width), nn.SiLU())
        self.fc_mean = nn.Linear(width, ACTION_DIM)
        self.fc_logstd = nn.Linear(width, ACTION_DIM)

    def forward(self, obs):
        x = self.fc(self.encoder(obs))
        mean = self.fc_mean(x)
        log_std = torch.tanh(self.fc_logstd(x))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)  # in [-5, 2]
        return mean, log_std

    def get_action(self, obs, generator: torch.Generator):
        """(action [N, 2] in (-1, 1), its log-probability [N], the deterministic action tanh(mean))."""
        mean, log_std = self(obs)
        noise = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        x_t = mean + log_std.exp() * noise  # the reparameterised sample (Normal.rsample)
        y_t = torch.tanh(x_t)
        # Normal(mean, std).log_prob(x_t), with (x_t - mean) / std = noise, and the tanh change of variables
        log_prob = -0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi) - torch.log(1 - y_t.pow(2) + 1e-6)
        return y_t, log_prob.sum(-1), torch.tanh(mean)


class TwinCritic(nn.Module):
    """Q1 and Q2 on one shared encoder (as `hexnav train`'s critic)."""

    def __init__(self, width: int, token_width: int):
        super().__init__()
        self.encoder = HexSetEncoder(width, token_width)
        self.q1 = mlp(width + ACTION_DIM, width, 1)
        self.q2 = mlp(width + ACTION_DIM, width, 1)

    def heads(self, h: torch.Tensor, action: torch.Tensor):
        x = torch.cat([h, action], -1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)  # [N], [N]

    def forward(self, obs, action):
        return self.heads(self.encoder(obs), action)


def derived_seed(cfg: dict, stream: int) -> int:
    """The seed of one of the run's random streams (torch takes seeds below 2^64)."""
    return (cfg["seed"] + stream) % 2**64


class Sac:
    """The actor, the twin critics and their targets, the learned temperature, their optimisers and the random
    stream of the policy's samples."""

    def __init__(self, cfg: dict, device: torch.device):
        self.cfg = cfg
        self.actor = Actor(cfg["width"], cfg["token_width"]).to(device)
        self.qf = TwinCritic(cfg["width"], cfg["token_width"]).to(device)
        self.qf_target = copy.deepcopy(self.qf).requires_grad_(False)
        self.log_alpha = torch.full((), math.log(cfg["initial_alpha"]), device=device, requires_grad=True)
        self.q_optimizer = torch.optim.Adam(self.qf.parameters(), lr=cfg["critic_lr"])
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=cfg["actor_lr"])
        self.a_optimizer = torch.optim.Adam([self.log_alpha], lr=cfg["alpha_lr"])
        self.generator = torch.Generator(device=device).manual_seed(derived_seed(cfg, 1))

    @torch.no_grad()
    def act(self, obs) -> torch.Tensor:
        return self.actor.get_action(obs, self.generator)[0]

    def update(self, obs, action, reward, next_obs, terminated, gamma: float) -> torch.Tensor:
        """One SAC update in CleanRL's order; returns [critic loss, actor loss, temperature loss, alpha, entropy,
        mean Q1] as one detached tensor (read on the host only at a metrics row)."""
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            next_state_actions, next_state_log_pi, _ = self.actor.get_action(next_obs, self.generator)
            qf1_next_target, qf2_next_target = self.qf_target(next_obs, next_state_actions)
            min_qf_next_target = torch.min(qf1_next_target, qf2_next_target) - alpha * next_state_log_pi
            next_q_value = reward + (1 - terminated) * gamma * min_qf_next_target
        qf1_a_values, qf2_a_values = self.qf(obs, action)
        qf_loss = F.mse_loss(qf1_a_values, next_q_value) + F.mse_loss(qf2_a_values, next_q_value)
        self.q_optimizer.zero_grad()
        qf_loss.backward()
        self.q_optimizer.step()

        # The actor's gradient reaches it through the action alone: the critic's encoding needs none (the heads'
        # own gradients from this backward are cleared by the next critic step's zero_grad).
        pi, log_pi, _ = self.actor.get_action(obs, self.generator)
        with torch.no_grad():
            critic_h = self.qf.encoder(obs)
        qf1_pi, qf2_pi = self.qf.heads(critic_h, pi)
        actor_loss = (alpha * log_pi - torch.min(qf1_pi, qf2_pi)).mean()
        self.actor_optimizer.zero_grad()
        actor_loss.backward()
        self.actor_optimizer.step()

        with torch.no_grad():  # the temperature on a fresh sample of the updated actor
            _, log_pi_now, _ = self.actor.get_action(obs, self.generator)
        alpha_loss = (-self.log_alpha.exp() * (log_pi_now + self.cfg["target_entropy"])).mean()
        self.a_optimizer.zero_grad()
        alpha_loss.backward()
        self.a_optimizer.step()

        with torch.no_grad():  # target <- (1 - tau) target + tau online, encoder included
            targets, online = list(self.qf_target.parameters()), list(self.qf.parameters())
            torch._foreach_mul_(targets, 1 - self.cfg["tau"])
            torch._foreach_add_(targets, online, alpha=self.cfg["tau"])
        return torch.stack([qf_loss, actor_loss, alpha_loss, alpha, -log_pi.mean(), qf1_a_values.mean()]).detach()

    def parameters_finite(self) -> bool:
        return all(bool(torch.isfinite(p).all()) for m in (self.actor, self.qf) for p in m.parameters())

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "qf": self.qf.state_dict(), "qf_target": self.qf_target.state_dict(),
                "log_alpha": self.log_alpha.detach().cpu(), "q_optimizer": self.q_optimizer.state_dict(),
                "actor_optimizer": self.actor_optimizer.state_dict(), "a_optimizer": self.a_optimizer.state_dict(),
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.qf.load_state_dict(state["qf"])
        self.qf_target.load_state_dict(state["qf_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.q_optimizer.load_state_dict(state["q_optimizer"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.a_optimizer.load_state_dict(state["a_optimizer"])
        self.generator.set_state(state["generator"])


# ----------------------------------------------------------------------------------------- the run folder


def write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_checkpoint(folder: Path, env_steps: int, state: dict, keep: int) -> Path:
    """checkpoints/step-<12 digits>.pt, written to a temporary file and renamed; the newest `keep` are kept."""
    path = folder / f"step-{env_steps:012d}.pt"
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        torch.save(state, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    for old in sorted(folder.glob("step-*.pt"))[:-keep]:
        old.unlink()
    return path


def newest_checkpoint(folder: Path) -> tuple[Path, dict]:
    """The newest checkpoint that loads (those that do not are named on stderr and skipped)."""
    for stale in folder.glob("step-*.pt.tmp-*"):  # a write that a killed process left
        stale.unlink()
    failures = []
    for path in sorted(folder.glob("step-*.pt"), reverse=True):
        try:
            # A checkpoint holds tensors, numbers, strings and dicts only; torch 1.13's weights-only loader cannot
            # read a Python float, so there it loads with the full unpickler (load only checkpoints of your own).
            state = torch.load(path, map_location="cpu", weights_only=int(torch.__version__.split(".")[0]) >= 2)
            if not isinstance(state, dict) or state.get("format") != RUN_FORMAT:
                raise ValueError(f"not a checkpoint of this script (format {RUN_FORMAT})")
            for name in failures:
                print(f"sac_hexnav.py: warning: {name}; resuming from {path}", file=sys.stderr)
            return path, state
        except Exception as e:  # a damaged file: an older one may still load
            failures.append(f"{path} does not load ({type(e).__name__}: {e})")
    raise RunError(f"{folder} holds no checkpoint that loads" + "".join("\n  " + f for f in failures))


def lock_run_folder(run: Path):
    """An exclusive lock on RUN/.lock for the life of the process: two trainings in one folder would mix."""
    f = open(run / ".lock", "w")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise RunError(f"{run}: another process trains in this run folder") from None
    return f


def new_run_folder(cfg: dict) -> Path:
    run = Path(cfg["run"])
    if run.exists() and not run.is_dir():
        raise RunError(f"--run {run}: exists and is not a folder")
    if any((run / name).exists() for name in ("config.json", "metrics.csv", "checkpoints")):
        raise RunError(f"--run {run} holds a run already: continue it with --resume {run}, or choose another folder")
    (run / "checkpoints").mkdir(parents=True, exist_ok=True)
    return run


def resumed_settings(argv_cfg: dict, given: set[str]) -> dict:
    """RUN/config.json's settings, with --steps and the flags that change no learning (--threads, --no-progress)."""
    run = Path(argv_cfg["resume"])
    allowed = {"resume", "steps", "threads", "no_progress"}
    extra = sorted(given - allowed)
    if extra:
        flags = ", ".join("--" + k.replace("_", "-") for k in extra)
        raise UsageError(f"--resume {run} continues with the settings of {run}/config.json: {flags} cannot be given "
                         "(only --steps, --threads, --no-progress)")
    try:
        with open(run / "config.json") as f:
            cfg = json.load(f)
    except FileNotFoundError:
        raise RunError(f"--resume {run}: no config.json (not a run folder of sac_hexnav.py)") from None
    except (OSError, ValueError) as e:
        raise RunError(f"--resume {run}: config.json does not read ({e})") from None
    if not isinstance(cfg, dict) or cfg.get("format") != RUN_FORMAT:
        raise RunError(f"--resume {run}: config.json is not one of sac_hexnav.py (format {RUN_FORMAT})")
    for k in ("steps", "threads", "no_progress"):
        if k in given:
            cfg[k] = argv_cfg[k]
    cfg["run"] = str(run)
    return cfg


def trim_metrics(path: Path, env_steps: int) -> None:
    """metrics.csv as it was at the checkpoint: the header and the whole rows up to `env_steps` (rows logged past it
    are logged again)."""
    header = ",".join(METRIC_COLUMNS)
    kept = [header]
    if path.exists():
        for line in path.read_text().splitlines()[1:]:
            cells = line.split(",")
            if len(cells) == len(METRIC_COLUMNS) and cells[0].isdigit() and int(cells[0]) <= env_steps:
                kept.append(line)
    write_atomically(path, "\n".join(kept) + "\n")


# ------------------------------------------------------------------------------------------- training


class Interval:
    """Sums over one metrics interval: episode counts and losses on the training device (no host read a step)."""

    def __init__(self, device: torch.device, stats: dict):
        # episodes finished, successes, collisions, timeouts, the sum of their lengths
        self.episodes = torch.zeros(5, dtype=torch.int64, device=device)
        # sums of the updates' critic, actor and temperature losses, alpha, entropy and mean Q1
        self.losses = torch.zeros(6, dtype=torch.float64, device=device)
        self.env_steps = self.updates = 0
        self.seconds_before = 0.0  # of this interval before a checkpoint that a resume continues
        self.started = time.perf_counter()
        self.resets_before, self.fresh_before = stats["resets"], stats["fresh_resets"]

    def seconds(self) -> float:
        return self.seconds_before + time.perf_counter() - self.started

    def state_dict(self) -> dict:
        return {"episodes": self.episodes.cpu(), "losses": self.losses.cpu(), "env_steps": self.env_steps,
                "updates": self.updates, "seconds": self.seconds()}

    def load_state_dict(self, state: dict) -> None:
        self.episodes.copy_(state["episodes"])
        self.losses.copy_(state["losses"])
        self.env_steps, self.updates, self.seconds_before = state["env_steps"], state["updates"], state["seconds"]


# The columns this script computes (those of `hexnav train`; dropped_triangles only where hexnav.plots lists it).
COMPUTED_COLUMNS = {"env_steps", "wall_seconds", "env_steps_per_s", "updates_per_s", "curriculum_mean", "success_rate",
                    "collision_rate", "timeout_rate", "episode_length", "critic_loss", "actor_loss",
                    "temperature_loss", "alpha", "entropy", "q1", "discount", "fresh_fraction", "replay_bytes",
                    "updates", "dropped_triangles"}


def metrics_line(values: dict) -> str:
    """One metrics.csv row, in METRIC_COLUMNS' order, formatted as `hexnav train` writes them."""
    def cell(name):
        v = values[name]
        if name in ("env_steps", "replay_bytes", "updates"):
            return "%d" % v
        return "%.3f" % v if name == "wall_seconds" else "%.6g" % v

    return ",".join(cell(name) for name in METRIC_COLUMNS) + "\n"


def train(cfg: dict, resume: bool) -> dict:
    unknown = [c for c in METRIC_COLUMNS if c not in COMPUTED_COLUMNS]
    if unknown:
        raise RunError(f"hexnav.plots lists metrics.csv columns that this script does not compute: {unknown}")
    if cfg["threads"] > 0:
        torch.set_num_threads(cfg["threads"])
    torch.manual_seed(cfg["seed"])
    env = make_env(cfg)  # checks the env's settings before anything is written
    buffers = env.batch_env.buffers()
    # The env's output buffers as torch tensors over its memory, rewritten in place by every step.
    out = {name: as_torch(a) for name, a in buffers.items() if not name.startswith("state/")}
    obs = {name[len("obs/"):]: t for name, t in out.items() if name.startswith("obs/")}
    device = obs["nav"].device  # the env's own device (cuda:<index>)
    agent = Sac(cfg, device)
    action_generator = torch.Generator().manual_seed(derived_seed(cfg, 2))  # the warm-up's uniform actions (CPU)
    replay_generator = torch.Generator(device=device).manual_seed(derived_seed(cfg, 3))
    run = Path(cfg["run"])
    checkpoints = run / "checkpoints"
    lock = lock_run_folder(run) if resume else None
    env_steps = updates = 0
    carried, wall_before, episode_seed = 0.0, 0.0, cfg["seed"]
    saved, last_checkpoint = None, "none"
    if resume:
        path, saved = newest_checkpoint(checkpoints)
        if cfg["steps"] <= saved["env_steps"]:
            raise UsageError(f"--steps {cfg['steps']} is not past the {saved['env_steps']} environment steps of "
                             f"{path}: give more steps to train further")
        agent.load_state_dict(saved["agent"])
        action_generator.set_state(saved["action_generator"])
        replay_generator.set_state(saved["replay_generator"])
        env_steps, updates = saved["env_steps"], saved["updates"]
        carried, wall_before = saved["carried"], saved["wall_seconds"]
        # A fresh env cannot continue the saved one's episodes: new ones, from a seed of the run's and the step's.
        episode_seed = (cfg["seed"] + 0x9E3779B97F4A7C15 * env_steps) % 2**64
        last_checkpoint = str(path)
        trim_metrics(run / "metrics.csv", env_steps)
    else:
        run = new_run_folder(cfg)
        lock = lock_run_folder(run)
    # the settings (a resume's: with its --steps, as `hexnav train` writes them)
    write_atomically(run / "config.json", json.dumps({**cfg, "format": RUN_FORMAT, "encoder": "python-set-mean"},
                                                     indent=2) + "\n")
    if not resume:
        write_atomically(run / "metrics.csv", ",".join(METRIC_COLUMNS) + "\n")
    env.reset(seed=episode_seed)
    replay = Replay(cfg["replay"], cfg["envs"], device, env)
    interval = Interval(device, env.stats())
    if saved is not None:
        interval.load_state_dict(saved["interval"])
    episode_length = torch.zeros(cfg["envs"], dtype=torch.int64, device=device)
    B = cfg["envs"]
    stop = []  # the signals received: the first stops the loop after its step, a second at once

    def on_stop_signal(signum, frame):
        if stop:
            raise KeyboardInterrupt
        stop.append(signum)

    handlers = {s: signal.signal(s, on_stop_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    run_start = time.perf_counter()
    steps_at_start, first_update = env_steps, None  # (time, env steps) of this process's first update

    def discount() -> float:
        f = min(1.0, env_steps / cfg["discount_steps"])
        return cfg["discount_start"] + (cfg["discount_end"] - cfg["discount_start"]) * f

    def due(every: int) -> bool:  # did this vector step cross a multiple of `every`?
        return env_steps // every != (env_steps - B) // every

    def check_finite() -> None:
        if not (bool(torch.isfinite(interval.losses).all()) and agent.parameters_finite()):
            raise RunError(f"training diverged: a loss or parameter was not finite by environment step {env_steps} "
                           f"(update {updates}); the last good checkpoint is {last_checkpoint}")

    try:
        while env_steps < cfg["steps"] and not stop:
            # ALGO LOGIC: the actions, uniform until learning starts, then the policy's samples
            if env_steps < cfg["learning_starts"]:
                actions = (torch.rand((B, ACTION_DIM), generator=action_generator) * 2 - 1).to(device)
            else:
                actions = agent.act(obs).contiguous()
            map_id, x, g = (copy_of_state(buffers["state/" + k]) for k in ("map_id", "position", "goal"))

            # TRY NOT TO MODIFY: step every environment; the buffers in `out` now hold the step's results
            try:
                env.step(actions)
            except hexnav.Error:
                if bool(torch.isfinite(actions).all()):
                    raise
                raise RunError(f"training diverged: the actor's actions are not finite at environment step "
                               f"{env_steps}; the last good checkpoint is {last_checkpoint}") from None
            outcome = out["outcome"].to(torch.int64)  # 0 running, 1 success, 2 collision, 3 timeout
            done = outcome != 0
            # x' of an episode that ended is its final state (info["final_state"]["position"]); the env's state
            # holds the next episode's start already
            x2 = torch.where(done.unsqueeze(1), out["final/position"], copy_of_state(buffers["state/position"]))
            replay.add(host_int32(map_id), map_id=map_id, x=x, g=g, a=actions, r=out["reward"], x2=x2,
                       terminated=out["terminated"].to(torch.float32))
            episode_length += 1
            interval.episodes += torch.stack([done.sum(), (outcome == 1).sum(), (outcome == 2).sum(),
                                              (outcome == 3).sum(), (episode_length * done).sum()])
            episode_length.masked_fill_(done, 0)
            env_steps += B
            interval.env_steps += B

            # ALGO LOGIC: training, updates_per_transition * B updates a vector step once learning has started
            if len(replay) >= max(cfg["learning_starts"], cfg["batch"]) and env_steps >= cfg["learning_starts"]:
                carried += cfg["updates_per_transition"] * B
                n, carried = int(math.floor(carried)), carried - math.floor(carried)
                gamma = discount()
                for _ in range(n):
                    data = replay.sample(cfg["batch"], replay_generator)
                    s, s2 = observe(env, data["map_id"], data["x"], data["x2"], data["g"])
                    interval.losses += agent.update(s, data["a"], data["r"], s2, data["terminated"], gamma).double()
                if first_update is None and n:
                    first_update = (time.perf_counter(), env_steps)
                updates += n
                interval.updates += n

            # metrics and checkpoints, as `hexnav train`: at their intervals and at the end
            last = env_steps >= cfg["steps"] or bool(stop)
            if due(cfg["log_every"]) or due(cfg["checkpoint_every"]) or last:
                check_finite()
            if due(cfg["log_every"]) or last:
                stats, seconds = env.stats(), max(interval.seconds(), 1e-9)
                counts, losses = interval.episodes.cpu().tolist(), interval.losses.cpu().tolist()
                episodes, resets = max(1, counts[0]), stats["resets"] - interval.resets_before
                mean_loss = [v / interval.updates if interval.updates else math.nan for v in losses]
                row = dict(zip(("critic_loss", "actor_loss", "temperature_loss", "alpha", "entropy", "q1"), mean_loss))
                row.update(env_steps=env_steps, wall_seconds=wall_before + time.perf_counter() - run_start,
                           env_steps_per_s=interval.env_steps / seconds, updates_per_s=interval.updates / seconds,
                           curriculum_mean=env.curriculum()["mean"], success_rate=counts[1] / episodes,
                           collision_rate=counts[2] / episodes, timeout_rate=counts[3] / episodes,
                           episode_length=counts[4] / episodes, discount=discount(),
                           fresh_fraction=(stats["fresh_resets"] - interval.fresh_before) / resets if resets else 0.0,
                           replay_bytes=replay.nbytes(), updates=updates,
                           dropped_triangles=0.0 if interval.updates else math.nan)  # the means keep every triangle
                with open(run / "metrics.csv", "a") as f:
                    f.write(metrics_line(row))
                if not cfg["no_progress"]:
                    print(f"[{env_steps}/{cfg['steps']}] {row['env_steps_per_s']:.0f} env-steps/s, curriculum "
                          f"{row['curriculum_mean']:.3f}, success {row['success_rate']:.3f}, critic loss "
                          f"{row['critic_loss']:.4g}, alpha {row['alpha']:.3g}", flush=True)
                interval = Interval(device, stats)
            if due(cfg["checkpoint_every"]) or last:
                state = {"format": RUN_FORMAT, "config": cfg, "env_steps": env_steps, "updates": updates,
                         "carried": carried, "wall_seconds": wall_before + time.perf_counter() - run_start,
                         "agent": agent.state_dict(), "action_generator": action_generator.get_state(),
                         "replay_generator": replay_generator.get_state(), "interval": interval.state_dict()}
                last_checkpoint = str(save_checkpoint(checkpoints, env_steps, state, cfg["keep_checkpoints"]))
    finally:
        for s, handler in handlers.items():
            signal.signal(s, handler)
        for pinned in replay.pinned:
            if pinned is not None:
                env.batch_env.unpin_maps(pinned)
        lock.close()
    if device.type == "cuda":
        torch.cuda.synchronize()
    seconds = time.perf_counter() - run_start
    throughput = {
        "env_steps": env_steps, "updates": updates, "env_steps_this_process": env_steps - steps_at_start,
        "seconds": seconds, "env_steps_per_s": (env_steps - steps_at_start) / max(seconds, 1e-9),
        # from this process's first update on: the rate of acting, stepping and learning together
        "env_steps_per_s_learning": None if first_update is None else
        (env_steps - first_update[1]) / max(time.perf_counter() - first_update[0], 1e-9),
        "envs": B, "batch": cfg["batch"], "updates_per_transition": cfg["updates_per_transition"],
        "size": cfg["size"], "device": cfg["device"], "torch": torch.__version__,
        "device_name": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
        "stopped_by_signal": bool(stop), "last_checkpoint": last_checkpoint,
    }
    write_atomically(run / "throughput.json", json.dumps(throughput, indent=2) + "\n")
    return throughput


def main(argv: list[str] | None = None) -> int:
    try:
        cfg, given = parse_settings(sys.argv[1:] if argv is None else argv)
        if cfg["resume"] is not None:
            cfg = resumed_settings(cfg, given)
        elif cfg["run"] is None:
            raise UsageError("--run DIR (a new run folder) or --resume RUN is needed")
        cfg.pop("resume", None)
        check_settings(cfg)
        choose_device(cfg)
        resume = "resume" in given
        result = train(cfg, resume)
    except UsageError as e:
        print(f"sac_hexnav.py: error: {e}", file=sys.stderr)
        return 2
    except (RunError, OSError) as e:
        print(f"sac_hexnav.py: error: {e}", file=sys.stderr)
        return 1
    print(f"trained for {result['env_steps']} environment steps ({result['updates']} updates) in "
          f"{result['seconds']:.1f} s: {result['env_steps_per_s']:.0f} env-steps/s on {result['device_name']}; "
          f"run folder {cfg['run']}")
    if result["stopped_by_signal"]:  # as `hexnav train`
        print(f"stopped by a signal at {result['env_steps']} environment steps; checkpoint {result['last_checkpoint']} "
              f"written: continue with --resume {cfg['run']}", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
