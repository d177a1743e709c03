"""Bundled system types: partial configs that a config names, e.g. ``"system": "fopdt"``.

Each system type follows ``assessment/config/schema/config.schema.json``: the model and its variable
mapping (``system``), the operating boundaries (``doe``) and simulation times with the bounds
of the reference PID (``simulation``). The config loader deep-merges the user's config over
it, so the user can override each value. The defaults are "values based on experience"
(paper, section 2.3); the reheater's are those of the paper's section 3.3 and Table 3.
"""

from __future__ import annotations

import copy

_AIR_FLOW = 7500.0 / 3600.0  # m3/s, the paper's air volume flow

_REHEATER_OUTPUTS = [
    "T_air_out",
    "T_f_out",
    "V_flow_primary",
    "T_return",
    "Q_flow",
    "pump_command",
    "valve_command",
]


def _step_design(
    n: int, setpoint: tuple[float, float], disturbance: str, value: tuple[float, float]
) -> dict:
    """The paper's design (section 2.1): a setpoint step whose start and end values lie in
    ``setpoint`` and one constant disturbance input within ``value``, sampled by LHS."""
    return {
        "n_scenarios": n,
        "method": "lhs",
        "setpoint": {
            "function": "step",
            "initial": {"min": setpoint[0], "max": setpoint[1]},
            "final": {"min": setpoint[0], "max": setpoint[1]},
        },
        "disturbances": [
            {
                "variable": disturbance,
                "function": "constant",
                "value": {"min": value[0], "max": value[1]},
            }
        ],
    }


def _suggestion(amplitude: float, reversals: float, inputs: dict[str, tuple[float, float]]) -> dict:
    """Constraints of the suggestion and its holdout: an oscillation ``amplitude`` acceptable
    in y (unit of y; an overshoot below 0.1 passes on any step), the actuator reversals per hour a plant of this kind tolerates, and the
    ranges (min, max) of the inputs the DOE holds constant, varied in the holdout."""
    return {
        "constraints": {
            "max_overshoot": 10.0,
            "overshoot_floor": 0.1,
            "max_reversals_per_hour": reversals,
            "oscillation": {"amplitude": amplitude},
        },
        "holdout": {"inputs": {k: {"min": lo, "max": hi} for k, (lo, hi) in inputs.items()}},
    }


