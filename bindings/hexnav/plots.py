#!/usr/bin/env python3
"""hexnav's figures, in matplotlib (Agg), one style: training curves, evaluations, comparisons.

    python3 -m hexnav.plots train RUN [RUN ...] [-o OUT.png] [--label L ...] [--band minmax|std]
    python3 -m hexnav.plots eval DIR
    python3 -m hexnav.plots compare RUN [RUN ...] [-o OUT.png] [--label L ...] [--band minmax|std] [--table]

The module needs neither the compiled extension hexnav._hexnav nor anything
of the package that does (only matplotlib and NumPy, imported when a figure
is drawn; the Table 1 formulas need neither), so it also runs as a script
from a source tree: python3 bindings/hexnav/plots.py ...

train    One figure of training curves from each RUN/metrics.csv (the columns
         of runtime/learn/trainer.cpp's kMetricColumns, METRIC_COLUMNS here):
         curriculum mean and training success rate, critic, actor and
         temperature (alpha) losses,
         alpha, environment steps/s and updates/s, against environment steps.
         Runs of one label (the encoder of RUN/config.json, or --label) are one
         line, their mean over seeds, and a band, min-max (default) or mean
         +- one standard deviation, over the environment steps every run of
         the label reached (runs logged at other steps are linearly
         interpolated onto the union of their steps). Default output:
         RUN/training.png for one run, else ./training.png (hexnav train
         draws RUN/curves.png with -o).
eval     DIR/eval.json -> eval.png, averages.png, families.png, and
         DIR/sweep.json -> sweep.png, sweep-averages.png (the hexnav-eval/1
         files of `hexnav eval` and `hexnav sweep`; what samples/plot_eval.py
         drew, which now calls this). DIR may also name the JSON file.
compare  The curriculum mean of several runs or labels on one axis (aggregated
         as for train). Default output ./compare.png. --table also prints the
         paper's Table 1 rows as markdown: per label, the mean +- standard
         deviation over its runs of the curriculum mean's and the training
         success rate's AUC and asymptote (auc and asymptote below; the
         formulas of perf/training_table.py, which imports them from here).
         With --table the table is stdout and the file written goes to stderr.

Figures are written atomically (a temporary file, then os.replace); the
files written are printed on one line. A run or file that cannot be read
(no metrics.csv, an empty one, a missing column, a file that is no
hexnav-eval/1) is named on stderr with what is wrong, exit status 1.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

# runtime/learn/trainer.cpp's kMetricColumns: the header of metrics.csv.
METRIC_COLUMNS = (
    "env_steps", "wall_seconds", "env_steps_per_s", "updates_per_s", "curriculum_mean", "success_rate",
    "collision_rate", "timeout_rate", "episode_length", "critic_loss", "actor_loss", "temperature_loss", "alpha",
    "entropy", "q1", "discount", "fresh_fraction", "replay_bytes", "updates", "dropped_triangles",
)
# The columns every figure of a run needs (those of the trainer's curves.png).
REQUIRED_COLUMNS = ("env_steps", "curriculum_mean", "success_rate")

# ----------------------------------------------------------------- the style
# One style for every figure (that of the evaluation figures): PNGs at 130
# dpi cropped tight, panels about 4.2 x 3.3 inches, matplotlib's default
# colour cycle for learned labels, references dashed grey, light grids,
# bands of the spread over runs at alpha 0.2, small suptitles and legends.
DPI = 130
PANEL_SIZE = (4.2, 3.3)
GRID_ALPHA = 0.3
BAND_ALPHA = 0.2
TITLE_SIZE = 10
LEGEND_SIZE = 8
SPLIT_TITLES = {"id-seen": "ID-Seen", "id-unseen": "ID-Unseen", "ood": "OOD"}
REFERENCE_STYLE = {"straight": ("#555555", "--"), "random": ("#999999", ":")}


class PlotError(Exception):
    """A user's error: an input that cannot be read or drawn (its message names the file and the fault)."""


