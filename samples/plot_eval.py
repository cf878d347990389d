#!/usr/bin/env python3
"""Figures of an evaluation, like the paper's Fig. 6 (and Fig. 18 for a sweep).

    python3 samples/plot_eval.py OUT/eval.json OUT      # hexnav eval calls this
    python3 samples/plot_eval.py OUT/sweep.json OUT     # hexnav sweep

eval.json ("hexnav-eval/1", written by `hexnav eval`) gives, per label (an
encoder, or a reference policy), split, difficulty and family, the mean and
standard deviation over the label's runs. Written (each atomically):

  eval.png      success rate (top row) and path efficiency (bottom row) against
                difficulty, one panel per split; one line per label, the band
                the mean +- one standard deviation over its runs (training
                seeds); reference policies dashed.
  averages.png  bars of each label's success and efficiency averaged over the
                difficulties, per split, with the spread over runs.
  families.png  success against difficulty per generator family, one panel per
                split (the learned labels only, references dashed).

For a sweep (labels "M=.. K_cell=.."): sweep.png (success and efficiency
against difficulty, one line per (M, K_cell), per split) and
sweep-averages.png (average success and efficiency against K_cell, one line
per M). Prints the files written on one line.
"""
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SPLIT_TITLES = {"id-seen": "ID-Seen", "id-unseen": "ID-Unseen", "ood": "OOD"}
REFERENCE_STYLE = {"straight": ("#555555", "--"), "random": ("#999999", ":")}


def save(fig, path):
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=130, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)
    return path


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
        ax.fill_between(x, lo, hi, color=colour, alpha=0.2, lw=0)


def eval_figures(doc, out):
    splits = doc["settings"]["splits"]
    labels = labels_of(doc)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    learned = [l for l, r in labels if not r]
    colour_of = {l: colours[i % len(colours)] for i, l in enumerate(learned)}
    n = doc["settings"]["episodes"]
    written = []

    fig, axes = plt.subplots(2, len(splits), figsize=(4.2 * len(splits), 6.6), squeeze=False, sharex=True)
    for j, split in enumerate(splits):
        for i, (metric, name) in enumerate([("success_rate", "success rate"), ("efficiency", "path efficiency")]):
            ax = axes[i][j]
            for label, reference in labels:
                line(ax, doc, label, reference, split, metric, colour_of.get(label))
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(SPLIT_TITLES.get(split, split))
            if i == 1:
                ax.set_xlabel("difficulty t")
            if j == 0:
                ax.set_ylabel(name)
    axes[0][0].legend(loc="lower left", fontsize=8)
    fig.suptitle("Success and path efficiency (over successful episodes) by fixed difficulty; %d episodes per point"
                 % n, fontsize=10)
    written.append(save(fig, os.path.join(out, "eval.png")))

    averages = doc.get("averages", [])
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.6), squeeze=False)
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
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Averages over the difficulties (error bars: standard deviation over runs)", fontsize=10)
    written.append(save(fig, os.path.join(out, "averages.png")))

    families = {}
    for a in doc.get("aggregate", []):
        if a["family"] != "all":
            families.setdefault(a["split"], [])
            if a["family"] not in families[a["split"]]:
                families[a["split"]].append(a["family"])
    if families:
        fig, axes = plt.subplots(1, len(splits), figsize=(4.2 * len(splits), 3.6), squeeze=False, sharey=True)
        fam_colours = plt.get_cmap("tab10")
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
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        axes[0][0].set_ylabel("success rate")
        first = learned[0] if learned else "straight"
        fig.suptitle("Success by generator family (%s solid, straight-to-goal dashed)" % first, fontsize=10)
        written.append(save(fig, os.path.join(out, "families.png")))
    return written


def sweep_figures(doc, out):
    splits = doc["settings"]["splits"]
    entries = [e for e in doc["entries"] if "M" in e]
    configs = []
    for e in entries:
        if (e["M"], e["K_cell"], e["label"]) not in configs:
            configs.append((e["M"], e["K_cell"], e["label"]))
    cmap = plt.get_cmap("viridis")
    written = []
    fig, axes = plt.subplots(2, len(splits), figsize=(4.2 * len(splits), 6.6), squeeze=False, sharex=True)
    for j, split in enumerate(splits):
        for i, metric in enumerate(["success_rate", "efficiency"]):
            ax = axes[i][j]
            for k, (M, K, label) in enumerate(configs):
                x, mean, _, _ = series(doc, label, split, metric)
                ax.plot(x, mean, "-o", ms=3, color=cmap(k / max(1, len(configs) - 1)), label=label)
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(SPLIT_TITLES.get(split, split))
            else:
                ax.set_xlabel("difficulty t")
            if j == 0:
                ax.set_ylabel("success rate" if i == 0 else "path efficiency")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Deployment-time truncation: one checkpoint at other M and K_cell", fontsize=10)
    written.append(save(fig, os.path.join(out, "sweep.png")))

    averages = doc.get("averages", [])
    Ms = sorted({c[0] for c in configs})
    fig, axes = plt.subplots(2, len(splits), figsize=(4.2 * len(splits), 6.0), squeeze=False, sharex=True)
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
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(SPLIT_TITLES.get(split, split))
            else:
                ax.set_xlabel("K_cell (triangles kept per cell)")
            if j == 0:
                ax.set_ylabel("mean success" if i == 0 else "mean path efficiency")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Averages over the difficulties against K_cell, one line per M", fontsize=10)
    written.append(save(fig, os.path.join(out, "sweep-averages.png")))
    return written


def main(argv):
    if len(argv) != 3:
        sys.stderr.write(__doc__)
        return 2
    with open(argv[1]) as f:
        doc = json.load(f)
    if doc.get("format") != "hexnav-eval/1":
        sys.stderr.write("%s: not a hexnav-eval/1 file\n" % argv[1])
        return 1
    sweep = any("M" in e for e in doc["entries"])
    written = sweep_figures(doc, argv[2]) if sweep else eval_figures(doc, argv[2])
    print(" ".join(written))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
