"""Unpacking and loading an FMU leave the process as it was: a zip bomb is refused before it
fills the disk, and a binary that fails to load leaves the working directory where it was."""

from __future__ import annotations

import json
import os
import shutil
import zipfile

import pytest

import models
from assessment.cli import main
from assessment.errors import FmuError
from assessment.fmi import archive, fmu
from tests.assessment.test_fmu import rewrite


@pytest.fixture()
def fopdt(tmp_path):
    path = tmp_path / "fopdt.fmu"
    shutil.copy(models.fmu_path("fopdt"), path)
    return path


def bomb(src, dst, megabytes: int):
    """A copy of ``src`` with documentation/zeros.bin: ``megabytes`` MB that deflate to ~1 %."""
    shutil.copy(src, dst)
    with zipfile.ZipFile(dst, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("documentation/zeros.bin", b"\0" * (megabytes << 20))
    return dst


def unpacked_bytes(folder) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def test_a_member_that_inflates_too_much_is_refused_as_a_zip_bomb(fopdt, tmp_path):
    path = bomb(fopdt, tmp_path / "bomb.fmu", 8)
    target = tmp_path / "out"
    with pytest.raises(FmuError, match="zeros.bin' inflates more than 200 times") as e:
        archive.extract(path, target)
    assert e.value.code == "fmu_unsafe"
    assert unpacked_bytes(target) < 2 << 20  # stopped within a chunk of the ratio floor


def test_an_archive_larger_than_the_limit_is_refused(fopdt, tmp_path):
    target = tmp_path / "out"
    with pytest.raises(FmuError, match="unpacks to more than 1 MB") as e:
        archive.extract(
            bomb(fopdt, tmp_path / "big.fmu", 3), target, max_bytes=1 << 20, max_ratio=1e9
        )
    assert e.value.code == "fmu_unsafe"
    assert unpacked_bytes(target) <= 1 << 20


def test_an_unsafe_path_is_refused(fopdt, tmp_path):
    path = tmp_path / "evil.fmu"
    shutil.copy(fopdt, path)
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr("../evil.txt", "x")
    with pytest.raises(FmuError, match="unsafe path '../evil.txt'"):
        archive.extract(path, tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()


@pytest.mark.slow
def test_the_cli_refuses_a_zip_bomb_and_unpacks_nothing_of_it(
    fopdt, fopdt_config, tmp_path, monkeypatch, capsys
):
    monkeypatch.setenv("LOOPCHECK_CACHE_DIR", str(tmp_path / "cache"))
    fopdt_config["system"]["fmu"] = str(bomb(fopdt, tmp_path / "bomb.fmu", 64))
    fopdt_config["doe"]["n_scenarios"] = 2
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps(fopdt_config))
    # An FMU that cannot be used is refused before any scenario runs (exit 2, at its field).
    assert main(["run", str(config), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "/system/fmu: bomb.fmu" in err and "zip bomb" in err
    assert unpacked_bytes(tmp_path / "cache" / "fmus") == 0


def test_a_binary_that_fails_to_load_leaves_the_working_directory(fopdt, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = rewrite(fopdt, tmp_path / "junk.fmu", replace={"binaries/linux64/fopdt.so": b"\0" * 64})
    with pytest.raises(FmuError, match="junk.fmu"):
        fmu.open_system(path)
    assert os.getcwd() == str(tmp_path)
