"""Verdicts that hold on FMUs with other tools' habits, built from our C (tests/fmus): numbered
log categories, a start that is not steady at the output's limit, a plant that does not
respond, a declared stop time shorter than the holdout's horizon; each with its verdict and
the exit code of ``run``."""

from __future__ import annotations

import copy
import json

import pytest

from assessment import fmu_description
from assessment.cli import EXIT_NONE_ASSESSED, EXIT_OK, main


def run(tmp_path, config, *extra):
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(config))
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--quiet", *extra])
    return code, out


def scenarios(out):
    return json.loads((out / "results.json").read_text())["scenarios"]


def loop(fmu, y, u, r0, r1, *, kp, ti, action="direct", n=2, **system) -> dict:
    return copy.deepcopy(
        {
            "name": "test loop",
            "system": {"fmu": str(fmu), "y": y, "u": u, **system},
            "controller": {"type": "pid", "kp": kp, "ti": ti, "action": action},
            "doe": {
                "n_scenarios": n,
                "seed": 3,
                "setpoint": {
                    "function": "step",
                    "initial": {"min": r0[0], "max": r0[1]},
                    "final": {"min": r1[0], "max": r1[1]},
                },
            },
            "simulation": {
                "time": 600.0,
                "initialization_time": 300.0,
                "step": 1.0,
                "reference": {"max_evaluations": 10},
            },
            "suggestion": {"holdout": {"n_points": 3}},
        }
    )


# --------------------------------------------------------------------------- the FMU's words


def test_numbered_log_categories_switch_on_their_lowest_levels(test_fmu):
    info = fmu_description.describe_model(test_fmu("levels"))
    assert fmu_description.debug_categories(info) == ["logLevel1", "logLevel2"]


def test_an_fmu_that_logs_under_numbered_categories_says_why_it_failed(tmp_path, test_fmu, capsys):
    config = loop(
        test_fmu("levels"), "level", "u", (1.0, 1.2), (1.3, 1.5), kp=20.0, ti=300.0,
        action="reverse", parameters={"h_max": 1.25},
    )  # fmt: skip
    code, out = run(tmp_path, config)
    assert code == EXIT_NONE_ASSESSED
    for s in scenarios(out):
        assert "the tank overflows: level" in s["error"]["message"]
    assert "the tank overflows" in capsys.readouterr().err