def new_figure(rows, cols, figsize, **subplots):
    """A figure and its axes[row][col], not registered with pyplot (no global state, no backend switch)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    axes = fig.subplots(rows, cols, squeeze=False, **subplots)
    return fig, axes


def colour_cycle():
    import matplotlib

    return matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]


def colormap(name):
    import matplotlib

    try:
        return matplotlib.colormaps[name]
    except AttributeError:  # matplotlib < 3.5
        from matplotlib import cm

        return cm.get_cmap(name)


def save(fig, path):
    """Writes fig as a PNG at `path` atomically: a temporary file beside it, then os.replace."""
    path = str(path)
    tmp = "%s.%d.tmp.png" % (path, os.getpid())
    try:
        fig.savefig(tmp, dpi=DPI, bbox_inches="tight", format="png")
        os.replace(tmp, path)
    except BaseException:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise
    return path


# ------------------------------------------------------ Table 1's formulas
# The paper's Table 1 (appendix C.4, DESIGN section 5), used by compare
# --table and perf/training_table.py.


def read_curve(metrics: Path, column: str) -> list[tuple[float, float]]:
    """(env_steps, value) of every row of metrics.csv where value is a number."""
    rows = []
    with Path(metrics).open(newline="") as f:
        for r in csv.DictReader(f):
            if column not in r:
                raise PlotError(f"{metrics}: no column {column!r}")
            try:
                step, value = float(r["env_steps"]), float(r[column])
            except (TypeError, ValueError):  # TypeError: a short (cut off) row
                continue
            if math.isfinite(value):
                rows.append((step, value))
    return rows


def auc(curve: list[tuple[float, float]], start_value: float | None) -> float:
    """Trapezoid area under value(steps) divided by the last step: in [0, 1] for values in [0, 1].

    start_value: the value at step 0 (the curriculum starts at 0); None starts
    at the first logged row.
    """
    if not curve:
        return float("nan")
    points = ([(0.0, start_value)] if start_value is not None and curve[0][0] > 0 else []) + curve
    if len(points) == 1 or points[-1][0] <= points[0][0]:
        return points[-1][1]
    area = sum((s1 - s0) * (v0 + v1) / 2 for (s0, v0), (s1, v1) in zip(points, points[1:]))
    return area / (points[-1][0] - points[0][0])


def asymptote(curve: list[tuple[float, float]], fraction: float = 0.1) -> float:
    """Mean of the values logged in the last `fraction` of the steps (at least the last row)."""
    if not curve:
        return float("nan")
    last = curve[-1][0]
    tail = [v for s, v in curve if s >= (1 - fraction) * last] or [curve[-1][1]]
    return sum(tail) / len(tail)


def table_metrics(metrics: Path) -> dict[str, float]:
    """One run's Table 1 numbers from its metrics.csv: steps, AUC and asymptote of curriculum and success."""
    curriculum = read_curve(metrics, "curriculum_mean")
    success = read_curve(metrics, "success_rate")
    return {
        "env_steps": curriculum[-1][0] if curriculum else 0.0,
        "curriculum_auc": auc(curriculum, 0.0),  # the curriculum starts at difficulty 0
        "curriculum_asymptote": asymptote(curriculum),
        "success_auc": auc(success, None),
        "success_asymptote": asymptote(success),
    }


TABLE_COLUMNS = (("curriculum_auc", "curriculum AUC"), ("curriculum_asymptote", "curriculum asymptote"),
                 ("success_auc", "success AUC"), ("success_asymptote", "success asymptote"))


# --------------------------------------------------------------- the runs


@dataclass
class Run:
    """One training run: its metrics.csv's columns (NaN where a cell is empty or no number) and its label."""

    folder: Path
    metrics: Path
    label: str
    config: dict = field(default_factory=dict)
    columns: dict = field(default_factory=dict)  # name -> list of floats, one per row

    def curve(self, column: str) -> list[tuple[float, float]]:
        """(env_steps, value) of the rows where value is finite, by steps (the last row of a repeated step)."""
        values = self.columns.get(column)
        if values is None:
            return []
        points = {}
        for s, v in zip(self.columns["env_steps"], values):
            if math.isfinite(s) and math.isfinite(v):
                points[s] = v
        return sorted(points.items())


def _number(cell: str) -> float:
    try:
        return float(cell)  # "nan" and "-nan" (printf's) included
    except ValueError:
        return float("nan")


