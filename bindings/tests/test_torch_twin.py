"""Tests of perf/torch_twin.py, the PyTorch twin of hexnav's HEX-PMA SAC learner (issue 31).

The twin needs PyTorch, not the extension hexnav._hexnav: without torch every
test here is skipped. All at the small size on the CPU, a few seconds in all.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytestmark = pytest.mark.filterwarnings("ignore:scatter_reduce")  # torch 1.13: "scatter_reduce() is in beta"

TWIN_PATH = Path(__file__).resolve().parents[2] / "perf" / "torch_twin.py"


@pytest.fixture(scope="module")
def twin():
    spec = importlib.util.spec_from_file_location("torch_twin", TWIN_PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules["torch_twin"] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def occupancy(counts):
    """valid [N, M, K] bool with the first counts[n][m] slots of each cell occupied, K = 3."""
    counts = torch.tensor(counts)
    return torch.arange(3).view(1, 1, 3) < counts.unsqueeze(2)


def test_packing_drops_the_lowest_ranked_slots_first_and_lays_out_by_cell(twin):
    # obs 0: cells with 3 and 1 triangles; obs 1: 2 and 0. In (k, n, m) order the six valid slots
    # are (k0: n0m0, n0m1, n1m0), (k1: n0m0, n1m0), (k2: n0m0): four rows keep the first four.
    valid = occupancy([[3, 1], [2, 0]])
    p = twin.pack_triangle_slots(valid, 4)
    assert p.slot.tolist() == [0, 1, 3, 6]  # (n, m, k) = (0,0,0), (0,0,1), (0,1,0), (1,0,0)
    assert p.segment.tolist() == [0, 0, 1, 2]
    assert int(p.dropped) == 2


def test_packing_with_room_to_spare_keeps_every_slot_and_pads_to_the_spill_segment(twin):
    valid = occupancy([[3, 1], [2, 0]])
    p = twin.pack_triangle_slots(valid, 8)
    assert p.slot.tolist() == [0, 1, 2, 3, 6, 7, 0, 0]
    assert p.segment.tolist() == [0, 0, 0, 1, 2, 2, 4, 4]  # 4 = N * M, the spill segment
    assert int(p.dropped) == 0


def test_segment_attention_equals_masked_attention_and_gives_zero_for_an_empty_cell(twin):
    g = torch.Generator().manual_seed(1)
    H, L, d, K = 2, 3, 4, 3
    valid = occupancy([[3, 1], [2, 0]]).reshape(4, K)  # cell 3 is empty
    q = torch.randn(H, L, d, generator=g)
    k, v = torch.randn(4, H, K, d, generator=g), torch.randn(4, H, K, d, generator=g)
    dense = twin.masked_attention(q.unsqueeze(0).expand(4, H, L, d), k, v, valid)  # [4, H, L, d]
    p = twin.pack_triangle_slots(valid.view(2, 2, K), 8)
    flat_k, flat_v = k.transpose(1, 2).reshape(4 * K, H, d), v.transpose(1, 2).reshape(4 * K, H, d)
    packed = twin.segment_attention(q, flat_k[p.slot], flat_v[p.slot], p.segment, 4)
    # float32 sums in another order: a few ulp
    assert torch.allclose(packed, dense, rtol=0, atol=1e-6)
    assert torch.count_nonzero(packed[3]) == 0


def test_packed_encoder_equals_the_dense_one_on_the_slots_it_keeps(twin):
    model = twin.model_config("small")
    batch, _ = twin.synthetic_batch(model, 6, seed=3)
    obs = batch.obs
    torch.manual_seed(0)
    dense = twin.HexPmaEncoder(model, "silu")
    for tokens in (model.M * model.K_cell, 4):  # no overflow; about a third of the triangles kept
        packed = twin.HexPmaEncoder(model, "silu", tokens)
        packed.load_state_dict(dense.state_dict())
        p = twin.pack_triangle_slots(packed.valid_slots(obs), 6 * tokens)
        kept = torch.zeros(obs.tri_mask.numel(), dtype=torch.uint8)
        kept[p.slot[p.segment < 6 * model.M]] = 1
        assert (int(p.dropped) > 0) == (tokens == 4)
        dense_on_kept = dense(obs._replace(tri_mask=kept.view_as(obs.tri_mask)))
        # float32, the same maths in another summation order
        assert torch.allclose(packed(obs), dense_on_kept, rtol=1e-5, atol=1e-5)


def test_model_config_small_has_hexnavs_parameter_counts(twin):
    # runtime/learn/README.md, "Parameter counts": HEX-PMA encoder / actor / critic
    for size, counts in (("small", (22800, 31636, 57490)), ("paper", (722496, 856132, 1254466))):
        agent = twin.SacTwin(twin.model_config(size), twin.SacConfig(), "cpu")
        found = tuple(sum(p.numel() for p in m.parameters()) for m in (agent.actor.encoder, agent.actor, agent.critic))
        assert found == counts, size


def test_a_self_test_reference_passes_its_check_and_a_changed_one_fails(twin, tmp_path, capsys):
    reference = tmp_path / "reference.pt"
    assert twin.main(["--write-selftest", str(reference), "--size", "small"]) == 0
    assert twin.main(["--check", str(reference)]) == 0
    out = capsys.readouterr().out
    assert "check: passed" in out and "drops 0 triangles" in out

    archive = twin.jit_load(str(reference))
    with torch.no_grad():
        archive.result_after.critic_loss.mul_(1.001)
    changed = tmp_path / "changed.pt"
    archive.save(str(changed))
    command = [sys.executable, str(TWIN_PATH), "--check", str(changed)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "DIFFERS: dense, packed" in run.stdout and "check: FAILED, 2 values past" in run.stdout


def test_a_reference_that_overflowed_is_checked_against_the_packed_twin(twin, tmp_path, capsys):
    reference = tmp_path / "overflow.pt"
    assert twin.main(["--write-selftest", str(reference), "--size", "small", "--tokens-per-observation", "4"]) == 0
    assert twin.main(["--check", str(reference)]) == 0
    out = capsys.readouterr().out
    assert "dense not compared" in out and "drops 0 triangles" not in out


def test_timing_one_tiny_batch_writes_a_row_per_variant(twin, tmp_path):
    rows_file = tmp_path / "twin.json"
    argv = ["--device", "cpu", "--size", "small", "--batches", "2", "--variants", "dense-eager,packed-eager,packed-compile",
            "--seconds", "0", "--warmup", "1", "--json", str(rows_file)]
    assert twin.main(argv) == 0
    import json

    rows = json.loads(rows_file.read_text())
    assert [r["variant"] for r in rows] == ["dense-eager", "packed-eager", "packed-compile"]
    for r in rows[:2]:
        assert "error" not in r, r
        assert r["batch"] == 2 and r["ms_per_update"] > 0 and r["updates_timed"] >= 5 and not r["bf16"]
    assert rows[1]["tokens_per_observation"] == 128 and rows[1]["dropped_triangles"] == 0
    assert "skipped" in rows[2]  # compile: CUDA graphs, so never on the CPU
