"""Tests of bindings/module.cpp: the module, its error type and the areas it
registers."""

import hexnav
from hexnav import _hexnav


def test_errors_are_value_errors():
    assert issubclass(hexnav.Error, ValueError)


def test_every_area_is_registered():
    areas = {
        "maps.cpp": ["Map", "load_map", "parse_map", "generate_map", "make_map", "generator_names"],
        "settings.cpp": ["env_settings", "env_settings_doc", "config_json", "config_from_json"],
        "observations.cpp": ["observe"],
        "environment.cpp": ["_BatchEnv", "cuda_available"],
    }
    for area, names in areas.items():
        for name in names:
            assert hasattr(_hexnav, name), (area, name)
    assert isinstance(hexnav.__version__, str) and hexnav.__version__