def read_run(path, label: str | None = None, required=REQUIRED_COLUMNS) -> Run:
    """A run folder (or its metrics.csv) and its config.json where there is one.

    Raises PlotError naming the file where the folder or metrics.csv is
    missing, metrics.csv is empty or holds no rows, or lacks a column of
    `required`. The label: `label`, else config.json's "encoder", else the
    folder's name."""
    path = Path(path)
    if path.is_dir():
        folder, metrics = path, path / "metrics.csv"
    elif path.is_file():
        folder, metrics = path.parent, path
    else:
        raise PlotError(f"{path}: no such run folder")
    if not metrics.is_file():
        raise PlotError(f"{folder}: no metrics.csv (is it a hexnav train run folder?)")
    config = {}
    config_path = folder / "config.json"
    if config_path.is_file():
        try:
            with config_path.open() as f:
                config = json.load(f)
        except (OSError, ValueError) as e:
            raise PlotError(f"{config_path}: not readable JSON ({e})") from None
        if not isinstance(config, dict):
            raise PlotError(f"{config_path}: not a JSON object")
    try:
        with metrics.open(newline="") as f:
            table = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise PlotError(f"{metrics}: cannot read ({e})") from None
    if not table or not any(cell.strip() for cell in table[0]):
        raise PlotError(f"{metrics}: empty (no header; expected {','.join(METRIC_COLUMNS[:3])},...)")
    header = [cell.strip() for cell in table[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise PlotError(f"{metrics}: no column {', '.join(repr(c) for c in missing)} (header: {','.join(header)})")
    rows = [r for r in table[1:] if len(r) == len(header)]
    skipped = sum(1 for r in table[1:] if r and len(r) != len(header))
    if skipped:
        sys.stderr.write(f"{metrics}: skipped {skipped} row(s) of another field count than the header's\n")
    columns = {name: [_number(r[i]) for r in rows] for i, name in enumerate(header)}
    if not any(math.isfinite(s) for s in columns["env_steps"]):
        raise PlotError(f"{metrics}: no rows (only the header: the run has not logged yet)")
    if label is None:
        encoder = config.get("encoder")
        label = encoder if isinstance(encoder, str) and encoder else folder.name
    return Run(folder=folder, metrics=metrics, label=label, config=config, columns=columns)


def read_runs(paths, labels=None) -> list[Run]:
    """read_run of each path; labels: None, one label for all, or one per path."""
    labels = list(labels or [])
    if labels and len(labels) not in (1, len(paths)):
        raise PlotError(f"--label given {len(labels)} times for {len(paths)} runs (give it once, or once per run)")
    if len(labels) == 1:
        labels = labels * len(paths)
    runs = [read_run(p, labels[i] if labels else None) for i, p in enumerate(paths)]
    warn_mixed_settings(runs)
    return runs


# Settings that may differ between the seeds of one label.
_PER_SEED_SETTINGS = {"seed", "out", "progress", "num_threads", "device", "steps", "checkpoint_every",
                      "keep_checkpoints", "cuda_graph", "log_every"}


def warn_mixed_settings(runs: list[Run]) -> None:
    """Says on stderr where runs aggregated under one label differ in a setting other than the seed's."""
    for label, group in group_by_label(runs).items():
        configs = [r.config for r in group if r.config]
        if len(configs) < 2:
            continue
        keys = sorted({k for c in configs for k in c} - _PER_SEED_SETTINGS)
        differ = [k for k in keys if any(c.get(k) != configs[0].get(k) for c in configs[1:])]
        if differ:
            sys.stderr.write(f"hexnav.plots: the runs labelled {label!r} differ in {', '.join(differ)} "
                             f"(aggregated as one label; give --label per run to separate them)\n")


def group_by_label(runs: list[Run]) -> dict[str, list[Run]]:
    """The runs by label, labels in the order of their first run."""
    groups: dict[str, list[Run]] = {}
    for r in runs:
        groups.setdefault(r.label, []).append(r)
    return groups


@dataclass
class Series:
    """A label's curve: the mean over its runs and the band (low, high) at each of x."""

    label: str
    runs: int
    x: list
    mean: list
    low: list
    high: list


def aggregate(curves: list[list[tuple[float, float]]], band: str = "minmax"):
    """Mean and band over curves [(step, value), ...] (each sorted by step, finite values).

    The steps: the union of the curves' steps within the range every curve
    covers (the common steps where all logged at the same steps); each curve
    is linearly interpolated there. band "minmax": the minimum and maximum
    over curves; "std": mean -+ the sample standard deviation (0 for one
    curve). Returns (x, mean, low, high, n), or None where some curve is
    empty or the curves share no step range."""
    import numpy as np

    if band not in ("minmax", "std"):
        raise ValueError(f"band {band!r} (expected minmax or std)")
    if not curves or any(not c for c in curves):
        return None
    first = max(c[0][0] for c in curves)
    last = min(c[-1][0] for c in curves)
    if first > last:
        return None
    x = np.array(sorted({s for c in curves for s, _ in c if first <= s <= last}), dtype=float)
    ys = np.array([np.interp(x, [s for s, _ in c], [v for _, v in c]) for c in curves])
    mean = ys.mean(axis=0)
    if band == "minmax":
        low, high = ys.min(axis=0), ys.max(axis=0)
    else:
        std = ys.std(axis=0, ddof=1) if len(curves) > 1 else np.zeros_like(mean)
        low, high = mean - std, mean + std
    return x, mean, low, high, len(curves)


def label_series(runs: list[Run], column: str, band: str = "minmax") -> list[Series]:
    """One Series per label (in order) of `column` over environment steps; labels none of whose runs
    has a value of the column are left out, and so are the runs of a label without one."""
    out = []
    for label, group in group_by_label(runs).items():
        curves = [c for c in (r.curve(column) for r in group) if c]
        agg = aggregate(curves, band) if curves else None
        if agg is None:
            if len(curves) > 1:
                sys.stderr.write(f"hexnav.plots: the runs labelled {label!r} share no range of environment steps "
                                 f"with values of {column}; left out of its panel\n")
            continue
        x, mean, low, high, n = agg
        out.append(Series(label, n, list(x), list(mean), list(low), list(high)))
    return out


# ------------------------------------------------------------- training


# (column, panel title, y range or None, y scale)
TRAIN_PANELS = (
    ("curriculum_mean", "curriculum mean", (-0.02, 1.02), "linear"),
    ("success_rate", "training success rate", (-0.02, 1.02), "linear"),
    ("critic_loss", "critic loss", None, "linear"),
    ("actor_loss", "actor loss", None, "linear"),
    ("temperature_loss", "temperature (alpha) loss", None, "linear"),
    ("alpha", "alpha (entropy temperature)", None, "log"),
    ("env_steps_per_s", "environment steps / s", None, "linear"),
    ("updates_per_s", "updates / s", None, "linear"),
)
BAND_NAMES = {"minmax": "min-max over seeds", "std": "mean ± one std over seeds"}


def legend_name(s: Series) -> str:
    return s.label if s.runs <= 1 else "%s (%d runs)" % (s.label, s.runs)


def draw_series(ax, s: Series, colour, band=True):
    ax.plot(s.x, s.mean, "-", color=colour, lw=1.8, label=legend_name(s))
    if band and s.runs > 1:
        ax.fill_between(s.x, s.low, s.high, color=colour, alpha=BAND_ALPHA, lw=0)


def label_colours(runs: list[Run]) -> dict[str, str]:
    colours = colour_cycle()
    return {label: colours[i % len(colours)] for i, label in enumerate(group_by_label(runs))}


def describe(runs: list[Run]) -> str:
    if len(runs) == 1:
        r = runs[0]
        c = r.config
        what = r.label + (" (%s)" % c["size"] if isinstance(c.get("size"), str) else "")
        if "seed" in c:
            what += ", seed %s" % c["seed"]
        return "%s: %s" % (what, r.folder)
    labels = group_by_label(runs)
    return "%d runs, %d label%s" % (len(runs), len(labels), "" if len(labels) == 1 else "s")


def train_figure(runs: list[Run], out, band: str = "minmax") -> str:
    """The training curves of `runs` as panels of one figure at `out`; returns the path written."""
    colour_of = label_colours(runs)
    cols = 4
    rows = (len(TRAIN_PANELS) + cols - 1) // cols
    fig, axes = new_figure(rows, cols, (PANEL_SIZE[0] * cols, PANEL_SIZE[1] * rows), sharex=True)
    for k, (column, title, ylim, scale) in enumerate(TRAIN_PANELS):
        ax = axes[k // cols][k % cols]
        series = label_series(runs, column, band)
        for s in series:
            draw_series(ax, s, colour_of[s.label])
        if not series:
            missing = all(column not in r.columns for r in runs)
            ax.text(0.5, 0.5, "no column %s" % column if missing else "no values yet", transform=ax.transAxes,
                    ha="center", va="center", color="#777777")
        elif scale == "log" and all(v > 0 for s in series for v in s.low):
            ax.set_yscale("log")
        if ylim:
            ax.set_ylim(*ylim)
        ax.set_title(title, fontsize=TITLE_SIZE)
        ax.grid(alpha=GRID_ALPHA)
        if k // cols == rows - 1:
            ax.set_xlabel("environment steps")
    axes[0][0].legend(loc="upper left", fontsize=LEGEND_SIZE)
    several = any(len(g) > 1 for g in group_by_label(runs).values())
    fig.suptitle("Training curves, %s%s" % (describe(runs), "; band: " + BAND_NAMES[band] if several else ""),
                 fontsize=TITLE_SIZE)
    return save(fig, out)


# ------------------------------------------------------------- comparison


def compare_figure(runs: list[Run], out, band: str = "minmax") -> str:
    """The curriculum mean of every label on one axis at `out`; returns the path written."""
    colour_of = label_colours(runs)
    fig, axes = new_figure(1, 1, (PANEL_SIZE[0] * 1.6, PANEL_SIZE[1] * 1.3))
    ax = axes[0][0]
    for s in label_series(runs, "curriculum_mean", band):
        draw_series(ax, s, colour_of[s.label])
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("curriculum mean")
    ax.grid(alpha=GRID_ALPHA)
    ax.legend(loc="upper left", fontsize=LEGEND_SIZE)
    several = any(len(g) > 1 for g in group_by_label(runs).values())
    fig.suptitle("Curriculum mean over environment steps%s" % ("; band: " + BAND_NAMES[band] if several else ""),
                 fontsize=TITLE_SIZE)
    return save(fig, out)


def mean_std(values):
    """Mean and sample standard deviation (None for one value) of the finite values; (nan, None) for none."""
    v = [x for x in values if math.isfinite(x)]
    if not v:
        return float("nan"), None
    mean = sum(v) / len(v)
    if len(v) == 1:
        return mean, None
    return mean, math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1))


def table_rows(runs: list[Run]) -> list[dict]:
    """Per label: runs, the runs' last steps, and (mean, std) over runs of each Table 1 number."""
    out = []
    for label, group in group_by_label(runs).items():
        per_run = [table_metrics(r.metrics) for r in group]
        row = {"label": label, "runs": len(group), "env_steps": [m["env_steps"] for m in per_run]}
        for key, _ in TABLE_COLUMNS:
            row[key] = mean_std([m[key] for m in per_run])
        out.append(row)
    return out


def table_markdown(rows: list[dict]) -> str:
    def cell(ms):
        mean, std = ms
        return "%.3f" % mean if std is None else "%.3f ± %.3f" % (mean, std)

    def steps(values):
        lo, hi = min(values), max(values)
        return "%.0f" % lo if lo == hi else "%.0f-%.0f" % (lo, hi)

    lines = ["| label | runs | env steps | " + " | ".join(name for _, name in TABLE_COLUMNS) + " |",
             "|---|---:|---:|" + "---:|" * len(TABLE_COLUMNS)]
    for r in rows:
        lines.append("| %s | %d | %s | " % (r["label"], r["runs"], steps(r["env_steps"]))
                     + " | ".join(cell(r[key]) for key, _ in TABLE_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------- evaluation
# hexnav-eval/1 (runtime/eval/protocol.cpp's report_json): per label (an
# encoder, or a reference policy), split, difficulty and family, the mean and
# standard deviation over the label's runs.
#
#   eval.png      success rate (top row) and path efficiency (bottom row) against
#                 difficulty, one panel per split; one line per label, the band
#                 the mean +- one standard deviation over its runs (training
#                 seeds); reference policies dashed.
#   averages.png  bars of each label's success and efficiency averaged over the
#                 difficulties, per split, with the spread over runs.
#   families.png  success against difficulty per generator family, one panel per
#                 split (the learned labels only, references dashed).
#
# For a sweep (labels "M=.. K_cell=.."): sweep.png (success and efficiency
# against difficulty, one line per (M, K_cell), per split) and
# sweep-averages.png (average success and efficiency against K_cell, one line
# per M).


def value(v):
    return float("nan") if v is None else float(v)


def series(doc, label, split, metric, family="all"):
    rows = [a for a in doc.get("aggregate", [])
            if a["label"] == label and a["split"] == split and a["family"] == family]
    rows.sort(key=lambda a: a["difficulty"])
    x = [a["difficulty"] for a in rows]
    mean = [value(a[metric]["mean"]) for a in rows]
    std = [value(a[metric]["std"]) for a in rows]
    runs = max([a["runs"] for a in rows], default=0)
    return x, mean, std, runs


def labels_of(doc):
    seen, out = set(), []
    for e in doc["entries"]:
        if e["label"] not in seen:
            seen.add(e["label"])
            out.append((e["label"], e["reference"]))
    return out


def line(ax, doc, label, reference, split, metric, colour, family="all"):
    x, mean, std, runs = series(doc, label, split, metric, family)
    if not x:
        return
    if reference:
        c, ls = REFERENCE_STYLE.get(label, ("#777777", "--"))
        ax.plot(x, mean, ls, color=c, lw=1.5, label=label + " (reference)")
        return
    name = label if runs <= 1 else "%s (%d runs)" % (label, runs)
    ax.plot(x, mean, "-o", color=colour, lw=2, ms=3.5, label=name)
    if runs > 1:
        lo = [m - s if not math.isnan(s) else m for m, s in zip(mean, std)]
        hi = [m + s if not math.isnan(s) else m for m, s in zip(mean, std)]
        ax.fill_between(x, lo, hi, color=colour, alpha=BAND_ALPHA, lw=0)


def eval_figures(doc, out):
    """eval.png, averages.png and (where the rows have families) families.png in `out`; returns their paths."""
    splits = doc["settings"]["splits"]
    labels = labels_of(doc)
    colours = colour_cycle()
    learned = [l for l, r in labels if not r]
    colour_of = {l: colours[i % len(colours)] for i, l in enumerate(learned)}
    n = doc["settings"]["episodes"]
    written = []

    fig, axes = new_figure(2, len(splits), (4.2 * len(splits), 6.6), sharex=True)
    for j, split in enumerate(splits):
        for i, (metric, name) in enumerate([("success_rate", "success rate"), ("efficiency", "path efficiency")]):
            ax = axes[i][j]
            for label, reference in labels:
                line(ax, doc, label, reference, split, metric, colour_of.get(label))
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=GRID_ALPHA)
            if i == 0:
                ax.set_title(SPLIT_TITLES.get(split, split))
            if i == 1:
                ax.set_xlabel("difficulty t")
            if j == 0:
                ax.set_ylabel(name)
    axes[0][0].legend(loc="lower left", fontsize=LEGEND_SIZE)
    fig.suptitle("Success and path efficiency (over successful episodes) by fixed difficulty; %d episodes per point"
                 % n, fontsize=TITLE_SIZE)
    written.append(save(fig, os.path.join(out, "eval.png")))

    averages = doc.get("averages", [])
    fig, axes = new_figure(1, 2, (9.5, 3.6))
    width = 0.8 / max(1, len(labels))
    for k, (metric, name) in enumerate([("success_rate", "mean success rate"), ("efficiency", "mean path efficiency")]):
        ax = axes[0][k]
        for i, (label, reference) in enumerate(labels):
            xs, ys, es = [], [], []
            for j, split in enumerate(splits):
                a = [r for r in averages if r["label"] == label and r["split"] == split]
                if not a:
                    continue
                xs.append(j + (i - (len(labels) - 1) / 2) * width)
                ys.append(value(a[0][metric]["mean"]))
                es.append(value(a[0][metric]["std"]))
            if reference:
                c, _ = REFERENCE_STYLE.get(label, ("#777777", "--"))
                ax.bar(xs, ys, width, color="white", edgecolor=c, hatch="//", label=label + " (reference)")
            else:
                ax.bar(xs, ys, width, yerr=es, capsize=3, color=colour_of[label], label=label)
        ax.set_xticks(range(len(splits)))
        ax.set_xticklabels([SPLIT_TITLES.get(s, s) for s in splits])
        ax.set_ylim(0, 1.05)
        ax.set_ylabel(name)
        ax.grid(axis="y", alpha=GRID_ALPHA)
    axes[0][0].legend(fontsize=LEGEND_SIZE)
    fig.suptitle("Averages over the difficulties (error bars: standard deviation over runs)", fontsize=TITLE_SIZE)
    written.append(save(fig, os.path.join(out, "averages.png")))

    families = {}
    for a in doc.get("aggregate", []):
        if a["family"] != "all":
            families.setdefault(a["split"], [])
            if a["family"] not in families[a["split"]]:
                families[a["split"]].append(a["family"])
    if families:
        fig, axes = new_figure(1, len(splits), (4.2 * len(splits), 3.6), sharey=True)
        fam_colours = colormap("tab10")
        for j, split in enumerate(splits):
            ax = axes[0][j]
            for f, family in enumerate(families.get(split, [])):
                for label, reference in labels:
                    if reference and label != "straight":
                        continue
                    x, mean, _, _ = series(doc, label, split, "success_rate", family)
                    style = "--" if reference else "-"
                    named = label == (learned[0] if learned else "straight")
                    ax.plot(x, mean, style, color=fam_colours(f % 10), lw=1.2 if reference else 1.8,
                            label=family if named else None)
            ax.set_title(SPLIT_TITLES.get(split, split))
            ax.set_xlabel("difficulty t")
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=GRID_ALPHA)
            ax.legend(fontsize=7)
        axes[0][0].set_ylabel("success rate")
        first = learned[0] if learned else "straight"
        fig.suptitle("Success by generator family (%s solid, straight-to-goal dashed)" % first, fontsize=TITLE_SIZE)
        written.append(save(fig, os.path.join(out, "families.png")))
    return written


def sweep_figures(doc, out):
    """sweep.png and sweep-averages.png in `out`; returns their paths."""
    splits = doc["settings"]["splits"]
    entries = [e for e in doc["entries"] if "M" in e]
    configs = []
    for e in entries:
        if (e["M"], e["K_cell"], e["label"]) not in configs:
            configs.append((e["M"], e["K_cell"], e["label"]))
    cmap = colormap("viridis")
    written = []
    fig, axes = new_figure(2, len(splits), (4.2 * len(splits), 6.6), sharex=True)
    for j, split in enumerate(splits):
        for i, metric in enumerate(["success_rate", "efficiency"]):
            ax = axes[i][j]
            for k, (M, K, label) in enumerate(configs):
                x, mean, _, _ = series(doc, label, split, metric)
                ax.plot(x, mean, "-o", ms=3, color=cmap(k / max(1, len(configs) - 1)), label=label)
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=GRID_ALPHA)
            if i == 0:
                ax.set_title(SPLIT_TITLES.get(split, split))
            else:
                ax.set_xlabel("difficulty t")
            if j == 0:
                ax.set_ylabel("success rate" if i == 0 else "path efficiency")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Deployment-time truncation: one checkpoint at other M and K_cell", fontsize=TITLE_SIZE)
    written.append(save(fig, os.path.join(out, "sweep.png")))

    averages = doc.get("averages", [])
    Ms = sorted({c[0] for c in configs})
    fig, axes = new_figure(2, len(splits), (4.2 * len(splits), 6.0), sharex=True)
    for j, split in enumerate(splits):
        for i, metric in enumerate(["success_rate", "efficiency"]):
            ax = axes[i][j]
            for k, M in enumerate(Ms):
                pts = []
                for (m, K, label) in configs:
                    if m != M:
                        continue
                    a = [r for r in averages if r["label"] == label and r["split"] == split]
                    if a:
                        pts.append((K, value(a[0][metric]["mean"])))
                pts.sort()
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "-o", color=cmap(k / max(1, len(Ms) - 1)),
                        label="M = %d" % M)
            ax.set_xscale("log", base=2)
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=GRID_ALPHA)
            if i == 0:
                ax.set_title(SPLIT_TITLES.get(split, split))
            else:
                ax.set_xlabel("K_cell (triangles kept per cell)")
            if j == 0:
                ax.set_ylabel("mean success" if i == 0 else "mean path efficiency")
    axes[0][0].legend(fontsize=LEGEND_SIZE)
    fig.suptitle("Averages over the difficulties against K_cell, one line per M", fontsize=TITLE_SIZE)
    written.append(save(fig, os.path.join(out, "sweep-averages.png")))
    return written


