"""FMUs with the properties of other tools' exports, built from our C (tests/fmus): what
``validate`` accepts runs, each failure names its cause once, and ``run`` exits accordingly."""

from __future__ import annotations

import json

from assessment.cli import EXIT_NONE_ASSESSED, main


def write(tmp_path, config, name="cfg.json"):
    path = tmp_path / name
    path.write_text(json.dumps(config))
    return path


def run(tmp_path, config):
    out = tmp_path / "out"
    return main(["run", str(write(tmp_path, config)), "--out", str(out), "--quiet"]), out


def test_every_scenario_failing_exits_3_with_the_cause_once_and_the_results(
    tmp_path, tank_config, capsys
):
    tank_config["system"]["parameters"] = {"h_max": 1.25}  # every run overflows the tank
    code, out = run(tmp_path, tank_config)
    assert code == EXIT_NONE_ASSESSED == 3
    err = capsys.readouterr().err
    assert err.count("the tank overflows") == 1
    assert "every scenario failed" in err
    document = json.loads((out / "results.json").read_text())
    assert [s["status"] for s in document["scenarios"]] == ["failed"] * 3
    assert (out / "report.html").is_file() and (out / "scenarios.csv").is_file()


def test_the_exit_codes_are_in_the_help(capsys):
    try:
        main(["--help"])
    except SystemExit:
        pass
    text = " ".join(capsys.readouterr().out.split())
    assert "exit codes:" in text and "3 run: no scenario could be assessed" in text
