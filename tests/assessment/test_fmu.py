"""Opening FMUs: the model description, instances, parameters, states, quirks and bad input."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import models
from assessment.errors import FmuError, SimulationError
from assessment.fmi import fmu, fmu_description
from assessment.loop import cosim

pytestmark = pytest.mark.filterwarnings("ignore::assessment.fmi.fmu_description.FmuWarning")


@pytest.fixture(scope="module")
def fopdt(tmp_path_factory) -> Path:
    """A private copy of the FMI 2.0 FOPDT (the build folder may be rebuilt meanwhile)."""
    path = tmp_path_factory.mktemp("fmu") / "fopdt.fmu"
    shutil.copy(models.fmu_path("fopdt"), path)
    return path


@pytest.fixture(scope="module")
def fopdt3(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("fmu3") / "fopdt3.fmu"
    shutil.copy(models.fmu_path("fopdt", fmi_version="3.0"), path)
    return path


def rewrite(
    src: Path,
    dst: Path,
    *,
    drop: Callable[[str], bool] = lambda name: False,
    rename: dict[str, str] | None = None,
    replace: dict[str, bytes] | None = None,
    md: Callable[[str], str] | None = None,
) -> Path:
    """A copy of an FMU with members dropped, renamed, replaced or the model description edited."""
    rename, replace = rename or {}, replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            if drop(name):
                continue
            data = replace.get(name, zin.read(name))
            if name == "modelDescription.xml" and md is not None:
                data = md(data.decode()).encode()
            zout.writestr(rename.get(name, name), data)
    return dst


def steady_y(system: fmu.FmuSystem, u: float, n: int = 600) -> float:
    plant = system.bind(y="y", u="u")
    return float(cosim.run_open_loop(plant, u=u, t0=0.0, n_steps=n, h=1.0).y[-1])


# --------------------------------------------------------------------------- describe_model


def test_describe_model_reads_the_model_description(fopdt):
    info = fmu_description.describe_model(fopdt)
    assert info.fmi_version == "2.0"
    assert info.supports_cs and info.supports_me
    assert [v.name for v in info.inputs] == ["u", "d"]
    assert [v.name for v in info.outputs] == ["y"]
    assert {"K", "T", "L"} <= {v.name for v in info.parameters}
    assert info.variable("K").unit == "K/%"
    assert info.variable("K").start == "1.0"
    assert info.default_experiment.stop_time == 600.0
    assert info.platforms == ("linux64",)
    assert info.can_get_and_set_state_cs
    d = json.loads(json.dumps(info.to_dict()))
    assert d["inputs"] == ["u", "d"] and d["fmi_version"] == "2.0"


def test_describe_model_fmi3(fopdt3):
    info = fmu_description.describe_model(fopdt3)
    assert info.fmi_version.startswith("3.0")
    assert info.platforms == ("x86_64-linux",)
    assert [v.name for v in info.inputs] == ["u", "d"]


def test_describe_model_never_loads_the_binary(fopdt, tmp_path):
    # A binary that could not be loaded does not matter to describe_model.
    broken = rewrite(
        fopdt, tmp_path / "b.fmu", replace={"binaries/linux64/fopdt.so": b"not a library"}
    )
    assert fmu_description.describe_model(broken).model_name == "fopdt"


# --------------------------------------------------------------------------- bad input


def test_missing_file(tmp_path):
    with pytest.raises(FmuError) as e:
        fmu.open_system(tmp_path / "nothing.fmu")
    assert e.value.code == "fmu_not_found" and "nothing.fmu" in e.value.message


def test_not_a_zip(tmp_path):
    path = tmp_path / "text.fmu"
    path.write_text("hello")
    with pytest.raises(FmuError) as e:
        fmu.open_system(path)
    assert e.value.code == "fmu_not_zip" and "text.fmu" in e.value.message


def test_zip_without_model_description(tmp_path):
    path = tmp_path / "empty.fmu"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("readme.txt", "no model")
    with pytest.raises(FmuError) as e:
        fmu_description.describe_model(path)
    assert e.value.code == "fmu_no_model_description"
    assert "empty.fmu" in e.value.message and "modelDescription.xml" in e.value.message


def test_unreadable_model_description(fopdt, tmp_path):
    path = rewrite(fopdt, tmp_path / "bad.fmu", md=lambda s: s[: len(s) // 2])
    with pytest.raises(FmuError) as e:
        fmu_description.describe_model(path)
    assert e.value.code == "fmu_model_description_invalid" and "bad.fmu" in e.value.message


def test_no_binary_for_this_platform(fopdt, tmp_path):
    path = rewrite(
        fopdt,
        tmp_path / "win.fmu",
        rename={"binaries/linux64/fopdt.so": "binaries/win64/fopdt.dll"},
    )
    with pytest.raises(FmuError) as e:
        fmu.open_system(path)
    assert e.value.code == "fmu_no_binary"
    assert "win.fmu" in e.value.message and "linux64" in e.value.message
    assert "win64" in e.value.message


def test_binaries_removed(fopdt, tmp_path):
    path = rewrite(fopdt, tmp_path / "nobin.fmu", drop=lambda n: n.startswith("binaries/"))
    with pytest.raises(FmuError) as e:
        fmu.open_system(path)
    assert e.value.code == "fmu_no_binary" and "nobin.fmu" in e.value.message


def test_binary_that_is_not_a_library(fopdt, tmp_path):
    path = rewrite(fopdt, tmp_path / "junk.fmu", replace={"binaries/linux64/fopdt.so": b"\0" * 64})
    with pytest.raises(FmuError) as e:
        fmu.open_system(path)
    assert e.value.code == "fmu_load_failed"
    assert "junk.fmu" in e.value.message and "binaries/linux64/fopdt.so" in e.value.message


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc to build a test library")
def test_binary_that_needs_a_missing_library(fopdt, tmp_path):
    # A library that links against libloopcheckgone.so, which is then deleted.
    (tmp_path / "gone.c").write_text("int gone(void) { return 1; }\n")
    (tmp_path / "model.c").write_text("int gone(void);\nint use(void) { return gone(); }\n")
    subprocess.run(
        ["gcc", "-shared", "-fPIC", "-o", "libloopcheckgone.so", "gone.c"],
        cwd=tmp_path,
        check=True,
    )
    subprocess.run(
        ["gcc", "-shared", "-fPIC", "-o", "model.so", "model.c", "-L.", "-lloopcheckgone"],
        cwd=tmp_path,
        check=True,
    )
    (tmp_path / "libloopcheckgone.so").unlink()
    path = rewrite(
        fopdt,
        tmp_path / "deps.fmu",
        replace={"binaries/linux64/fopdt.so": (tmp_path / "model.so").read_bytes()},
    )
    with pytest.raises(FmuError) as e:
        fmu.open_system(path)
    assert e.value.code == "fmu_load_failed"
    assert "libloopcheckgone.so" in e.value.message and "deps.fmu" in e.value.message


def test_unsupported_interface(fopdt, tmp_path):
    path = rewrite(
        fopdt, tmp_path / "me_only.fmu", md=lambda s: re.sub(r"<CoSimulation[^>]*/>", "", s)
    )
    with pytest.raises(FmuError) as e:
        fmu.open_system(path, fmi_type="cs")
    assert e.value.code == "fmu_unsupported"
    assert fmu.open_system(path).fmi_type == "me"  # auto falls back to model exchange


# --------------------------------------------------------------------------- names


def test_unknown_variable_lists_close_matches(fopdt):
    system = fmu.open_system(fopdt)
    with pytest.raises(FmuError) as e:
        system.check_variables({"/system/y": "Y", "/system/u": "u"})
    assert e.value.code == "fmu_variable_unknown"
    assert e.value.pointer == "/system/y"
    assert "'y'" in e.value.message


def test_every_unknown_variable_is_reported(fopdt):
    system = fmu.open_system(fopdt)
    with pytest.raises(FmuError) as e:
        system.check_variables(
            {"/system/y": "yy", "/system/u": "u", "/doe/disturbances/0/variable": "dd"}
        )
    assert [i.pointer for i in e.value.issues] == ["/system/y", "/doe/disturbances/0/variable"]


def test_an_output_mapped_as_input_is_refused(fopdt):
    system = fmu.open_system(fopdt)
    with pytest.raises(FmuError) as e:
        system.check_variables({"/system/y": "y", "/system/u": "y"})
    assert e.value.code == "fmu_variable_not_input" and e.value.pointer == "/system/u"
    assert "u, d" in e.value.message
    with pytest.raises(FmuError) as e:  # a fixed parameter cannot be set between steps either
        system.check_variables({"/system/y": "y", "/system/u": "K"})
    assert e.value.code == "fmu_variable_not_input"


def test_check_variables_binds_y_and_u(fopdt):
    system = fmu.open_system(fopdt)
    system.check_variables({"/system/y": "y", "/system/u": "u"})
    assert system.bus == fmu.Bus(y="y", u="u")


def test_unknown_parameter(fopdt):
    with pytest.raises(FmuError) as e:
        fmu.open_system(fopdt, parameters={"Kp": 1.0})
    assert e.value.code == "fmu_variable_unknown"
    assert e.value.pointer == "/system/parameters/Kp" and "'K'" in e.value.message


# --------------------------------------------------------------------------- instances, runs


def test_parameters_are_start_values(fopdt):
    # Steady state of the FOPDT: y = y_offset + K u + d.
    system = fmu.open_system(fopdt, parameters={"K": 3.0, "y_offset": 290.0, "T": 10.0})
    assert steady_y(system, 2.0) == pytest.approx(296.0, abs=1e-9)


def test_one_instance_per_process_with_parameters_per_system(fopdt):
    a = fmu.open_system(fopdt, parameters={"K": 1.0, "T": 10.0, "L": 0.0})
    b = fmu.open_system(fopdt, parameters={"K": 4.0, "T": 10.0, "L": 0.0})
    assert a._inst is b._inst  # extracted and instantiated once
    # Interleaved runs: each reset applies its own parameters.
    assert steady_y(a, 5.0) == pytest.approx(5.0, abs=1e-9)
    assert steady_y(b, 5.0) == pytest.approx(20.0, abs=1e-9)
    assert steady_y(a, 5.0) == pytest.approx(5.0, abs=1e-9)


def test_get_and_set_state_repeat_a_run(fopdt):
    system = fmu.open_system(fopdt, parameters={"T": 30.0, "L": 5.0})
    system.bind(y="y", u="u")
    system.initialize(t0=0.0, inputs={"u": 0.0})
    port = system.port(["u"])
    port.values[0] = 10.0
    port.write()
    for k in range(50):
        system.do_step(float(k), 1.0)
    state = system.get_state()
    y = []
    for _ in range(2):
        system.set_state(state)
        port.values[0] = 3.0
        port.write()
        for k in range(50, 80):
            system.do_step(float(k), 1.0)
        y.append(system.get_value("y"))
    assert y[0] == y[1]
    # and the saved point is not the start: the plant had moved towards K u = 10
    assert 0.0 < y[0] < 10.0


def test_initialisation_error_carries_the_fmus_message(fopdt):
    system = fmu.open_system(fopdt, parameters={"T": -1.0})
    with pytest.raises(SimulationError) as e:
        system.initialize(t0=0.0)
    assert "time constant" in e.value.message and "fopdt.fmu" in e.value.message
    # The shared instance survives: a good system runs afterwards.
    good = fmu.open_system(fopdt, parameters={"T": 5.0, "K": 2.0, "L": 0.0})
    assert steady_y(good, 1.0, n=200) == pytest.approx(2.0, abs=1e-9)


def test_initialisation_error_fmi3(fopdt3):
    system = fmu.open_system(fopdt3, parameters={"T": -1.0})
    with pytest.raises(SimulationError) as e:
        system.initialize(t0=0.0)
    assert "time constant" in e.value.message


@pytest.mark.parametrize("kind", ["cs", "me"])
def test_fmi3_runs_both_interfaces(fopdt3, kind):
    system = fmu.open_system(fopdt3, fmi_type=kind, parameters={"K": 2.0, "T": 5.0, "L": 0.0})
    assert steady_y(system, 3.0, n=200) == pytest.approx(6.0, abs=1e-6)


def test_model_exchange_matches_the_closed_form_step_response(fopdt):
    # Open-loop step of a first-order lag: y(t) = K u (1 - exp(-t / T)) from y = 0.
    system = fmu.open_system(fopdt, fmi_type="me", parameters={"K": 2.0, "T": 20.0, "L": 0.0})
    plant = system.bind(y="y", u="u")
    u = np.full(61, 5.0)
    u[0] = 0.0  # starts at rest: the initial input is 0, then 5 % from t = 1 s
    traj = cosim.run_open_loop(plant, u=u, t0=0.0, n_steps=60, h=1.0)
    t = np.arange(61.0)
    expected = np.where(t >= 1, 10.0 * (1 - np.exp(-(t - 1) / 20.0)), 0.0)
    assert np.max(np.abs(traj.y - expected)) < 1e-4


# --------------------------------------------------------------------------- quirks


def test_declared_stop_time_warns_and_runs_past_it(fopdt, tmp_path):
    path = rewrite(
        fopdt, tmp_path / "stop.fmu", md=lambda s: s.replace('stopTime="600.0"', 'stopTime="50"')
    )
    system = fmu.open_system(path, parameters={"K": 1.0, "T": 10.0, "L": 0.0})
    plant = system.bind(y="y", u="u")
    with pytest.warns(fmu_description.FmuWarning, match="stop time of 50 s"):
        traj = cosim.run_open_loop(plant, u=4.0, t0=0.0, n_steps=200, h=1.0)
    assert traj.y[-1] == pytest.approx(4.0, abs=1e-9)
    assert any("stop time" in w for w in system.warnings)


def test_model_description_failing_validation_warns(fopdt, tmp_path):
    path = rewrite(
        fopdt,
        tmp_path / "loose.fmu",
        md=lambda s: s.replace("<fmiModelDescription ", '<fmiModelDescription vendorFlag="1" ', 1),
    )
    with pytest.warns(fmu_description.FmuWarning, match="fails strict validation"):
        info = fmu_description.describe_model(path)
    assert info.warnings and "vendorFlag" in info.warnings[0]
    system = fmu.open_system(path, parameters={"K": 2.0, "T": 5.0, "L": 0.0})
    assert steady_y(system, 1.0, n=200) == pytest.approx(2.0, abs=1e-9)


def test_binary_named_unlike_the_model_identifier(fopdt, tmp_path):
    path = rewrite(
        fopdt,
        tmp_path / "renamed.fmu",
        rename={"binaries/linux64/fopdt.so": "binaries/linux64/fopdt_x86_64_release.so"},
    )
    with pytest.warns(fmu_description.FmuWarning, match="fopdt_x86_64_release.so"):
        system = fmu.open_system(path, parameters={"K": 2.0, "T": 5.0, "L": 0.0})
    assert steady_y(system, 1.5, n=200) == pytest.approx(3.0, abs=1e-9)


def test_fmu_without_state_support_replays(fopdt, tmp_path):
    path = rewrite(
        fopdt,
        tmp_path / "nostate.fmu",
        md=lambda s: s.replace('canGetAndSetFMUstate="true"', 'canGetAndSetFMUstate="false"'),
    )
    system = fmu.open_system(path, parameters={"T": 30.0})
    assert not system.can_save_state
    system.bind(y="y", u="u")
    calls = []
    system.initialize(t0=0.0)
    state = system.get_state(replay=lambda: calls.append(1))
    assert state.handle is None
    system.set_state(state)
    assert calls == [1]
    with pytest.raises(SimulationError):
        system.get_state()  # no replay given


def test_worker_processes_share_one_unpacked_copy_and_leave_nothing_behind(tmp_path):
    """Pool workers end without exit handlers: unpacking is keyed by content, not by process."""
    fmu = models.fmu_path("fopdt")
    code = (
        "import multiprocessing as mp, sys\n"
        "from assessment.fmi import fmu\n"
        "def run(_):\n"
        f"    fmu.open_system({str(fmu)!r})\n"
        "    return 1\n"
        "if __name__ == '__main__':\n"
        "    with mp.get_context('fork').Pool(2) as pool:\n"
        "        assert sum(pool.map(run, range(4))) == 4\n"
    )
    env = {**__import__("os").environ, "LOOPCHECK_CACHE_DIR": str(tmp_path)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)
    unpacked = sorted(p.name for p in (tmp_path / "fmus").iterdir())
    assert unpacked == [fmu_module_sha(fmu)[:16]]


def fmu_module_sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()
