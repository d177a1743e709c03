"""The command line as a user runs it: exit codes, messages and the files it writes."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import zipfile

import pytest

from assessment.cli import main


def write(tmp_path, config, name="cfg.json"):
    path = tmp_path / name
    path.write_text(json.dumps(config))
    return path


def test_schema_prints_the_json_schema(capsys):
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out)["title"].startswith("Loopcheck")


def test_validate_accepts_a_good_config(tmp_path, fopdt_config, capsys):
    assert main(["validate", str(write(tmp_path, fopdt_config))]) == 0
    assert "valid" in capsys.readouterr().out


def test_validate_exits_2_with_every_error(tmp_path, fopdt_config, capsys):
    fopdt_config["doe"]["n_scenarios"] = -1
    fopdt_config["system"]["y"] = "yy"
    fopdt_config["controller"]["kp"] = "x"
    assert main(["validate", str(write(tmp_path, fopdt_config))]) == 2
    err = capsys.readouterr().err
    assert "/doe/n_scenarios" in err and "/controller/kp" in err


def test_validate_names_an_unknown_variable_with_close_matches(tmp_path, fopdt_config, capsys):
    fopdt_config["system"]["y"] = "yy"
    assert main(["validate", str(write(tmp_path, fopdt_config))]) == 2
    err = capsys.readouterr().err
    assert "/system/y" in err and "'yy'" in err and "'y'" in err


def test_validate_unreadable_file(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "none.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda p: p.write_text("not a zip"), "not an FMU"),
        (lambda p: zipfile.ZipFile(p, "w").writestr("readme.txt", "x"), "modelDescription.xml"),
    ],
)
def test_a_broken_fmu_is_one_clear_message(tmp_path, fopdt_config, capsys, make, words):
    bad = tmp_path / "broken.fmu"
    make(bad)
    fopdt_config["system"]["fmu"] = str(bad)
    assert main(["run", str(write(tmp_path, fopdt_config)), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "broken.fmu" in err and words in err
    assert "Traceback" not in err


@pytest.mark.slow
def test_run_writes_results_csv_series_and_an_offline_report(tmp_path, fopdt_config):
    fopdt_config["doe"]["n_scenarios"] = 3
    cfg = write(tmp_path, fopdt_config)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "assessment", "run", str(cfg), "--out", str(out), "--workers", "2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["simulation"]["reference"]["method"] == "auto"  # defaults written
    assert len(results["fmu_sha256"]) == 64 and results["seed"] == 7
    assert [s["index"] for s in results["scenarios"]] == [0, 1, 2]
    assert all(s["status"] == "ok" and 0 < s["eta"] <= 1 for s in results["scenarios"])
    assert results["summary"]["suggestion"]["kp"] > 0
    with (out / "scenarios.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["eta"]) for r in rows] == [s["eta"] for s in results["scenarios"]]
    with (out / "timeseries" / "scenario_000.csv").open() as fh:
        series = list(csv.DictReader(fh))
    assert len(series) == 901 and float(series[0]["time"]) == 600.0
    html = (out / "report.html").read_text()
    assert '<script src="http' not in html and "Plotly" in html
    assert "report:" in proc.stdout


@pytest.mark.slow
def test_workers_give_the_same_results_as_one_process(tmp_path, fopdt_config):
    fopdt_config["doe"]["n_scenarios"] = 2
    cfg = write(tmp_path, fopdt_config)
    for n in (1, 2):
        assert (
            main(
                ["run", str(cfg), "--out", str(tmp_path / f"w{n}"), "--workers", str(n), "--quiet"]
            )
            == 0
        )
    one = json.loads((tmp_path / "w1" / "results.json").read_text())
    two = json.loads((tmp_path / "w2" / "results.json").read_text())
    assert one["scenarios"] == two["scenarios"] and one["summary"] == two["summary"]


def test_an_output_folder_that_cannot_be_written_is_one_message(tmp_path, fopdt_config, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    fopdt_config["doe"]["n_scenarios"] = 1
    code = main(
        ["run", str(write(tmp_path, fopdt_config)), "--out", str(blocker / "out"), "--quiet"]
    )
    assert code == 1
    err = capsys.readouterr().err
    assert "cannot write the results" in err and "Traceback" not in err


# -- the worker processes ------------------------------------------------------------------------


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.slow
def test_run_writes_results_for_what_finished_when_an_fmu_crashes(tmp_path, workers, capsys):
    from tests.assessment import faulty

    fmu = faulty.build(tmp_path)
    config = faulty.config(fmu, faulty.CRASH, fault_d=0.0)
    out = tmp_path / "out"
    assert (
        main(
            [
                "run",
                str(write(tmp_path, config)),
                "--out",
                str(out),
                "--quiet",
                "--workers",
                str(workers),
            ]
        )
        == 0
    )
    doc = json.loads((out / "results.json").read_text())
    by_d = {s["parameters"]["d.value"] > 0: s for s in doc["scenarios"]}
    crashed, ran = by_d[True], by_d[False]
    assert crashed["status"] == "failed" and crashed["error"]["code"] == "fmu_crashed"
    assert crashed["error"]["message"] == "the FMU crashed with SIGSEGV in fmi2DoStep at t = 700 s"
    assert ran["status"] == "ok"
    assert "crashed with SIGSEGV" in capsys.readouterr().err


@pytest.mark.slow
def test_a_reference_the_cross_check_replaced_is_in_results_and_its_series(tmp_path):
    # The FOPDT example with 8 scenarios and searches of 30 simulations: the optima of
    # scenarios 1, 3 and 6 beat the references of 0, 2, 3 and 7.
    from pathlib import Path

    fopdt_config = json.loads((Path(__file__).parents[2] / "examples" / "fopdt.json").read_text())
    fopdt_config["doe"]["n_scenarios"] = 8
    fopdt_config["simulation"]["reference"]["max_evaluations"] = 30
    cfg = write(tmp_path, fopdt_config)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    results = json.loads((out / "results.json").read_text())
    scenarios = results["scenarios"]
    assert all(s["reference"]["cross_checked"] for s in scenarios)
    replaced = [s for s in scenarios if s["reference"]["beaten_by"] is not None]
    assert replaced, "the constructed case needs a beaten reference"
    from assessment.config.loading import load_config
    from assessment.loop.scenario import PreparedScenario

    conf = load_config(results["config"])
    for s in replaced:
        ref = s["reference"]
        assert ref["kpis"]["itae"] < ref["search"]["fun"]
        assert s["eta"] == pytest.approx(ref["kpis"]["itae"] / s["tested"]["kpis"]["itae"])
        prep = PreparedScenario(conf, s["parameters"])
        again = prep.simulate(conf.reference_pid(ref["kp"], ref["ti"], ref["td"]))
        with (out / "timeseries" / f"scenario_{s['index']:03d}.csv").open() as fh:
            y_optimal = [float(r["optimal_y"]) for r in csv.DictReader(fh)]
        assert y_optimal == pytest.approx(again.y.tolist(), abs=1e-9)
    on_replaced = [
        r for r in results["summary"]["cross_kpi"] if r["target"] == replaced[0]["index"]
    ]
    source = replaced[0]["reference"]["beaten_by"]
    assert any(r["source"] == source and r["kpi"] is not None for r in on_replaced)
