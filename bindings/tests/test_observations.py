"""Tests of bindings/observations.cpp: observe()."""

import numpy as np
import pytest

import hexnav


def test_hex_observation_has_the_design_shapes_and_exact_masks(forest):
    agent, goal = np.array([0.2, 0.3], np.float32), np.array([0.8, 0.7], np.float32)
    o = hexnav.observe(forest, agent, goal, obs="hex", s=0.15, R=3, M=24, K_cell=64)
    assert {k: (v.shape, v.dtype) for k, v in o.items()} == {
        "E": ((24, 64, 12), np.float32),
        "tri_mask": ((24, 64), np.uint8),
        "centers": ((24, 2), np.float32),
        "cell_mask": ((24,), np.uint8),
        "nav": ((7,), np.float32),
    }
    cells = int(o["cell_mask"].sum())
    assert cells >= 1
    assert (o["cell_mask"][:cells] == 1).all() and (o["cell_mask"][cells:] == 0).all(), "occupied cells come first"
    assert set(np.unique(o["tri_mask"])) <= {0, 1}
    for row in range(24):
        n = int(o["tri_mask"][row].sum())
        assert (o["tri_mask"][row, :n] == 1).all(), "kept triangles come first"
        assert (n >= 1) == bool(o["cell_mask"][row])
        assert (o["E"][row, n:] == 0).all(), "padding is zero"
        assert (o["E"][row, :n, 11] > 0).all(), "signed areas of CCW triangles are positive"
    assert (o["centers"][cells:] == 0).all()
    nav = o["nav"]
    assert nav[0] ** 2 + nav[1] ** 2 == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_array_equal(nav[2:4], agent)
    assert nav[6] == pytest.approx(np.linalg.norm(goal - agent) / 0.15, rel=1e-6)
    assert nav[4] == pytest.approx(nav[6], rel=1e-6) and abs(nav[5]) < 1e-5, "the goal lies on the ego x-axis"


def test_tris_and_raster_observations(forest):
    agent, goal = [0.2, 0.3], [0.8, 0.7]
    t = hexnav.observe(forest, agent, goal, obs="tris", n_max=32)
    assert t["T"].shape == (32, 12) and t["mask"].shape == (32,) and t["nav"].shape == (7,)
    assert int(t["mask"].sum()) == min(32, len(forest.obstacle_triangles))
    r = hexnav.observe(forest, agent, goal, obs="raster", G=16, P=12, rho=0.3)
    assert r["global"].shape == (4, 16, 16) and r["local"].shape == (4, 12, 12)
    assert r["global"].dtype == np.float32
    assert r["global"].min() >= -1 and r["global"].max() <= 1
    assert r["global"][2].max() == 1 and r["global"][3].max() == 1, "agent and goal are marked"


def test_a_batch_of_agents_matches_single_observations(forest):
    agents = np.array([[0.2, 0.3], [0.5, 0.1], [0.9, 0.9]], np.float32)
    goal = np.array([0.6, 0.6], np.float32)
    batch = hexnav.observe(forest, agents, goal, M=8, K_cell=8)
    assert batch["E"].shape == (3, 8, 8, 12)
    for i in range(3):
        one = hexnav.observe(forest, agents[i], goal, M=8, K_cell=8)
        for k in one:
            np.testing.assert_array_equal(batch[k][i], one[k], err_msg=k)


@pytest.mark.parametrize(
    "agent, goal, kwargs, reason",
    [
        ([0.5, 0.5], [0.5, 0.5], {}, "no ego frame"),
        ([0.2, 0.2], [0.5, 0.5], {"M": 0}, "M = 0"),
        ([0.2, 0.2], [0.5, 0.5], {"s": -1}, "s = -1"),
        ([0.2, 0.2], [0.5, 0.5], {"colour": 1}, 'unknown setting "colour"'),
        ([0.2, 0.2, 0.2], [0.5, 0.5], {}, r"agent must have shape"),
        ([[0.2, 0.2]], [[0.5, 0.5], [0.1, 0.1]], {}, r"goal must have shape"),
        ([0.2, 0.2], [0.5, 0.5], {"obs": "nope"}, 'obs = "nope"'),
        ([0.2, 0.2], [0.5, 0.5], {"obs": "none"}, "no observation"),
    ],
)
def test_observe_rejects_bad_input(forest, agent, goal, kwargs, reason):
    with pytest.raises(hexnav.Error, match=reason):
        hexnav.observe(forest, agent, goal, **kwargs)


@pytest.mark.parametrize(
    "agent, goal, message",
    [
        ([np.inf, 0.5], [0.2, 0.2], r"agent = \(inf, 0.5\) is not finite"),
        ([1e300, 0.5], [0.2, 0.2], "agent .* is not finite"),
        ([0.5, 0.5], [0.2, -1e30], "goal .* is outside D"),
        ([1.5, 0.5], [0.2, 0.2], r"agent = \(1.5, 0.5\) is outside D = \[0, 1\]\^2"),
        ([[0.5, 0.5], [0.3, 2.0]], [0.2, 0.2], r"agent\[1\] = \(0.3, 2\) is outside D"),
    ],
)
def test_observe_rejects_points_that_are_not_finite_or_outside_d(forest, agent, goal, message):
    with pytest.raises(hexnav.Error, match=message):
        hexnav.observe(forest, agent, goal, M=6, K_cell=8)