SYSTEM_TYPES: dict[str, dict] = {
    "reheater-pump-loop": {
        "title": "AHU reheater: pump loop (air outlet temperature by pump speed)",
        "description": (
            "The paper's pump control loop: the pump speed (0-100 %) controls the air outlet "
            "temperature T_air_out. The valve loop is held at T_f_set = 320.65 K by the "
            "reheater's internal PI (Kp = 1 %/K, Ti = 180 s). Scenarios: a setpoint step "
            "within 290-298 K and a constant air inlet temperature within 285-295 K "
            "(Table 3); 3600 s with the step at 1800 s (section 3.3)."
        ),
        "config": {
            "system": {
                "model": "reheater",
                "y": "T_air_out",
                "u": "pump_speed",
                "inputs": {"V_air": _AIR_FLOW, "T_supply": 333.15},
                "parameters": {"pump_control": 0, "valve_control": 1, "T_f_set": 320.65},
                "outputs": [o for o in _REHEATER_OUTPUTS if o != "T_air_out"],
            },
            "doe": _step_design(20, (290.0, 298.0), "T_air_in", (285.0, 295.0)),
            "simulation": {
                "time": 3600.0,
                "initialization_time": 1800.0,
                "step": 1.0,
                "reference": {"kp": [0.5, 50.0], "ti": [30.0, 1500.0], "td": [0.0, 100.0]},
            },
            "suggestion": _suggestion(
                0.2, 20.0, {"V_air": (0.5 * _AIR_FLOW, _AIR_FLOW), "T_supply": (328.15, 338.15)}
            ),
        },
    },
    "reheater-valve-loop": {
        "title": "AHU reheater: valve loop (forward water temperature by the mixing valve)",
        "description": (
            "The paper's valve control loop: the mixing valve (0-100 %) controls the forward "
            "water temperature into the coil T_f_out. The pump loop is held at T_air_set = "
            "290.65 K by the reheater's internal PI (Kp = 11.25 %/K, Ti = 300 s) with the air "
            "inlet at 289.15 K. Scenarios: a setpoint step within 296-304 K and a constant "
            "supply water temperature within 328-338 K; 3600 s with the step at 1800 s."
        ),
        "config": {
            "system": {
                "model": "reheater",
                "y": "T_f_out",
                "u": "valve_position",
                "inputs": {"V_air": _AIR_FLOW, "T_air_in": 289.15},
                "parameters": {"pump_control": 1, "valve_control": 0, "T_air_set": 290.65},
                "outputs": [o for o in _REHEATER_OUTPUTS if o != "T_f_out"],
            },
            "doe": _step_design(20, (296.0, 304.0), "T_supply", (328.15, 338.15)),
            "simulation": {
                "time": 3600.0,
                "initialization_time": 1800.0,
                "step": 1.0,
                "reference": {"kp": [0.1, 20.0], "ti": [20.0, 2000.0], "td": [0.0, 100.0]},
            },
            "suggestion": _suggestion(
                0.2, 20.0, {"T_air_in": (285.0, 295.0), "V_air": (0.5 * _AIR_FLOW, _AIR_FLOW)}
            ),
        },
    },
    "room-radiator": {
        "title": "Room heated by a radiator on a valve",
        "description": (
            "A heating circuit with a slow zone: the radiator valve (0-100 %) controls the room "
            "temperature T_room. Scenarios: a setpoint step within 291-295 K (e.g. the end of "
            "a night setback) and a constant outdoor temperature within 263-283 K; 6 h with "
            "the step after 1 h, 10 s communication step."
        ),
        "config": {
            "system": {
                "model": "room",
                "y": "T_room",
                "u": "valve_position",
                "inputs": {"T_supply": 333.15, "Q_gains": 0.0},
                "parameters": {},
                "outputs": ["T_return", "Q_flow", "V_flow"],
            },
            "doe": _step_design(10, (291.15, 295.15), "T_out", (263.15, 283.15)),
            "simulation": {
                "time": 21600.0,
                "initialization_time": 3600.0,
                "step": 10.0,
                "reference": {"kp": [1.0, 100.0], "ti": [120.0, 7200.0], "td": [0.0, 600.0]},
            },
            "suggestion": _suggestion(0.2, 6.0, {"T_supply": (323.15, 343.15)}),
        },
    },
    "fopdt": {
        "title": "First-order plus dead time",
        "description": (
            "A loop identified as gain, time constant and dead time (defaults K = 0.5 K/%, "
            "T = 120 s, L = 20 s around 288.15 K). Scenarios: a setpoint step within "
            "293-313 K and a constant load disturbance within -5..5 K; 1200 s with the step "
            "at 300 s. Override system.parameters with your own K, T, L."
        ),
        "config": {
            "system": {
                "model": "fopdt",
                "y": "y",
                "u": "u",
                "inputs": {},
                "parameters": {"K": 0.5, "T": 120.0, "L": 20.0, "y_offset": 288.15},
                "outputs": ["u_delayed"],
            },
            "doe": _step_design(8, (293.15, 313.15), "d", (-5.0, 5.0)),
            "simulation": {
                "time": 1200.0,
                "initialization_time": 300.0,
                "step": 1.0,
                "reference": {"kp": [0.1, 50.0], "ti": [5.0, 1000.0], "td": [0.0, 100.0]},
            },
            "suggestion": _suggestion(0.2, 20.0, {}),
        },
    },
}


def system_type(name: str) -> dict:
    """The partial config of a bundled system type (a fresh deep copy). KeyError if unknown."""
    return copy.deepcopy(SYSTEM_TYPES[name]["config"])


def list_system_types() -> list[dict]:
    """Every bundled system type: name, title, description, model."""
    return [
        {
            "name": name,
            "title": entry["title"],
            "description": entry["description"],
            "model": entry["config"]["system"]["model"],
        }
        for name, entry in SYSTEM_TYPES.items()
    ]