def read_eval(path) -> dict:
    """A hexnav-eval/1 document; PlotError where the file is missing, no JSON or of another format."""
    try:
        with open(path) as f:
            doc = json.load(f)
    except OSError as e:
        raise PlotError(f"{path}: cannot read ({e.strerror})") from None
    except ValueError as e:
        raise PlotError(f"{path}: not JSON ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != "hexnav-eval/1":
        raise PlotError(f"{path}: not a hexnav-eval/1 file")
    return doc


def draw_eval(json_path, out) -> list[str]:
    """The figures of one eval.json or sweep.json (a sweep: entries with M) in folder `out`."""
    doc = read_eval(json_path)
    try:
        sweep = any("M" in e for e in doc["entries"])
        return sweep_figures(doc, out) if sweep else eval_figures(doc, out)
    except KeyError as e:
        raise PlotError(f"{json_path}: no {e} where a hexnav-eval/1 file has one") from None


def eval_jsons(path) -> tuple[list[Path], Path]:
    """The JSON files of `eval DIR` (DIR/eval.json, DIR/sweep.json, or DIR itself where it is a file) and
    the folder the figures go to."""
    path = Path(path)
    if path.is_file():
        return [path], path.parent
    if not path.is_dir():
        raise PlotError(f"{path}: no such folder")
    found = [path / name for name in ("eval.json", "sweep.json") if (path / name).is_file()]
    if not found:
        raise PlotError(f"{path}: no eval.json or sweep.json (written by hexnav eval / hexnav sweep)")
    return found, path


# ------------------------------------------------------------- command line


def _parser():
    p = argparse.ArgumentParser(prog="python3 -m hexnav.plots", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="{train,eval,compare}")
    sub.required = True

    def runs_arguments(q, default_name):
        q.add_argument("runs", nargs="+", metavar="RUN", help="run folders (or their metrics.csv)")
        q.add_argument("-o", "--output", metavar="OUT.png",
                       help="the figure (default: %s)" % default_name)
        q.add_argument("--label", action="append", metavar="LABEL",
                       help="a run's label, once per RUN in order, or once for all (default: config.json's encoder)")
        q.add_argument("--band", choices=("minmax", "std"), default="minmax",
                       help="the spread over seeds of one label: min-max (default) or mean +- one std")

    runs_arguments(sub.add_parser("train", help="training curves of runs, one figure"),
                   "RUN/training.png for one run, else ./training.png")
    q = sub.add_parser("eval", help="the figures of DIR/eval.json or DIR/sweep.json, into DIR")
    q.add_argument("dir", metavar="DIR")
    q = sub.add_parser("compare", help="curriculum curves of runs on one axis; --table: Table 1")
    runs_arguments(q, "./compare.png")
    q.add_argument("--table", action="store_true", help="also print Table 1's rows (markdown) on stdout")
    return p


def main(argv=None) -> int:
    """The command line (argv without the program name); returns the exit status."""
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        if args.command == "eval":
            paths, out = eval_jsons(args.dir)
            written = []
            for path in paths:
                written += draw_eval(path, out)
            print(" ".join(written))
            return 0
        runs = read_runs(args.runs, args.label)
        if args.command == "train":
            out = args.output or (str(runs[0].folder / "training.png") if len(runs) == 1 else "training.png")
            print(train_figure(runs, out, args.band))
            return 0
        out = compare_figure(runs, args.output or "compare.png", args.band)
        if args.table:
            sys.stdout.write(table_markdown(table_rows(runs)))
            sys.stderr.write(out + "\n")
        else:
            print(out)
        return 0
    except PlotError as e:
        sys.stderr.write("hexnav.plots: %s\n" % e)
        return 1
    except OSError as e:  # an output that cannot be written
        sys.stderr.write("hexnav.plots: %s%s\n" % (e.strerror or e, ": " + e.filename if e.filename else ""))
        return 1


if __name__ == "__main__":
    sys.exit(main())
