"""What the binding tests share: small fast settings, state snapshots, and
polygons."""

import numpy as np
import pytest

import hexnav

# Small and fast: simple maps, a bounded set of two seeds of one generator.
SMALL = dict(generators=["forest"], regime="bounded", bounded_seeds=2, budget="simple")
cuda = pytest.mark.skipif(not hexnav.cuda_available(), reason="no CUDA device answers")

SQUARE = [[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]
SQUARE_IN_HOLE = [[0.2, 0.2], [0.2, 0.4], [0.4, 0.4], [0.4, 0.2]]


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
