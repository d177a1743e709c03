"""An FMU built from our own C that crashes, hangs or allocates without end (model.json,
faulty.c): the fopdt model with a fault."""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent

#: Values of the FMU's ``fault`` parameter.
CRASH, HANG, ALLOCATE = 1, 2, 3


def build(out_dir: Path, fmi_version: str = "2.0") -> Path:
    """The faulty FMU of ``fmi_version`` built into ``out_dir``; returns its path."""
    from models.builder import build_fmu
    from models.spec import load_spec

    out_dir.mkdir(parents=True, exist_ok=True)
    return build_fmu(load_spec("faulty", directory=HERE), fmi_version, out_dir)


def config(fmu: Path, fault: int, *, fault_time: float = 700.0, fault_d: float = -1e300) -> dict:
    """The four scenarios of ``configs.fopdt_config`` (0-900 s, d in [-2, 2] K) on the faulty
    FMU: ``fault`` from ``fault_time`` (s) on while d > ``fault_d``."""
    from tests.assessment.configs import fopdt_config

    out = fopdt_config(4, name="faulty loop", evaluations=20)
    out["system"] = {
        "fmu": str(fmu),
        "y": "y",
        "u": "u",
        "parameters": {"fault": float(fault), "fault_time": fault_time, "fault_d": fault_d},
    }
    # The faults under test are the scenarios'; a holdout sample or the falsification search
    # would meet them again in the summary (their own checks are tested in
    # tests/assessment/test_holdout.py and test_falsification.py).
    out["suggestion"] = {"holdout": {"n_points": 0}, "falsification": {"evaluations": 0}}
    return out
