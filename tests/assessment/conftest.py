"""Fixtures of the engine tests: a real FMU from the model library and small configs around it."""

from __future__ import annotations

import copy

import pytest

from tests.assessment.configs import LEAN_SUGGESTION


@pytest.fixture(scope="session")
def fopdt_fmu():
    from models import fmu_path

    return fmu_path("fopdt")


def fopdt_loop(fmu) -> dict:
    """A quick loop on the FMU at ``fmu``: FOPDT K = 0.5 K/%, T = 120 s, L = 20 s around
    288.15 K; 900 s windows (a new dict at each call)."""
    return {
        "name": "FOPDT test loop",
        "system": {
            "fmu": str(fmu),
            "y": "y",
            "u": "u",
            "parameters": {"K": 0.5, "T": 120.0, "L": 20.0, "y_offset": 288.15},
        },
        "controller": {"type": "pid", "kp": 1.0, "ti": 400.0},
        "doe": {
            "n_scenarios": 4,
            "seed": 7,
            "setpoint": {
                "function": "step",
                "initial": {"min": 292.0, "max": 296.0},
                "final": {"min": 292.0, "max": 296.0},
            },
            "disturbances": [
                {"variable": "d", "function": "constant", "value": {"min": -2.0, "max": 2.0}}
            ],
        },
        "simulation": {
            "time": 1500.0,
            "initialization_time": 600.0,
            "step": 1.0,
            "reference": {
                "kp": [0.1, 50.0],
                "ti": [10.0, 2000.0],
                "td": [0.0, 60.0],
                "max_evaluations": 60,
            },
        },
        "suggestion": copy.deepcopy(LEAN_SUGGESTION),
    }


@pytest.fixture
def fopdt_config(fopdt_fmu):
    """:func:`fopdt_loop` on the bundled FOPDT FMU."""
    return fopdt_loop(fopdt_fmu)


@pytest.fixture(scope="session")
def tank_fmu(tmp_path_factory):
    """The test tank (tests/fmus/tank): level in m, falls as the outlet valve opens."""
    from tests.fmus import build_test_fmu

    return build_test_fmu("tank", tmp_path_factory.mktemp("tank"))


@pytest.fixture
def tank_config(tank_fmu):
    """A level loop on the tank (reverse-acting: more opening, lower level); 900 s windows."""
    return copy.deepcopy(
        {
            "name": "tank level loop",
            "system": {"fmu": str(tank_fmu), "y": "level", "u": "u"},
            "controller": {"type": "pid", "kp": 20.0, "ti": 300.0, "action": "reverse"},
            "doe": {
                "n_scenarios": 3,
                "seed": 3,
                "setpoint": {
                    "function": "step",
                    "initial": {"min": 1.0, "max": 1.2},
                    "final": {"min": 1.3, "max": 1.5},
                },
                "disturbances": [
                    {
                        "variable": "q_in",
                        "function": "constant",
                        "value": {"min": 0.004, "max": 0.006},
                    }
                ],
            },
            "simulation": {
                "time": 1500.0,
                "initialization_time": 600.0,
                "step": 1.0,
                "reference": {
                    "kp": [1.0, 500.0],
                    "ti": [10.0, 2000.0],
                    "td": [0.0, 60.0],
                    "max_evaluations": 30,
                },
            },
        }
    )


@pytest.fixture(scope="session")
def overwrite_fmus(tmp_path_factory):
    """FMI version -> the test plant whose actuator is overwritten while a Boolean input is
    true, with Float32 and Int32 ports (tests/fmus/overwrite)."""
    from tests.fmus import build_test_fmu

    out = tmp_path_factory.mktemp("overwrite")
    return {v: build_test_fmu("overwrite", out, fmi_version=v) for v in ("2.0", "3.0")}


@pytest.fixture
def overwrite_config(overwrite_fmus):
    """A heating loop on the overwrite plant (K = 0.2 K/%, T = 120 s), the FMI 2.0 build, u
    the overwrite value; 900 s windows."""
    return copy.deepcopy(
        {
            "name": "overwrite loop",
            "system": {"fmu": str(overwrite_fmus["2.0"]), "y": "y", "u": "u_ove"},
            "controller": {"type": "pid", "kp": 5.0, "ti": 200.0},
            "doe": {
                "n_scenarios": 2,
                "seed": 3,
                "setpoint": {
                    "function": "step",
                    "initial": {"min": 292.0, "max": 294.0},
                    "final": {"min": 295.0, "max": 297.0},
                },
            },
            "simulation": {
                "time": 1500.0,
                "initialization_time": 600.0,
                "step": 1.0,
                "reference": {"max_evaluations": 20},
            },
        }
    )


@pytest.fixture(scope="session")
def built_fmu(tmp_path_factory):
    """build(name, fmi_version="2.0") -> the path of tests/fmus/<name> built once per
    session."""
    from tests.fmus import build_test_fmu

    out = tmp_path_factory.mktemp("test-fmus")
    built: dict[tuple[str, str], object] = {}

    def build(name: str, fmi_version: str = "2.0"):
        key = (name, fmi_version)
        if key not in built:
            built[key] = build_test_fmu(name, out, fmi_version=fmi_version)
        return built[key]

    return build
