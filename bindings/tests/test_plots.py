"""Tests of bindings/hexnav/plots.py: the train, eval and compare figures, Table 1's formulas, and errors.

None of them needs the compiled extension hexnav._hexnav (they pass with or
without it): the run folders are synthetic (metrics.csv with the trainer's
header, config.json), the evaluation a small hexnav-eval/1 document as
runtime/eval/protocol.cpp's report_json writes it.
"""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import hexnav.plots as plots

# The folder the package hexnav was imported from (bindings/ of the source, or <build>/bindings):
# subprocesses get it as PYTHONPATH.
BINDINGS = Path(plots.__file__).resolve().parents[1]
SOURCE = Path(__file__).resolve().parents[2]  # the repository

# runtime/learn/trainer.cpp's kMetricColumns, as written there.
HEADER = ("env_steps,wall_seconds,env_steps_per_s,updates_per_s,curriculum_mean,success_rate,collision_rate,"
          "timeout_rate,episode_length,critic_loss,actor_loss,temperature_loss,alpha,entropy,q1,discount,"
          "fresh_fraction,replay_bytes,updates,dropped_triangles")

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# Runs Python with hexnav._hexnav unimportable (whether or not it is built), then `code`.
WITHOUT_EXTENSION = """
import sys
class NoExtension:
    def find_spec(self, name, path=None, target=None):
        if name == "hexnav._hexnav":
            raise ModuleNotFoundError("No module named 'hexnav._hexnav'", name=name)
        return None
sys.meta_path.insert(0, NoExtension())
"""


def assert_png(path):
    path = Path(path)
    assert path.is_file(), path
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE), path
    import matplotlib.image

    image = matplotlib.image.imread(str(path))
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100, image.shape


