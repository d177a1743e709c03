"""What a config would cost to run, checked before it runs: steps per simulation and
simulated steps in all.

A run of one scenario is about ``max_evaluations`` reference simulations plus the tested run
and the re-simulation of the best reference (the initialisation's steady-state search and the
summary's verification add a few more; a reference search still gaining at its budget may
polish on up to ``reference.EXTEND`` times it, which the estimate leaves out: it is the
typical cost, not a bound). Each simulation holds arrays of its steps in memory,
so its length is limited too. Limits: ``$LOOPCHECK_MAX_STEPS_PER_RUN`` (default 10 million
steps: about 1 GB of arrays) and ``$LOOPCHECK_MAX_SIMULATED_STEPS`` (default 1e10 steps: hours
of CPU time at about a microsecond per step of a small FMU).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from assessment import environment
from assessment.errors import ConfigIssue

#: Simulations of a scenario beside its reference budget: the tested run, the best reference.
EXTRA_RUNS = 2


def estimate(data: Mapping[str, Any]) -> dict[str, float]:
    """{"steps_per_run", "runs", "steps"} of a config with its defaults filled in."""
    sim, doe = data["simulation"], data["doe"]
    steps_per_run = float(sim["time"]) / float(sim["step"])
    runs = float(doe["n_scenarios"]) * (float(sim["reference"]["max_evaluations"]) + EXTRA_RUNS)
    return {"steps_per_run": steps_per_run, "runs": runs, "steps": steps_per_run * runs}


def cost_issues(data: Mapping[str, Any]) -> list[ConfigIssue]:
    """Issues naming the fields when a run would be too long or too large."""
    per_run = environment.max_steps_per_run()
    total = environment.max_simulated_steps()
    sim = data["simulation"]
    if not float(sim["step"]) > 0:
        return []  # the schema's own check names it
    e = estimate(data)
    issues = []
    if e["steps_per_run"] > per_run:
        issues.append(
            ConfigIssue(
                "/simulation/step",
                f"/simulation/time {sim['time']:g} s / /simulation/step {sim['step']:g} s = "
                f"{e['steps_per_run']:.3g} steps per simulation, more than the limit of "
                f"{per_run:.3g} (LOOPCHECK_MAX_STEPS_PER_RUN): use a longer step or a shorter time",
            )
        )
    elif e["steps"] > total:
        issues.append(
            ConfigIssue(
                "/simulation",
                f"the run would simulate about {e['steps']:.3g} steps ({e['steps_per_run']:.3g} "
                f"steps per simulation from /simulation/time and /simulation/step, x "
                f"(/simulation/reference/max_evaluations "
                f"{sim['reference']['max_evaluations']} + {EXTRA_RUNS}) simulations x "
                f"/doe/n_scenarios {data['doe']['n_scenarios']}), more than the limit of "
                f"{total:.3g} (LOOPCHECK_MAX_SIMULATED_STEPS)",
            )
        )
    return issues
