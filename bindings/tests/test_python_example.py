"""samples/python/sac_hexnav.py, the PyTorch SAC example on hexnav.VectorEnv: a few hundred environment steps on
the CPU with tiny networks (finite losses, metrics.csv's columns, checkpoints), a resume that continues the run,
and bad settings that exit non-zero naming the fault and write nothing."""

import csv
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium")

from hexnav.plots import METRIC_COLUMNS  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[2] / "samples" / "python" / "sac_hexnav.py"
# Tiny and fast: small observations (M = 8, K_cell = 16), networks of width 16, 8 environments on two simple
# maps, one thread; 64 transitions of uniform actions, then 2 updates of 16 transitions a vector step.
TINY = ["--device", "cpu", "--size", "small", "--envs", "8", "--width", "16", "--token-width", "8",
        "--batch", "16", "--learning-starts", "64", "--updates-per-transition", "0.25", "--log-every", "64",
        "--checkpoint-every", "128", "--threads", "1", "--generators", "forest", "--regime", "bounded",
        "--bounded-seeds", "2", "--budget", "simple", "--no-progress"]
LOSSES = ("critic_loss", "actor_loss", "temperature_loss", "alpha", "entropy", "q1")


DEBIAN_TORCH = Path("/usr/lib/python3/dist-packages/torch")  # python3-torch (1.13), for Debian's Python 3.11


@pytest.fixture(scope="module")
def torch_env(tmp_path_factory):
    """The example's environment: this interpreter's torch where it has one, else Debian's python3-torch, which
    serves /usr/bin/python3 only: where this interpreter is another Python 3.11 (CI's python3 on PATH is pyenv's),
    a folder holding a link to that torch alone goes at the end of PYTHONPATH (this interpreter's NumPy stays; the
    example needs no torch-NumPy bridge, only DLPack). No torch at all: the tests skip."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    if importlib.util.find_spec("torch") is None:
        if sys.version_info[:2] != (3, 11) or not DEBIAN_TORCH.is_dir():
            pytest.skip("no torch for this Python (Debian's python3-torch serves Python 3.11)")
        folder = tmp_path_factory.mktemp("debian-torch")
        (folder / "torch").symlink_to(DEBIAN_TORCH)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (env.get("PYTHONPATH"), str(folder)) if p)
    probe = subprocess.run([sys.executable, "-c", "import torch"], capture_output=True, text=True, env=env, timeout=60)
    if probe.returncode != 0:
        pytest.skip("torch does not import: " + probe.stderr.strip().splitlines()[-1])
    return env


def example(env, *args, timeout=120):
    return subprocess.run([sys.executable, str(EXAMPLE), *args], capture_output=True, text=True, timeout=timeout,
                          env=env)


def rows_of(run):
    with open(run / "metrics.csv", newline="") as f:
        table = list(csv.reader(f))
    return table[0], [dict(zip(table[0], map(float, r))) for r in table[1:]]


@pytest.fixture(scope="module")
def trained(tmp_path_factory, torch_env):
    run = tmp_path_factory.mktemp("sac") / "run"
    done = example(torch_env, *TINY, "--steps", "256", "--run", str(run))
    assert done.returncode == 0, done.stderr
    return run, done


def test_the_example_trains_on_the_cpu_with_finite_losses_in_the_trainers_columns(trained):
    run, done = trained
    header, rows = rows_of(run)
    assert tuple(header) == METRIC_COLUMNS
    assert [r["env_steps"] for r in rows] == [64, 128, 192, 256]
    assert rows[-1]["updates"] == 50  # 2 at step 64, then 2 a vector step: the replay ratio of 0.25 * 8
    for r in rows:
        assert r["updates"] > 0 and all(math.isfinite(r[k]) for k in LOSSES), r
        assert 0 <= r["curriculum_mean"] <= 1 and r["env_steps_per_s"] > 0
        ended = r["success_rate"] + r["collision_rate"] + r["timeout_rate"]
        assert ended == 0 or math.isclose(ended, 1, abs_tol=1e-5)  # 0: no episode ended in the interval
    assert rows[0]["discount"] == pytest.approx(0.975, abs=1e-6)
    assert "environment steps" in done.stdout and "env-steps/s" in done.stdout


def test_the_run_folder_holds_config_checkpoints_and_throughput(trained):
    run, _ = trained
    config = json.loads((run / "config.json").read_text())
    assert config["envs"] == 8 and config["device"] == "cpu" and config["encoder"] == "python-set-mean"
    assert {"step-000000000128.pt", "step-000000000256.pt"} <= {p.name for p in (run / "checkpoints").iterdir()}
    throughput = json.loads((run / "throughput.json").read_text())
    assert throughput["env_steps_per_s"] > 0 and throughput["device"] == "cpu"


def test_a_resume_continues_the_run_from_its_newest_checkpoint(trained, torch_env, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained[0], run)
    done = example(torch_env, "--resume", str(run), "--steps", "384", "--no-progress")
    assert done.returncode == 0, done.stderr
    _, rows = rows_of(run)
    assert [r["env_steps"] for r in rows] == [64, 128, 192, 256, 320, 384]
    assert rows[-1]["updates"] > 50 and all(math.isfinite(rows[-1][k]) for k in LOSSES)
    assert (run / "checkpoints" / "step-000000000384.pt").is_file()
    assert json.loads((run / "throughput.json").read_text())["env_steps_this_process"] == 128
    again = example(torch_env, "--resume", str(run), "--steps", "384")
    assert again.returncode != 0 and "not past the 384 environment steps" in again.stderr


def test_hexnav_plots_draws_the_examples_metrics(trained, tmp_path):
    pytest.importorskip("matplotlib")
    run, _ = trained
    drawn = subprocess.run([sys.executable, "-m", "hexnav.plots", "train", str(run), "-o", str(tmp_path / "t.png")],
                           capture_output=True, text=True, timeout=120)
    assert drawn.returncode == 0, drawn.stderr
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("args, message", [
    (["--envs", "0"], "--envs 0 must be >= 1"),
    (["--batch", "64", "--replay", "32"], "--batch 64 must be <= --replay 32"),
    (["--updates-per-transition", "nan"], "--updates-per-transition nan"),
    (["--tau", "2"], "--tau 2.0 must be <= 1"),
    (["--batch", "x"], "invalid int value"),
    (["--generators", "nowhere"], 'unknown generator "nowhere"'),
])
def test_bad_settings_exit_non_zero_naming_the_fault_and_write_nothing(torch_env, tmp_path, args, message):
    run = tmp_path / "run"
    done = example(torch_env, *TINY, "--steps", "64", "--run", str(run), *args, timeout=60)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert not run.exists()


def test_a_run_folder_is_never_trained_into_twice_and_a_resume_needs_a_run(trained, torch_env, tmp_path):
    run, _ = trained
    done = example(torch_env, *TINY, "--steps", "64", "--run", str(run))
    assert done.returncode == 1 and "holds a run already" in done.stderr
    done = example(torch_env, "--resume", str(tmp_path), "--steps", "64")
    assert done.returncode == 1 and "no config.json" in done.stderr
    done = example(torch_env, "--resume", str(run), "--steps", "999", "--batch", "4")
    assert done.returncode == 2 and "--batch cannot be given" in done.stderr
