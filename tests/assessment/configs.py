"""Small configs on the bundled models, shared by the engine and web tests."""

from __future__ import annotations

import copy

#: The suggestion's checks at a test's scale: a holdout of 6 points and a falsification search
#: of 30 runs. The defaults (50 points, 200 runs) cost the summary of a 2-scenario FOPDT run
#: 4.1 s CPU against 0.6 s; the tests of the checks themselves ask for their own sizes.
LEAN_SUGGESTION = {"holdout": {"n_points": 6}, "falsification": {"evaluations": 30}}


def fopdt_config(
    n: int = 4, *, name: str = "FOPDT loop", evaluations: int = 30, lean: bool = True
) -> dict:
    """A fast config on the bundled first-order-plus-dead-time model (~50 ms per scenario);
    with ``lean`` the suggestion's checks at a test's scale (:data:`LEAN_SUGGESTION`), else
    at their defaults."""
    config = {
        "name": name,
        "system": {"model": "fopdt", "y": "y", "u": "u"},
        "controller": {"type": "pid", "kp": 1.0, "ti": 100.0},
        "doe": {
            "n_scenarios": n,
            "setpoint": {"function": "step", "initial": 10.0, "final": {"min": 15.0, "max": 30.0}},
            "disturbances": [
                {"variable": "d", "function": "constant", "value": {"min": -2.0, "max": 2.0}}
            ],
        },
        "simulation": {
            "time": 900,
            "initialization_time": 300,
            "step": 1.0,
            "reference": {"max_evaluations": evaluations},
        },
    }
    if lean:
        config["suggestion"] = copy.deepcopy(LEAN_SUGGESTION)
    return config


def bacnet_config(port: int, *, window: float = 100.0, n: int = 4, **controller) -> dict:
    """The reheater's pump loop with a DDC controller over BACnet on 127.0.0.1:``port``,
    lock-step at pacing 10, over a short window after the step (``window`` s)."""
    return {
        "name": "pump loop over BACnet",
        "system": {"type": "reheater-pump-loop"},
        "controller": {
            "type": "bacnet",
            "port": port,
            "pacing": 10,
            "sampling": "write",
            "step_timeout": 5,
            "connect_timeout": 30,
            **controller,
        },
        "doe": {"n_scenarios": n},
        "simulation": {
            "time": 1800.0 + window,
            "initialization_time": 1800.0,
            "reference": {"max_evaluations": 12},
        },
        "suggestion": {"holdout": {"n_points": 0}, "falsification": {"evaluations": 0}},
    }
