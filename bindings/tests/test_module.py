"""Tests of bindings/module.cpp: maps, observe, the low-level _BatchEnv."""

import json
import math
import pickle

import numpy as np
import pytest

import hexnav

# Small and fast: simple maps, a bounded set of two seeds of one generator.
SMALL = dict(generators=["forest"], regime="bounded", bounded_seeds=2, budget="simple")
cuda = pytest.mark.skipif(not hexnav.cuda_available(), reason="no CUDA device answers")


def signed_areas(triangles):
    a, b, c = triangles[:, 0:2], triangles[:, 2:4], triangles[:, 4:6]
    ab, ac = b - a, c - a
    return 0.5 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])


def snapshot(env):
    return {name: np.array(a, copy=True) for name, a in env.buffers().items()}


def assert_same_state(before, after):
    assert before.keys() == after.keys()
    for name in before:
        np.testing.assert_array_equal(before[name], after[name], err_msg=name)


@pytest.fixture(scope="module")
def forest():
    return hexnav.generate_map("forest", 3, "simple")


SQUARE = [[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]
SQUARE_IN_HOLE = [[0.2, 0.2], [0.2, 0.4], [0.4, 0.4], [0.4, 0.2]]

# ------------------------------------------------------------------- maps


def test_errors_are_value_errors():
    assert issubclass(hexnav.Error, ValueError)


def test_generated_maps_are_deterministic_and_tile_the_square(forest):
    again = hexnav.generate_map("forest", 3, "simple")
    np.testing.assert_array_equal(forest.obstacle_triangles, again.obstacle_triangles)
    for t in (forest.obstacle_triangles, forest.free_triangles):
        assert t.dtype == np.float32 and t.ndim == 2 and t.shape[1] == 6
        assert (signed_areas(t.astype(np.float64)) > 0).all(), "triangles are counter-clockwise"
    total = signed_areas(forest.obstacle_triangles.astype(np.float64)).sum() + signed_areas(
        forest.free_triangles.astype(np.float64)
    ).sum()
    assert total == pytest.approx(1.0, abs=1e-5)
    assert forest.obstacle_of_triangle.shape == (len(forest.obstacle_triangles),)
    assert forest.meta == {"generator": "forest", "seed": 3, "budget": "simple"}


def test_obstacles_are_polygons_with_outer_rings_and_holes(forest):
    obstacles = forest.obstacles
    assert len(obstacles) >= 1
    for p in obstacles:
        assert set(p) == {"outer", "holes"}
        assert p["outer"].dtype == np.float64 and p["outer"].shape[1] == 2 and len(p["outer"]) >= 3
        assert isinstance(p["holes"], list)
    holed = hexnav.make_map([{"outer": [[0.1, 0.1], [0.5, 0.1], [0.5, 0.5], [0.1, 0.5]], "holes": [SQUARE_IN_HOLE]}])
    assert len(holed.obstacles[0]["holes"]) == 1


def test_generators_cover_the_eight_families():
    assert hexnav.generator_names() == [
        "forest", "ruins", "hex-forest", "dungeon", "city", "office", "maze", "teotihuacan"
    ]
    m = hexnav.generate_map("maze", 1, "6x10")
    assert m.meta["generator"] == "maze"


def test_save_load_and_json_round_trip(forest, tmp_path):
    path = tmp_path / "forest.json"
    forest.save(path)
    loaded = hexnav.load_map(path)
    np.testing.assert_array_equal(loaded.obstacle_triangles, forest.obstacle_triangles)
    np.testing.assert_array_equal(loaded.free_triangles, forest.free_triangles)
    for a, b in zip(loaded.obstacles, forest.obstacles):
        np.testing.assert_array_equal(a["outer"], b["outer"])
    doc = json.loads(forest.to_json())
    assert doc["format"] == "hexnav-map/1" and len(doc["obstacles"]) == len(forest.obstacles)
    assert json.loads(path.read_text()) == doc
    parsed = hexnav.parse_map(forest.to_json())
    np.testing.assert_array_equal(parsed.obstacle_triangles, forest.obstacle_triangles)
    unpickled = pickle.loads(pickle.dumps(forest))
    np.testing.assert_array_equal(unpickled.obstacle_triangles, forest.obstacle_triangles)
    assert unpickled.meta == forest.meta


def test_a_missing_file_names_the_path(tmp_path):
    path = tmp_path / "nowhere" / "map.json"
    with pytest.raises(hexnav.Error, match="cannot open") as e:
        hexnav.load_map(path)
    assert str(path) in str(e.value)


def polygon_file(outer):
    return json.dumps({"format": "hexnav-map/1", "obstacles": [{"outer": outer}]})


@pytest.mark.parametrize(
    "text, reason",
    [
        ('{"format": "hexnav-map/1", "obstacles": [', "truncated JSON"),
        ('{"format": "hexnav-map/1", "obstacles": [{"outer": [[0.1, NaN]]}]}', "malformed JSON"),
        (polygon_file([[0.1, 0.1], [0.3, 0.3], [0.3, 0.1], [0.1, 0.3]]), "obstacle 0, ring 0.*intersects itself"),
        (polygon_file([[0.1, 0.1], [0.3, 0.1], [0.3, "a"]]), "obstacle 0, ring 0, vertex 2: y must be a number"),
        (polygon_file([[-1, -1], [2, -1], [2, 2], [-1, 2]]), "no free space"),
        ('{"format": "hexnav-map/9", "obstacles": []}', "unknown format"),
    ],
)
def test_malformed_files_raise_with_the_reason(tmp_path, text, reason):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(hexnav.Error, match=reason) as e:
        hexnav.load_map(str(path))
    assert str(path) in str(e.value)


@pytest.mark.parametrize(
    "obstacles, reason",
    [
        ([[[0.1, 0.1], [0.3, 0.3], [0.3, 0.1], [0.1, 0.3]]], "intersects itself"),
        ([{"outer": [[0.1, 0.1], [0.3, 0.1]]}], "at least 3"),
        ([{"outer": [[0.1, 0.1, 0.0], [0.3, 0.1, 0.0], [0.2, 0.3, 0.0]]}], r"shape \[n, 2\]"),
        ([{"outer": [[0.1, 0.1], [0.3]]}], "cannot be read"),
        ([{"outer": SQUARE, "colour": "red"}], 'unknown key "colour"'),
        ([{"holes": []}], 'no "outer"'),
        ([{"outer": SQUARE, "holes": 5}], "holes must be a list"),
        ("square", "must be a list of polygons"),
        ([[[0.1, 0.1], [0.3, 0.1], [float("nan"), 0.2]]], "not finite"),
    ],
)
def test_make_map_validates_raw_polygons(obstacles, reason):
    with pytest.raises(hexnav.Error, match=reason):
        hexnav.make_map(obstacles)


def test_make_map_builds_a_valid_map():
    m = hexnav.make_map([SQUARE])
    assert len(m.obstacles) == 1
    assert signed_areas(m.obstacle_triangles.astype(np.float64)).sum() == pytest.approx(0.04, abs=1e-6)


@pytest.mark.parametrize(
    "args, reason",
    [
        (("nope", 1, "simple"), 'unknown generator "nope"'),
        (("forest", 1, "abc"), 'budget "abc"'),
        (("forest", -1, "simple"), "seed = -1"),
    ],
)
def test_generate_map_rejects_bad_arguments(args, reason):
    with pytest.raises(hexnav.Error, match=reason):
        hexnav.generate_map(*args)


# ---------------------------------------------------------------- observe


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


# -------------------------------------------------------------- _BatchEnv

BUFFERS = {
    "state/position": ((2,), np.float32),
    "state/goal": ((2,), np.float32),
    "state/map_slot": ((), np.int32),
    "state/map_id": ((), np.int32),
    "state/step_count": ((), np.int32),
    "state/episode": ((), np.uint32),
    "state/difficulty": ((), np.float32),
    "outcome": ((), np.uint8),
    "reward": ((), np.float32),
    "terminated": ((), np.uint8),
    "truncated": ((), np.uint8),
    "final/position": ((2,), np.float32),
    "final/goal": ((2,), np.float32),
    "final/map_id": ((), np.int32),
    "obs/E": ((6, 8, 12), np.float32),
    "obs/tri_mask": ((6, 8), np.uint8),
    "obs/centers": ((6, 2), np.float32),
    "obs/cell_mask": ((6,), np.uint8),
    "obs/nav": ((7,), np.float32),
}


@pytest.fixture
def env():
    return hexnav._BatchEnv(num_envs=5, device="cpu", M=6, K_cell=8, seed=7, **SMALL)


def test_buffers_are_views_of_the_backend_memory(env):
    b = env.buffers()
    assert {k: (v.shape, v.dtype) for k, v in b.items()} == {k: ((5,) + s, t) for k, (s, t) in BUFFERS.items()}
    pointers = env.buffer_pointers()
    for name, a in b.items():
        assert a.__array_interface__["data"][0] == pointers[name], name
        assert a.flags.c_contiguous
    assert env.buffers()["obs/E"].__array_interface__["data"][0] == pointers["obs/E"], "the same memory every call"


def test_buffers_keep_the_env_alive():
    e = hexnav._BatchEnv(num_envs=2, device="cpu", **SMALL)
    position = e.buffers()["state/position"]
    expected = position.copy()
    del e
    np.testing.assert_array_equal(position, expected)


def test_config_reports_the_resolved_settings(env):
    c = env.config()
    assert c["device"] == "cpu" and c["num_envs"] == 5 and c["M"] == 6 and c["K_cell"] == 8
    assert c["budget"] == "simple" and c["regime"] == "bounded" and c["seed"] == 7
    assert env.num_envs == 5 and env.device == "cpu" and env.cuda_stream is None


def test_stepping_counts_and_the_curriculum(env):
    actions = np.zeros((5, 2), np.float32)
    for _ in range(3):
        env.step(actions)
    s = env.stats()
    for key in ("steps", "resets", "collisions", "successes", "truncations", "fresh_resets", "fresh_fraction",
                "maps_generated", "generation_seconds", "maps_per_second"):
        assert key in s, key
    assert s["steps"] == 15 and 0.0 <= s["fresh_fraction"] <= 1.0 and s["maps_generated"] == 2
    assert env.curriculum() == {"ema": pytest.approx(0.7), "mean": 0.0}
    assert (env.buffers()["state/step_count"] == 3).all()


def test_reset_with_a_seed_is_deterministic(env):
    env.reset(11)
    first = snapshot(env)
    rng = np.random.default_rng(0)
    env.step(rng.uniform(-1, 1, (5, 2)).astype(np.float32))
    env.reset(11)
    assert_same_state(first, snapshot(env))
    env.reset()  # the constructor's seed
    other = hexnav._BatchEnv(num_envs=5, device="cpu", M=6, K_cell=8, seed=7, **SMALL)
    assert_same_state(snapshot(other), snapshot(env))


def test_observe_on_step_false_leaves_the_observation_to_observe():
    e = hexnav._BatchEnv(num_envs=3, device="cpu", observe_on_step=False, M=6, K_cell=8, **SMALL)
    assert e.config()["observe_on_step"] is False
    nav = e.buffers()["obs/nav"]
    before = nav.copy()
    e.step(np.array([[1.0, 0.0]] * 3, np.float32))
    np.testing.assert_array_equal(nav, before)
    e.observe()
    np.testing.assert_array_equal(nav[:, 2:4], e.buffers()["state/position"])
    with pytest.raises(hexnav.Error, match="observe_on_step = 1 must be True or False"):
        hexnav._BatchEnv(num_envs=1, device="cpu", observe_on_step=1, **SMALL)


def test_out_of_range_actions_are_clipped():
    a = hexnav._BatchEnv(num_envs=3, device="cpu", seed=1, **SMALL)
    b = hexnav._BatchEnv(num_envs=3, device="cpu", seed=1, **SMALL)
    a.step(np.array([[1.0, -1.0]] * 3, np.float32))
    b.step(np.array([[100.0, -7.5]] * 3, np.float32))
    assert_same_state(snapshot(a), snapshot(b))


B = 5


@pytest.mark.parametrize(
    "actions, reason",
    [
        (np.zeros((B, 3), np.float32), r"got float32 \[5, 3\]"),
        (np.zeros((B - 1, 2), np.float32), r"got float32 \[4, 2\]"),
        (np.zeros((2 * B,), np.float32), r"got float32 \[10\]"),
        (np.zeros((B, 2), np.float64), r"got float64 \[5, 2\]"),
        (np.zeros((B, 2), np.int32), r"got int32 \[5, 2\]"),
        (np.asfortranarray(np.zeros((B, 2), np.float32)), "C-contiguous"),
        (np.zeros((B, 4), np.float32)[:, ::2], "C-contiguous"),
        ([[0.0, 0.0]] * B, "got a list"),
        (np.array([[0, 0]] * (B - 1) + [[np.nan, 0]], np.float32), r"actions\[4\]\[0\] = nan is not finite"),
        (np.array([[0, 0]] * (B - 1) + [[0, -np.inf]], np.float32), r"actions\[4\]\[1\] = -inf is not finite"),
    ],
)
def test_bad_actions_raise_and_change_no_state(env, actions, reason):
    before = snapshot(env)
    with pytest.raises(hexnav.Error, match=reason):
        env.step(actions)
    assert_same_state(before, snapshot(env))


def test_read_only_actions_are_accepted(env):
    actions = np.zeros((B, 2), np.float32)
    actions.flags.writeable = False
    env.step(actions)


@pytest.mark.parametrize(
    "settings, reason",
    [
        ({"M": 0}, "M = 0"),
        ({"s": -1}, "s = -1"),
        ({"K_cell": 0}, "K_cell = 0"),
        ({"R": -1}, "R = -1"),
        ({"generators": []}, "generator list is empty"),
        ({"generators": ["nope"]}, 'unknown generator "nope"'),
        ({"num_envs": 0}, "num_envs = 0"),
        ({"obs": "bogus"}, 'obs = "bogus"'),
        ({"regime": "sideways"}, 'regime = "sideways"'),
        ({"device": "tpu"}, 'device = "tpu"'),
        ({"budget": "huge"}, 'budget "huge"'),
        ({"colour": "red"}, 'unknown environment setting "colour"'),
        ({"t_max": "long"}, "t_max = 'long' must be an integer"),
        ({"M": 1.5}, "M = 1.5 must be an integer"),
        ({"seed": -1}, "seed = -1"),
        ({"alpha": float("nan")}, "alpha = nan"),
        ({"fixed_difficulty": 2.0}, "fixed_difficulty = 2"),
        ({"maps": [3]}, r"maps\[0\] is a int"),
        ({"maps": []}, "maps = \\[\\] is empty"),
    ],
)
def test_bad_settings_raise(settings, reason):
    kwargs = dict(num_envs=2, device="cpu", **SMALL)
    kwargs.update(settings)
    with pytest.raises(hexnav.Error, match=reason):
        hexnav._BatchEnv(**kwargs)


@pytest.mark.skipif(hexnav.cuda_available(), reason="a CUDA device answers")
def test_asking_for_cuda_without_a_device_is_a_clear_error():
    with pytest.raises(hexnav.Error, match="cuda"):
        hexnav._BatchEnv(num_envs=2, device="cuda", **SMALL)
    assert hexnav._BatchEnv(num_envs=2, device=None, **SMALL).device == "cpu"


def test_map_of_regenerates_the_maps_behind_map_ids():
    e = hexnav._BatchEnv(num_envs=4, device="cpu", generators=["forest", "ruins"], regime="bounded",
                         bounded_seeds=2, seed_base=10, budget="simple")
    # bounded ids: generator g, seed index i -> g * bounded_seeds + i
    expected = {0: ("forest", 10), 1: ("forest", 11), 2: ("ruins", 10), 3: ("ruins", 11)}
    for map_id, (generator, seed) in expected.items():
        np.testing.assert_array_equal(e.map_of(map_id).obstacle_triangles,
                                      hexnav.generate_map(generator, seed, "simple").obstacle_triangles)
    with pytest.raises(hexnav.Error, match="outside"):
        e.map_of(4)
    # unbounded ids: stream index n of seed S, rank r -> map seed (S * 256 + r) * 2^32 + n
    u = hexnav._BatchEnv(num_envs=2, device="cpu", generators=["forest", "ruins"], regime="unbounded",
                         pool_size=4, seed=2, rank=1, budget="simple")
    assert u.map_of(3).meta == {"generator": "ruins", "seed": ((2 * 256 + 1) << 32) + 3, "budget": "simple"}


def test_explicit_maps_are_the_pool(forest):
    square = hexnav.make_map([SQUARE])
    e = hexnav._BatchEnv(num_envs=6, device="cpu", maps=[forest, square], seed=3)
    assert set(e.buffers()["state/map_id"]) <= {0, 1}
    np.testing.assert_array_equal(e.map_of(1).obstacle_triangles, square.obstacle_triangles)
    assert e.config()["explicit_maps"] == 2


def test_the_observation_buffers_match_observe():
    e = hexnav._BatchEnv(num_envs=3, device="cpu", obs="tris", n_max=16, **SMALL)
    b = e.buffers()
    for i in range(3):
        m = e.map_of(int(b["state/map_id"][i]))
        o = hexnav.observe(m, b["state/position"][i], b["state/goal"][i], obs="tris", n_max=16)
        np.testing.assert_array_equal(b["obs/T"][i], o["T"])
        np.testing.assert_array_equal(b["obs/nav"][i], o["nav"])


# ------------------------------------------------------------------ CUDA


@cuda
def test_cuda_buffers_are_torch_tensors_over_the_backend_memory():
    torch = pytest.importorskip("torch")
    e = hexnav._BatchEnv(num_envs=5, device="cuda", M=6, K_cell=8, **SMALL)
    b, pointers = e.buffers(), e.buffer_pointers()
    for name, t in b.items():
        assert isinstance(t, torch.Tensor) and t.is_cuda, name
        assert t.data_ptr() == pointers[name], name
        assert tuple(t.shape) == (5,) + BUFFERS[name][0], name
    actions = torch.zeros((5, 2), dtype=torch.float32, device="cuda")
    for _ in range(100):
        e.step(actions)
    assert {name: t.data_ptr() for name, t in e.buffers().items()} == pointers
    assert int(b["state/step_count"].max()) <= 100


@cuda
def test_cuda_rejects_bad_actions_and_changes_no_state():
    torch = pytest.importorskip("torch")
    e = hexnav._BatchEnv(num_envs=4, device="cuda", **SMALL)

    def state():
        return {k: v.clone() for k, v in e.buffers().items()}

    before = state()
    bad = [
        (np.zeros((4, 2), np.float32), "CUDA tensor"),
        (torch.zeros((4, 2), dtype=torch.float64, device="cuda"), r"got float64 \[4, 2\]"),
        (torch.zeros((4, 3), dtype=torch.float32, device="cuda"), r"got float32 \[4, 3\]"),
        (torch.zeros((2, 4), dtype=torch.float32, device="cuda").t(), "C-contiguous"),
        (torch.tensor([[0, 0], [0, 0], [math.nan, 0], [0, 0]], dtype=torch.float32, device="cuda"), "not finite"),
    ]
    for actions, reason in bad:
        with pytest.raises(hexnav.Error, match=reason):
            e.step(actions)
        after = state()
        for k in before:
            assert torch.equal(before[k], after[k]), k


@cuda
def test_cuda_steps_without_waiting_when_the_caller_orders_the_streams():
    torch = pytest.importorskip("torch")
    waiting = hexnav._BatchEnv(num_envs=64, device="cuda", seed=5, **SMALL)
    ordered = hexnav._BatchEnv(num_envs=64, device="cuda", seed=5, **SMALL)
    env_stream = torch.cuda.ExternalStream(ordered.cuda_stream)
    assert ordered.cuda_stream != 0
    generator = torch.Generator(device="cuda").manual_seed(0)
    side = torch.cuda.Stream()
    for _ in range(20):
        with torch.cuda.stream(side):  # actions made on a stream of PyTorch's own
            actions = torch.rand((64, 2), device="cuda", generator=generator) * 2 - 1
        side.synchronize()
        waiting.step(actions)
        env_stream.wait_stream(side)  # the actions are complete before the step reads them
        ordered.step(actions, sync=False)
        side.wait_stream(env_stream)  # the step has run before the actions are freed or reused
    ordered.synchronize()
    for name, t in waiting.buffers().items():
        assert torch.equal(t, ordered.buffers()[name]), name


# ------------------------------------------------------------ issue 14: hardening


def test_state_views_are_read_only_and_the_others_stay_writable():
    env = hexnav._BatchEnv(num_envs=4, device="cpu", M=6, K_cell=8, **SMALL)
    b = env.buffers()
    for name, a in b.items():
        assert a.flags.writeable == (not name.startswith("state/")), name
    with pytest.raises(ValueError, match="read-only"):
        b["state/map_slot"][:] = 10**6
    with pytest.raises(ValueError, match="read-only"):
        b["state/position"][0] = np.nan
    env.step(np.zeros((4, 2), np.float32))  # nothing was written


@pytest.mark.parametrize(
    "settings, message",
    [
        (dict(num_envs=10**9), "num_envs = 1000000000"),
        (dict(num_envs=1, regime="unbounded", pool_size=10**8), "pool_size = 100000000"),
        (dict(num_envs=1, bounded_seeds=2**30), "bounded_seeds = 1073741824"),
        (dict(num_envs=1, M=10**6), "M = 1000000 must be <= 4096"),
        (dict(num_envs=1, K_cell=10**5), "K_cell = 100000 must be <= 4096"),
        (dict(num_envs=1, num_threads=10**6), "num_threads = 1000000 must be <= "),
        (dict(num_envs=1, generator_threads=1000), "generator_threads = 1000 must be <= "),
        (dict(num_envs=4, memory_limit_bytes=1000), "memory_limit_bytes = 1000 bytes"),
        (dict(num_envs=4, memory_limit_bytes=-1), "memory_limit_bytes = -1"),
        (dict(num_envs=4, memory_limit_bytes=True), "memory_limit_bytes = True must be an integer"),
    ],
)
def test_unbounded_sizes_and_thread_counts_are_refused_at_once(settings, message):
    import time

    t0 = time.monotonic()
    merged = dict(device="cpu", **SMALL)
    merged.update(settings)
    with pytest.raises(hexnav.Error, match=message.replace("(", r"\(")):
        hexnav._BatchEnv(**merged)
    assert time.monotonic() - t0 < 2.0


def test_memory_limit_bytes_is_a_setting_reported_in_the_config():
    env = hexnav._BatchEnv(num_envs=2, device="cpu", memory_limit_bytes=2**34, **SMALL)
    assert env.config()["memory_limit_bytes"] == 2**34


@pytest.mark.parametrize("bad", [[True, 0.5], ["0.1", 0.5], [0.5, b"1"], [np.True_, 0.5], [None, 0.5]])
def test_make_map_rejects_coordinates_that_are_not_numbers(bad):
    ring = [[0.4, 0.4], [0.6, 0.4], bad, [0.4, 0.6]]
    with pytest.raises(hexnav.Error, match="vertex 2: [xy] = .* not a number"):
        hexnav.make_map([ring])


def test_make_map_rejects_arrays_of_strings_and_bools():
    with pytest.raises(hexnav.Error, match="dtype"):
        hexnav.make_map([np.array(SQUARE).astype(str)])
    with pytest.raises(hexnav.Error, match="dtype"):
        hexnav.make_map([np.array(SQUARE) > 0.5])
    hexnav.make_map([np.array(SQUARE, dtype=np.float32)])
    hexnav.make_map([[[0, 0], [1, 0], [1, 1]], SQUARE])  # integers are numbers


def test_map_files_that_are_not_utf8_or_repeat_a_key_raise_hexnav_error(tmp_path):
    text = json.dumps({"format": "hexnav-map/1", "obstacles": [{"outer": SQUARE}], "meta": {"name": "X"}})
    bad = tmp_path / "latin1.json"
    bad.write_bytes(text.encode().replace(b'"X"', b'"caf\xe9"'))  # Latin-1, not UTF-8
    with pytest.raises(hexnav.Error, match=r"latin1.json: not UTF-8 text: byte 0xe9 at byte \d+"):
        hexnav.load_map(str(bad))
    nul = tmp_path / "nul.json"
    nul.write_bytes(text.encode() + b"\0garbage")
    with pytest.raises(hexnav.Error, match="a NUL byte"):
        hexnav.load_map(str(nul))
    with pytest.raises(hexnav.Error, match='duplicate key "format"'):
        hexnav.parse_map('{"format": "x", ' + text[1:])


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


def _open_map():
    return hexnav.make_map([[[0.9, 0.9], [0.95, 0.9], [0.95, 0.95], [0.9, 0.95]]])


def test_set_state_places_environments_and_recomputes_the_observation():
    m = _open_map()
    env = hexnav._BatchEnv(num_envs=4, device="cpu", maps=[m, m], M=6, K_cell=8, seed=1)
    env.step(np.zeros((4, 2), np.float32))
    env.set_state(np.array([2, 0], np.int32), np.array([[0.2, 0.3], [0.6, 0.5]], np.float32),
                  np.array([[0.7, 0.8], [0.1, 0.1]], np.float32), np.array([1, 0], np.int32))
    b = env.buffers()
    np.testing.assert_array_equal(b["state/position"][[2, 0]], np.array([[0.2, 0.3], [0.6, 0.5]], np.float32))
    np.testing.assert_array_equal(b["state/goal"][[2, 0]], np.array([[0.7, 0.8], [0.1, 0.1]], np.float32))
    np.testing.assert_array_equal(b["state/map_id"][[2, 0]], [1, 0])
    np.testing.assert_array_equal(b["state/step_count"][[2, 0]], [0, 0])
    assert b["state/step_count"][1] == 1
    expected = env.observe_states(np.array([1], np.int32), np.array([[0.2, 0.3]], np.float32),
                                  np.array([[0.7, 0.8]], np.float32))
    for name, a in expected.items():
        np.testing.assert_array_equal(b["obs/" + name][2], a[0], err_msg=name)


@pytest.mark.parametrize(
    "rows, message",
    [
        (([5], [[0.2, 0.2]], [[0.5, 0.5]], [0]), r"env_indices\[0\] = 5 is not an environment"),
        (([1, 1], [[0.2, 0.2], [0.3, 0.3]], [[0.5, 0.5], [0.6, 0.6]], [0, 0]), r"env_indices\[1\] = 1 repeats"),
        (([0], [[np.nan, 0.2]], [[0.5, 0.5]], [0]), r"positions\[0\] = \(nan, 0.2\) is not finite"),
        (([0], [[0.92, 0.93]], [[0.5, 0.5]], [1]), r"positions\[0\] = \(0.92, 0.93\) is outside D .* in or on an obstacle of map 1"),
        (([0], [[0.5, 0.5]], [[2.0, 0.5]], [0]), r"goals\[0\] = \(2, 0.5\) is outside D"),
        (([0], [[0.5, 0.5]], [[0.5, 0.5]], [0]), r"row 0: the goal \(0.5, 0.5\) equals the position"),
        (([0, 1], [[0.2, 0.2], [0.3, 0.3]], [[0.5, 0.5], [0.6, 0.6]], [0, 9]), r"map_ids\[1\] = 9 is not one of the 2 maps"),
    ],
)
def test_set_state_refuses_a_bad_row_and_writes_nothing(rows, message):
    m = _open_map()
    env = hexnav._BatchEnv(num_envs=4, device="cpu", maps=[m, m], M=6, K_cell=8)
    before = {k: v.copy() for k, v in env.buffers().items()}
    e, x, g, ids = rows
    with pytest.raises(hexnav.Error, match="set_state: " + message):
        env.set_state(np.array(e, np.int32), np.array(x, np.float32), np.array(g, np.float32), np.array(ids, np.int32))
    for k, v in env.buffers().items():
        np.testing.assert_array_equal(v, before[k], err_msg=k)


def test_set_state_checks_its_arrays():
    m = _open_map()
    env = hexnav._BatchEnv(num_envs=2, device="cpu", maps=[m], M=6, K_cell=8)
    x = np.array([[0.2, 0.2]], np.float32)
    with pytest.raises(hexnav.Error, match=r"env_indices must be a int32 \[N\]"):
        env.set_state(np.array([0], np.int64), x, x + 0.1, np.array([0], np.int32))
    with pytest.raises(hexnav.Error, match=r"goals must be a float32 \[1, 2\]"):
        env.set_state(np.array([0], np.int32), x, np.zeros((2, 2), np.float32), np.array([0], np.int32))
    with pytest.raises(hexnav.Error, match=r"positions must be a float32 \[1, 2\] .*\(strided\)"):
        env.set_state(np.array([0], np.int32), np.zeros((1, 4), np.float32)[:, ::2], x, np.array([0], np.int32))