def python(*args, cwd=None, code=None):
    env = dict(os.environ, PYTHONPATH=str(BINDINGS), MPLBACKEND="Agg")
    command = [sys.executable] + (["-c", code] if code is not None else []) + [str(a) for a in args]
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def metrics_row(steps, curriculum, success, update=True, k=1.0):
    """One metrics.csv row as the trainer prints it (%.6g; nan losses before the first update)."""
    def loss(v):
        return "%.6g" % v if update else "nan"

    cells = ["%d" % steps, "%.3f" % (steps / 1000), "%.6g" % (6800 * k), "%.6g" % (60 * k if update else 0),
             "%.6g" % curriculum, "%.6g" % success, "0.1", "0.2", "120", loss(2.0 / k), loss(-5.0 * k),
             loss(0.01 * k), loss(0.1 * k), loss(-2.0), loss(3.0), "0.99", "0.5", "%d" % (1000 * steps),
             "%d" % (steps // 16), loss(0.0)]
    assert len(cells) == len(HEADER.split(","))
    return ",".join(cells)


def make_run(folder, encoder="hex-pma", seed=0, steps=(), curriculum=None, success=None, header=HEADER, **config):
    """A run folder: config.json and metrics.csv with one row per step (curriculum(s), success(s))."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    settings = {"encoder": encoder, "size": "small", "seed": seed, "envs": 1024, "steps": 100000,
                "out": str(folder)}
    settings.update(config)
    (folder / "config.json").write_text(json.dumps(settings, indent=1) + "\n")
    curriculum = curriculum or (lambda s: min(1.0, s / 100000))
    success = success or (lambda s: 0.5)
    lines = [header] + [metrics_row(s, curriculum(s), success(s), update=i > 0, k=1 + seed)
                        for i, s in enumerate(steps)]
    (folder / "metrics.csv").write_text("\n".join(lines) + "\n")
    return folder


STEPS = [10240 * i for i in range(1, 11)]


@pytest.fixture
def two_labels(tmp_path):
    """hex-pma seeds 0 and 1 (curriculum ramps 0.2 apart) and impoola seed 0."""
    return [
        make_run(tmp_path / "hex-pma-0", "hex-pma", 0, STEPS, curriculum=lambda s: s / 204800),
        make_run(tmp_path / "hex-pma-1", "hex-pma", 1, STEPS, curriculum=lambda s: s / 204800 + 0.2),
        make_run(tmp_path / "impoola-0", "impoola", 0, STEPS, curriculum=lambda s: s / 409600),
    ]


# ----------------------------------------------------------------- imports


def test_the_metric_columns_are_the_trainers():
    trainer = SOURCE / "runtime" / "learn" / "trainer.cpp"
    if not trainer.is_file():
        pytest.skip("no source tree beside the tests")
    text = trainer.read_text()
    literal = re.search(r"const char\* kMetricColumns =((?:\s*\"[^\"]*\")+);", text)
    assert literal, "kMetricColumns not found in trainer.cpp"
    columns = "".join(re.findall(r"\"([^\"]*)\"", literal.group(1)))
    assert columns == HEADER
    assert ",".join(plots.METRIC_COLUMNS) == HEADER


def test_hexnav_plots_imports_and_runs_without_the_extension(tmp_path, two_labels):
    code = WITHOUT_EXTENSION + """
import runpy
import hexnav.plots
assert "hexnav._hexnav" not in sys.modules
assert "matplotlib" not in sys.modules, "the formulas need no matplotlib"
sys.argv = ["hexnav.plots"] + sys.argv[1:]
runpy.run_module("hexnav.plots", run_name="__main__", alter_sys=True)
"""
    out = tmp_path / "t.png"
    r = python("train", *two_labels, "-o", out, code=code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(out)
    assert_png(out)


def test_the_extensions_names_say_it_is_missing(tmp_path):
    r = python(code=WITHOUT_EXTENSION + "import hexnav\nhexnav.load_map('x.json')\n")
    assert r.returncode == 1
    assert "ImportError: hexnav.load_map needs the compiled extension hexnav._hexnav" in r.stderr
    r = python(code=WITHOUT_EXTENSION + "from hexnav import Map\n")
    assert "ImportError: hexnav.Map needs the compiled extension hexnav._hexnav" in r.stderr
    r = python(code=WITHOUT_EXTENSION + "import hexnav\nprint(hasattr(hexnav, 'no_such_name'))\n")
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stderr


def test_the_module_runs_as_a_script_of_the_source_tree(tmp_path, two_labels):
    script = SOURCE / "bindings" / "hexnav" / "plots.py"
    if not script.is_file():
        pytest.skip("no source tree beside the tests")
    out = tmp_path / "s.png"
    r = subprocess.run([sys.executable, str(script), "train", *map(str, two_labels), "-o", str(out)],
                       capture_output=True, text=True, timeout=300, env=dict(os.environ, MPLBACKEND="Agg"))
    assert r.returncode == 0, r.stderr
    assert_png(out)


# -------------------------------------------------------- Table 1's formulas


def test_auc_of_a_linear_ramp_from_0_to_1_is_one_half():
    ramp = [(0.0, 0.0), (10.0, 1.0)]
    assert plots.auc(ramp, None) == 0.5
    # logged from step 2.5 on, the curriculum's start value 0 at step 0 added
    assert plots.auc([(2.5, 0.25), (5.0, 0.5), (7.5, 0.75), (10.0, 1.0)], 0.0) == 0.5
    # without the start value the area starts at the first row: the mean of 0.25 .. 1
    assert plots.auc([(2.5, 0.25), (5.0, 0.5), (7.5, 0.75), (10.0, 1.0)], None) == 0.625
    assert plots.auc([(0.0, 0.75), (4.0, 0.75)], None) == 0.75
    assert plots.auc([(4.0, 0.5)], None) == 0.5
    assert math.isnan(plots.auc([], 0.0))


def test_asymptote_is_the_mean_of_the_last_tenth_of_the_steps():
    curve = [(float(s), float(s)) for s in range(1, 11)]  # steps 9 and 10 are >= 0.9 * 10
    assert plots.asymptote(curve) == 9.5
    assert plots.asymptote(curve, fraction=0.5) == 7.5  # steps 5 .. 10
    assert plots.asymptote([(100.0, 0.25)]) == 0.25
    assert math.isnan(plots.asymptote([]))


def test_table_metrics_of_a_metrics_csv(tmp_path):
    run = make_run(tmp_path / "r", steps=[25, 50, 75, 100], curriculum=lambda s: s / 100,
                   success=lambda s: 0.5 if s < 100 else 1.0)
    m = plots.table_metrics(run / "metrics.csv")
    assert m["env_steps"] == 100
    assert m["curriculum_auc"] == 0.5  # the ramp from (0, 0)
    assert m["curriculum_asymptote"] == 1.0  # only step 100 is >= 90
    assert m["success_auc"] == (25 * 0.5 + 25 * 0.5 + 25 * 0.75) / 75
    assert m["success_asymptote"] == 1.0
    # read_curve skips the rows without a number (no updates yet: nan) and a cut-off last row
    with (run / "metrics.csv").open("a") as f:
        f.write("125,0.1,6800")
    assert plots.read_curve(run / "metrics.csv", "critic_loss") == [(50.0, 2.0), (75.0, 2.0), (100.0, 2.0)]


# ---------------------------------------------------------- runs and seeds


def test_runs_of_one_label_aggregate_into_one_series_with_a_band(two_labels):
    runs = plots.read_runs(two_labels)
    assert [r.label for r in runs] == ["hex-pma", "hex-pma", "impoola"]
    series = plots.label_series(runs, "curriculum_mean")
    assert [(s.label, s.runs) for s in series] == [("hex-pma", 2), ("impoola", 1)]
    hex_pma, impoola = series
    assert hex_pma.x == [float(s) for s in STEPS]
    for x, mean, low, high in zip(hex_pma.x, hex_pma.mean, hex_pma.low, hex_pma.high):
        assert low == pytest.approx(x / 204800, abs=1e-6)
        assert high == pytest.approx(x / 204800 + 0.2, abs=1e-6)
        assert mean == pytest.approx(x / 204800 + 0.1, abs=1e-6)
    assert impoola.low == impoola.mean == impoola.high
    (std,) = [s for s in plots.label_series(runs, "curriculum_mean", band="std") if s.label == "hex-pma"]
    for mean, low, high in zip(std.mean, std.low, std.high):
        assert high - mean == pytest.approx(0.2 / math.sqrt(2), abs=1e-6)  # sample std of two values 0.2 apart
        assert mean - low == pytest.approx(0.2 / math.sqrt(2), abs=1e-6)
    # the losses are nan before the first update: the series starts at the second row
    (critic,) = [s for s in plots.label_series(runs, "critic_loss") if s.label == "hex-pma"]
    assert critic.x[0] == STEPS[1] and critic.low[0] == 1.0 and critic.high[0] == 2.0


def test_aggregate_interpolates_onto_the_steps_every_run_reached():
    a = [(0.0, 0.0), (10.0, 1.0)]
    b = [(0.0, 0.0), (5.0, 0.5), (20.0, 2.0)]
    x, mean, low, high, n = plots.aggregate([a, b])
    assert list(x) == [0.0, 5.0, 10.0] and n == 2
    assert list(mean) == pytest.approx([0.0, 0.5, 1.0])
    assert plots.aggregate([a, [(11.0, 1.0), (12.0, 1.0)]]) is None  # no common range
    assert plots.aggregate([a, []]) is None


def test_labels_come_from_config_json_or_the_label_option(two_labels):
    assert [r.label for r in plots.read_runs(two_labels, ["x"])] == ["x", "x", "x"]
    assert [r.label for r in plots.read_runs(two_labels, ["a", "b", "a"])] == ["a", "b", "a"]
    with pytest.raises(plots.PlotError, match="--label given 2 times for 3 runs"):
        plots.read_runs(two_labels, ["a", "b"])
    (two_labels[0] / "config.json").unlink()
    assert plots.read_run(two_labels[0]).label == "hex-pma-0"  # no config.json: the folder's name
    assert plots.read_run(two_labels[1] / "metrics.csv").label == "hex-pma"  # a metrics.csv names its run


def test_seeds_of_one_label_with_other_settings_are_named(tmp_path, capsys):
    runs = [make_run(tmp_path / "a", seed=0, steps=STEPS), make_run(tmp_path / "b", seed=1, steps=STEPS, size="paper")]
    plots.read_runs(runs)
    err = capsys.readouterr().err
    assert "the runs labelled 'hex-pma' differ in size" in err
    assert "seed" not in err.split("differ in")[1].split("(")[0]


# ----------------------------------------------------------- the commands


def test_train_draws_one_figure_of_several_runs(tmp_path, two_labels, capsys):
    out = tmp_path / "figures" / "curves.png"
    out.parent.mkdir()
    assert plots.main(["train", *map(str, two_labels), "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert_png(out)
    assert [p.name for p in out.parent.iterdir()] == ["curves.png"]  # no temporary file left


def test_train_of_one_run_writes_beside_its_curves(tmp_path, two_labels, capsys):
    assert plots.main(["train", str(two_labels[0]), "--band", "std"]) == 0
    assert capsys.readouterr().out.strip() == str(two_labels[0] / "training.png")
    assert_png(two_labels[0] / "training.png")


def test_train_and_compare_through_python_m(tmp_path, two_labels):
    r = python("-m", "hexnav.plots", "train", *two_labels, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert_png(tmp_path / "training.png")
    r = python("-m", "hexnav.plots", "compare", *two_labels, "-o", tmp_path / "c.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(tmp_path / "c.png")
    assert_png(tmp_path / "c.png")


def test_compare_table_prints_table1_per_label(tmp_path, two_labels, capsys):
    out = tmp_path / "compare.png"
    assert plots.main(["compare", *map(str, two_labels), "-o", str(out), "--table"]) == 0
    captured = capsys.readouterr()
    assert captured.err.strip() == str(out)  # with --table, stdout is the table only
    assert_png(out)
    lines = captured.out.splitlines()
    assert lines[0] == ("| label | runs | env steps | curriculum AUC | curriculum asymptote | success AUC | "
                        "success asymptote |")
    assert lines[1] == "|---|---:|---:|---:|---:|---:|---:|"
    assert len(lines) == 4
    per_run = [plots.table_metrics(r / "metrics.csv") for r in two_labels]
    aucs = [m["curriculum_auc"] for m in per_run[:2]]
    mean = sum(aucs) / 2
    std = abs(aucs[0] - aucs[1]) / math.sqrt(2)
    assert lines[2] == "| hex-pma | 2 | 102400 | %.3f ± %.3f | %.3f ± %.3f | 0.500 ± 0.000 | 0.500 ± 0.000 |" % (
        mean, std, (per_run[0]["curriculum_asymptote"] + per_run[1]["curriculum_asymptote"]) / 2,
        abs(per_run[0]["curriculum_asymptote"] - per_run[1]["curriculum_asymptote"]) / math.sqrt(2))
    assert lines[3] == "| impoola | 1 | 102400 | %.3f | %.3f | 0.500 | 0.500 |" % (
        per_run[2]["curriculum_auc"], per_run[2]["curriculum_asymptote"])


def test_training_table_uses_the_same_formulas(tmp_path, two_labels):
    script = SOURCE / "perf" / "training_table.py"
    if not script.is_file():
        pytest.skip("no source tree beside the tests")
    r = subprocess.run([sys.executable, str(script), str(two_labels[0])], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    m = plots.table_metrics(two_labels[0] / "metrics.csv")
    assert r.stdout.splitlines()[2] == "| hex-pma-0 | 102400 | %.3f | %.3f | %.3f | %.3f |" % (
        m["curriculum_auc"], m["curriculum_asymptote"], m["success_auc"], m["success_asymptote"])


# ------------------------------------------------------------- evaluation

EVAL_METRICS = ("success_rate", "efficiency", "episode_length", "collision_rate", "timeout_rate", "unreachable")


def spread(values):
    """protocol.cpp's spread: n, mean and sample std (0 for one value) of the finite values."""
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return {"n": 0, "mean": None, "std": None}
    mean = sum(v) / len(v)
    std = math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
    return {"n": len(v), "mean": mean, "std": std}


def eval_doc(entries, splits=("id-seen", "id-unseen", "ood"), difficulties=(0.0, 0.5, 1.0),
             families=("forest", "ruins"), episodes=8):
    """A hexnav-eval/1 document as runtime/eval/protocol.cpp's report_json writes it: settings, entries,
    rows (per entry, split, difficulty and family "all" and each generator family), aggregate (per label,
    split, difficulty and family, over the label's runs) and averages (per label and split: each run's mean
    over the difficulties, then over runs). entries: dicts of label, reference, training_seed, M, K_cell."""
    doc = {"format": "hexnav-eval/1",
           "settings": {"splits": list(splits), "difficulties": list(difficulties), "episodes": episodes, "maps": 4,
                        "seed": 0, "device": "cpu", "goal_in_start_component": True,
                        "action": "the policy's mean action (tanh of the Gaussian mean); references: straight (1, 0), "
                                  "random"},
           "seconds": 1.5, "entries": [], "rows": [], "aggregate": [], "averages": []}
    for i, e in enumerate(entries):
        reference = e.get("reference", False)
        ej = {"label": e["label"], "reference": reference, "run": "" if reference else "runs/%d" % i,
              "encoder": "" if reference else e.get("encoder", "hex-pma"), "size": "small",
              "training_seed": e.get("training_seed", 0), "regime": "unbounded", "generators": ["forest", "ruins"],
              "ood_generators": ["caves", "maze"], "budget": "complex", "t_max": 256, "checkpoint": ""}
        ej.update({k: e[k] for k in ("M", "K_cell") if k in e})
        doc["entries"].append(ej)
    for i, e in enumerate(doc["entries"]):
        for si, split in enumerate(splits):
            for t in difficulties:
                for fi, family in enumerate(("all",) + tuple(families)):
                    success = max(0.0, min(1.0, 0.9 - 0.5 * t - 0.05 * si - 0.03 * fi - 0.02 * i))
                    doc["rows"].append({
                        "episodes": episodes, "successes": round(success * episodes), "collisions": 1, "timeouts": 1,
                        "success_rate": success, "efficiency": None if success == 0 else 0.8 - 0.1 * t,
                        "episode_length": 40.0 + 10 * t, "collision_rate": 1 / episodes,
                        "timeout_rate": 1 / episodes, "unreachable": 0, "entry": i, "label": e["label"],
                        "split": split, "difficulty": t, "family": family})
    labels = list(dict.fromkeys(e["label"] for e in doc["entries"]))
    for label in labels:
        groups = {}
        for r in doc["rows"]:
            if r["label"] == label:
                groups.setdefault((r["split"], r["difficulty"], r["family"]), []).append(r)
        for (split, t, family), rows in groups.items():
            a = {"label": label, "reference": doc["entries"][rows[0]["entry"]]["reference"], "split": split,
                 "difficulty": t, "family": family, "runs": len(rows)}
            a.update({m: spread([r[m] for r in rows]) for m in EVAL_METRICS})
            doc["aggregate"].append(a)
        for split in splits:
            by_entry = {}
            for r in doc["rows"]:
                if r["label"] == label and r["split"] == split and r["family"] == "all":
                    by_entry.setdefault(r["entry"], []).append(r)
            if not by_entry:
                continue
            a = {"label": label, "reference": doc["entries"][min(by_entry)]["reference"], "split": split,
                 "runs": len(by_entry)}
            for m in EVAL_METRICS:
                per_run = []
                for rows in by_entry.values():
                    v = [r[m] for r in rows if r[m] is not None and math.isfinite(r[m])]
                    per_run.append(sum(v) / len(v) if v else float("nan"))
                a[m] = spread(per_run)
            doc["averages"].append(a)
    return doc


EVAL_ENTRIES = [{"label": "hex-pma", "training_seed": 0}, {"label": "hex-pma", "training_seed": 1},
                {"label": "impoola", "encoder": "impoola"}, {"label": "straight", "reference": True},
                {"label": "random", "reference": True}]
SWEEP_ENTRIES = [{"label": "M=%d K_cell=%d" % (M, K), "M": M, "K_cell": K} for M in (4, 8) for K in (2, 4, 8)]


def write_json(path, doc):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n")
    return path


def test_eval_draws_the_evaluation_figures_into_dir(tmp_path, capsys):
    write_json(tmp_path / "out" / "eval.json", eval_doc(EVAL_ENTRIES))
    assert plots.main(["eval", str(tmp_path / "out")]) == 0
    names = ["eval.png", "averages.png", "families.png"]
    assert capsys.readouterr().out.split() == [str(tmp_path / "out" / n) for n in names]
    for n in names:
        assert_png(tmp_path / "out" / n)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(names + ["eval.json"])


def test_eval_without_families_draws_no_families_figure(tmp_path, capsys):
    write_json(tmp_path / "eval.json", eval_doc(EVAL_ENTRIES[:1], splits=("ood",), families=()))
    assert plots.main(["eval", str(tmp_path)]) == 0
    assert [Path(p).name for p in capsys.readouterr().out.split()] == ["eval.png", "averages.png"]


def test_eval_draws_the_sweep_figures(tmp_path):
    write_json(tmp_path / "sweep.json", eval_doc(SWEEP_ENTRIES + [{"label": "straight", "reference": True}],
                                                 families=()))
    r = python("-m", "hexnav.plots", "eval", tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(tmp_path / "sweep.png"), str(tmp_path / "sweep-averages.png")]
    assert_png(tmp_path / "sweep.png")
    assert_png(tmp_path / "sweep-averages.png")


def test_plot_eval_wrapper_keeps_hexnav_evals_command_line(tmp_path):
    script = SOURCE / "samples" / "plot_eval.py"
    if not script.is_file():
        pytest.skip("no source tree beside the tests")
    path = write_json(tmp_path / "out" / "eval.json", eval_doc(EVAL_ENTRIES))
    # as samples/hexnav/eval_command.cpp runs it: python3 samples/plot_eval.py OUT/eval.json OUT
    r = subprocess.run([sys.executable, str(script), str(path), str(tmp_path / "out")], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(tmp_path / "out" / n) for n in ("eval.png", "averages.png", "families.png")]
    for p in r.stdout.split():
        assert_png(p)
    bad = write_json(tmp_path / "bad.json", {"format": "something-else"})
    r = subprocess.run([sys.executable, str(script), str(bad), str(tmp_path)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 1 and r.stderr == "%s: not a hexnav-eval/1 file\n" % bad
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "plot_eval.py OUT/eval.json OUT" in r.stderr


# ------------------------------------------------------------------ errors


def error_cases(tmp):
    """(arguments, the message's text) of user errors."""
    (tmp / "no-metrics").mkdir()
    (tmp / "zero-bytes").mkdir()
    (tmp / "zero-bytes" / "metrics.csv").write_text("")
    make_run(tmp / "header-only", steps=[])
    make_run(tmp / "no-column", steps=STEPS, header=HEADER.replace("curriculum_mean", "level"))
    make_run(tmp / "ok", steps=STEPS)
    write_json(tmp / "other" / "eval.json", {"format": "hexnav-eval/2"})
    (tmp / "broken").mkdir()
    (tmp / "broken" / "eval.json").write_text("{not json")
    write_json(tmp / "keyless" / "eval.json", {"format": "hexnav-eval/1"})
    (tmp / "no-json").mkdir()
    return [
        (["train", tmp / "no-metrics"], "%s: no metrics.csv" % (tmp / "no-metrics")),
        (["train", tmp / "missing"], "%s: no such run folder" % (tmp / "missing")),
        (["compare", tmp / "ok", tmp / "zero-bytes"], "%s: empty" % (tmp / "zero-bytes" / "metrics.csv")),
        (["train", tmp / "header-only"], "%s: no rows" % (tmp / "header-only" / "metrics.csv")),
        (["compare", tmp / "no-column", "--table"],
         "%s: no column 'curriculum_mean'" % (tmp / "no-column" / "metrics.csv")),
        (["train", tmp / "ok", tmp / "ok", "--label", "a", "--label", "b", "--label", "c"],
         "--label given 3 times for 2 runs"),
        (["eval", tmp / "other"], "%s: not a hexnav-eval/1 file" % (tmp / "other" / "eval.json")),
        (["eval", tmp / "broken"], "%s: not JSON" % (tmp / "broken" / "eval.json")),
        (["eval", tmp / "keyless"], "%s: no 'entries'" % (tmp / "keyless" / "eval.json")),
        (["eval", tmp / "no-json"], "%s: no eval.json or sweep.json" % (tmp / "no-json")),
        (["train", tmp / "ok", "-o", tmp / "no-folder" / "t.png"], "No such file or directory"),
    ]


def test_user_errors_are_one_line_naming_the_file(tmp_path, capsys):
    for args, message in error_cases(tmp_path):
        assert plots.main([str(a) for a in args]) == 1, args
        err = capsys.readouterr().err
        assert err.startswith("hexnav.plots: ") and message in err, (args, err)
        assert "Traceback" not in err
    assert not list((tmp_path / "ok").glob("*.tmp.png"))


def test_user_errors_through_python_m_exit_1_without_a_traceback(tmp_path):
    (tmp_path / "no-metrics").mkdir()
    r = python("-m", "hexnav.plots", "train", tmp_path / "no-metrics")
    assert r.returncode == 1
    assert r.stderr == "hexnav.plots: %s: no metrics.csv (is it a hexnav train run folder?)\n" % (
        tmp_path / "no-metrics")
    r = python("-m", "hexnav.plots", "train")  # argparse: usage, exit 2
    assert r.returncode == 2 and "usage:" in r.stderr
