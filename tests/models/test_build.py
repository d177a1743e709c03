"""Building the FMUs: reproducible bytes, lazy rebuilds, parallel builds, clear errors."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import models
from models import builder
from models.spec import generate_model_description, load_spec

ROOT = Path(__file__).resolve().parents[2]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
def test_same_sources_give_the_same_bytes(tmp_path):
    a = models.build(["fopdt"], out_dir=tmp_path / "a")
    b = models.build(["fopdt"], out_dir=tmp_path / "b")
    assert sorted(a) == ["fopdt", "fopdt-fmi3"]
    for key in a:
        assert _sha(a[key]) == _sha(b[key])


@pytest.mark.slow
def test_fmu_holds_description_and_binary_with_fixed_timestamps(tmp_path):
    path = models.fmu_path("fopdt", fmi_version="3.0", out_dir=tmp_path)
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        assert "modelDescription.xml" in names
        assert any(n.startswith("binaries/") and n.endswith("/fopdt.so") for n in names)
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        # the description in the FMU is the one generated from the model's table
        text = zf.read("modelDescription.xml").decode()
    assert text == generate_model_description(load_spec("fopdt"), "3.0")


@pytest.mark.slow
def test_fmu_path_rebuilds_only_when_older_than_the_sources(tmp_path):
    path = models.fmu_path("fopdt", out_dir=tmp_path)
    os.utime(path, (1_000_000_000, 1_000_000_000))  # older than any source
    models.fmu_path("fopdt", out_dir=tmp_path)
    rebuilt = path.stat().st_mtime
    assert rebuilt > 1_000_000_000
    models.fmu_path("fopdt", out_dir=tmp_path)  # up to date: untouched
    assert path.stat().st_mtime == rebuilt


@pytest.mark.slow
def test_two_processes_building_at_once_leave_a_valid_fmu(tmp_path):
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import models, pathlib; "
        "print(models.fmu_path('fopdt', out_dir=pathlib.Path(sys.argv[2])))"
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(ROOT), str(tmp_path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    path = tmp_path / "fopdt.fmu"
    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None
    assert not list(tmp_path.glob("*.tmp"))
    assert _sha(path) == _sha(models.build(["fopdt"], out_dir=tmp_path / "again")["fopdt"])


def test_missing_gcc_gives_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(builder.shutil, "which", lambda name: None)
    with pytest.raises(models.BuildError) as exc:
        models.fmu_path("fopdt", out_dir=tmp_path)
    assert exc.value.code == "gcc_missing"
    assert "gcc" in exc.value.message
    assert not (tmp_path / "fopdt.fmu").exists()


def test_missing_gcc_on_an_empty_path(tmp_path, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", "")
    with pytest.raises(models.BuildError) as exc:
        models.build(["fopdt"], out_dir=tmp_path)
    assert exc.value.code == "gcc_missing"


def test_unknown_model_names_the_bundled_ones():
    with pytest.raises(models.BuildError) as exc:
        models.fmu_path("boiler")
    assert exc.value.code == "model_unknown"
    for name in ("fopdt", "reheater", "room"):
        assert name in exc.value.message


def test_unsupported_fmi_version():
    with pytest.raises(models.BuildError) as exc:
        models.fmu_path("fopdt", fmi_version="1.0")
    assert exc.value.code == "fmi_version_unsupported"


def test_list_models():
    listed = {m["name"]: m for m in models.list_models()}
    assert set(listed) == {"fopdt", "reheater", "room"}
    assert listed["fopdt"]["files"] == {"2.0": "fopdt.fmu", "3.0": "fopdt-fmi3.fmu"}


def test_command_line_builds_into_a_folder(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "models", "build", "fopdt", "--out-dir", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "fopdt.fmu").is_file() and (tmp_path / "fopdt-fmi3.fmu").is_file()
