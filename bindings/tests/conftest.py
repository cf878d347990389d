"""Fixtures of the binding tests."""

import pytest

import hexnav


@pytest.fixture(scope="module")
def forest():
    return hexnav.generate_map("forest", 3, "simple")
