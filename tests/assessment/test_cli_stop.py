"""A run stopped from outside (SIGINT, SIGTERM, its time limit) still ends with its results:
results.json, scenarios.csv and report.html with the scenarios done and "summary incomplete"
instead of the suggestion; the summary's progress is printed as it goes."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from assessment.cli import main
from tests.assessment.test_any_fmu_verdicts import loop

ROOT = Path(__file__).resolve().parents[2]


def tank_run(tank_fmu, tmp_path, **holdout) -> tuple:
    config = loop(tank_fmu, "level", "u", (1.0, 1.2), (1.3, 1.5), kp=20.0, ti=300.0,
                  action="reverse", n=3)  # fmt: skip
    config["simulation"].update(time=1500.0, initialization_time=600.0)
    config["suggestion"] = {"holdout": {"n_points": 60, **holdout}}
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(config))
    return path, tmp_path / "out"


def outputs_of(out) -> dict:
    assert (out / "scenarios.csv").is_file()
    assert "summary incomplete" in (out / "report.html").read_text()
    return json.loads((out / "results.json").read_text())


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.slow
def test_a_run_stopped_during_its_summary_writes_its_results(tank_fmu, tmp_path, sig):
    # The largest holdout keeps the summary going for about 30 s after the line the signal
    # follows (3 s with 60 points): on a busy machine the run could end before this test
    # has read the line and sent the signal.
    path, out = tank_run(tank_fmu, tmp_path, n_points=2000)
    proc = subprocess.Popen(
        [sys.executable, "-m", "assessment", "run", str(path), "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    progress = []
    for line in proc.stderr:  # the summary's progress: stop once its first batch is done
        progress.append(line)
        if line.startswith("summary:") and "runs" in line:
            proc.send_signal(sig)
            break
    rest, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert any(line.startswith("summary: 3 scenarios done") for line in progress)
    document = outputs_of(out)
    summary = document["summary"]
    assert [s["status"] for s in document["scenarios"]] == ["ok"] * 3
    assert summary["suggestion_error"]["code"] == "summary_incomplete"
    said = f"summary incomplete: the run was stopped by {sig.name}"
    assert summary["suggestion_error"]["message"].startswith(said)
    assert "(every scenario done)" in summary["suggestion_error"]["message"]
    assert said in err and "suggested PID" not in rest


def test_a_time_limit_marks_what_it_skipped(tank_fmu, tmp_path, capsys):
    path, out = tank_run(tank_fmu, tmp_path)
    code = main(["run", str(path), "--out", str(out), "--quiet", "--time-limit", "0.05"])
    document = outputs_of(out)
    not_run = [
        s for s in document["scenarios"] if (s.get("error") or {}).get("code") == "run_stopped"
    ]
    assert not_run, "a 0.05 s limit stops before the first scenario is done"
    assert (
        not_run[0]["error"]["message"] == "not run: the run was stopped at its time limit of 0.05 s"
    )
    message = document["summary"]["suggestion_error"]["message"]
    assert f"({len(not_run)} of 3 scenarios not run)" in message
    assert code == (3 if len(not_run) == 3 else 0)
    assert "summary incomplete" in capsys.readouterr().err


def test_the_config_holds_the_time_limit(tank_fmu, tmp_path):
    path, out = tank_run(tank_fmu, tmp_path)
    config = json.loads(path.read_text())
    config["simulation"]["time_limit"] = 0.05
    path.write_text(json.dumps(config))
    main(["run", str(path), "--out", str(out), "--quiet"])
    assert "time limit of 0.05 s" in outputs_of(out)["summary"]["suggestion_error"]["message"]
