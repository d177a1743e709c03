"""Simulations of FMUs that crash, hang or allocate without end, in a supervised process: the
call ends with the named reason, the process is gone, and the next call runs in a fresh one."""

from __future__ import annotations

import os
import signal

import pytest

from assessment import pipeline
from assessment.loop.sandbox import Limits, Sandbox, SandboxError
from tests.assessment import faulty


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("faulty")
    return {v: faulty.build(out, v) for v in ("2.0", "3.0")}


def run_first(fmu, fault, limits, **options):
    """Scenario 0 of the faulty config in a fresh sandbox: (the sandbox, the error raised)."""
    plan = pipeline.plan(faulty.config(fmu, fault, **options))
    box = Sandbox(limits)
    with pytest.raises(SandboxError) as caught:
        box.call(pipeline.run_scenario, plan["config"], plan["scenarios"][0])
    return box, caught.value


def children() -> set[int]:
    """Pids of this process's live children (zombies are reaped ones' leftovers: none)."""
    out = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == os.getpid():
                out.add(int(entry))
    return out


@pytest.mark.slow
def test_a_segfault_names_the_signal_the_function_and_the_time(fmus):
    box, error = run_first(fmus["2.0"], faulty.CRASH, Limits())
    assert error.code == "fmu_crashed"
    assert error.message == "the FMU crashed with SIGSEGV in fmi2DoStep at t = 700 s"
    assert not box.alive


def test_a_segfault_of_an_fmi3_fmu_names_fmi3DoStep(fmus):
    _, error = run_first(fmus["3.0"], faulty.CRASH, Limits(), fault_time=812.0)
    assert error.message == "the FMU crashed with SIGSEGV in fmi3DoStep at t = 812 s"


@pytest.mark.slow
def test_a_hang_is_no_progress_and_its_process_is_killed(fmus):
    before = children()
    box, error = run_first(fmus["2.0"], faulty.HANG, Limits(stall_s=1.0))
    assert error.code == "fmu_hung"
    assert error.message.startswith("no progress for 1 s in fmi2DoStep at t = 700 s")
    assert children() == before


def test_memory_without_end_is_the_memory_limit(fmus):
    _, error = run_first(fmus["2.0"], faulty.ALLOCATE, Limits(memory_mb=300))
    assert error.code == "fmu_memory"
    assert error.message.startswith("the FMU exceeded the memory limit of 300 MB in fmi2DoStep")


@pytest.mark.slow
def test_a_busy_loop_ends_at_the_cpu_time_limit(fmus):
    _, error = run_first(fmus["2.0"], faulty.HANG, Limits(stall_s=600, cpu_s=1))
    assert error.code == "fmu_cpu"
    assert "CPU time limit of 1 s" in error.message


def test_after_a_crash_the_next_call_runs_in_a_fresh_process(fmus):
    plan = pipeline.plan(faulty.config(fmus["2.0"], faulty.CRASH, fault_d=0.0))
    d = {s["index"]: s["parameters"]["d.value"] for s in plan["scenarios"]}
    box = Sandbox(Limits())
    outcomes = {}
    for s in plan["scenarios"]:
        try:
            outcomes[s["index"]] = box.call(pipeline.run_scenario, plan["config"], s)["status"]
        except SandboxError:
            outcomes[s["index"]] = "crashed"
    box.close()
    assert outcomes == {i: "crashed" if d[i] > 0 else "ok" for i in d}
    assert set(outcomes.values()) == {"crashed", "ok"}


def test_a_call_that_raises_reraises_in_the_parent_and_keeps_the_process():
    box = Sandbox(Limits())
    with pytest.raises(ZeroDivisionError):
        box.call(divmod, 1, 0)
    pid = box.pid
    assert box.call(divmod, 7, 2) == (3, 1)
    assert box.pid == pid
    box.close()
    assert not box.alive


def _reporting(n: int) -> str:
    from assessment.loop import sandbox

    for k in range(n):
        sandbox.report({"done": k})
    return "finished"


def test_reports_of_a_call_reach_the_parent_in_order_and_a_refusal_ends_the_call():
    box = Sandbox(Limits())
    got = []
    assert box.call(_reporting, 3, on_report=got.append) == "finished"
    assert got == [{"done": 0}, {"done": 1}, {"done": 2}]
    assert box.call(_reporting, 2) == "finished"  # no one listening: dropped

    class Enough(Exception):
        pass

    def refuse(message):
        raise Enough(message)

    pid = box.pid
    with pytest.raises(Enough):
        box.call(_reporting, 1000, on_report=refuse)
    assert not box.alive and pid not in children()  # the abandoned call was killed


def test_a_killed_process_is_named_by_its_signal():
    box = Sandbox(Limits())
    with pytest.raises(SandboxError, match="crashed with SIGKILL"):
        box.call(_kill_self)


def _kill_self() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def test_limits_from_the_environment():
    env = {"LOOPCHECK_SANDBOX_STALL_S": "5", "LOOPCHECK_SANDBOX_MEMORY_MB": "100"}
    assert Limits.from_env(env) == Limits(stall_s=5.0, memory_mb=100.0)
    with pytest.raises(ValueError, match="LOOPCHECK_SANDBOX_CPU_S"):
        Limits.from_env({"LOOPCHECK_SANDBOX_CPU_S": "nan"})


def _connect(port: int) -> str:
    import socket

    try:
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
    except OSError as exc:
        return type(exc).__name__
    return "connected"


def test_sandboxed_code_reaches_no_host():
    import socket

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        assert _connect(port) == "connected"  # the parent reaches it
        box = Sandbox(Limits())
        try:
            if not box.call(_probe_namespace):
                pytest.skip("this kernel gives an unprivileged process no network namespace")
            assert box.call(_connect, port) != "connected"
        finally:
            box.close()


def _probe_namespace() -> bool:
    """True when this process has a network namespace of its own."""
    return os.readlink("/proc/self/ns/net") != os.readlink(f"/proc/{os.getppid()}/ns/net")


def _pool_sizes() -> list[int]:
    """The thread pools' sizes of every BLAS and OpenMP library loaded here, after large
    products with NumPy and with scipy.linalg (whose OpenBLAS may load only now)."""
    import numpy as np
    import scipy.linalg
    from threadpoolctl import threadpool_info

    m = np.ones((300, 300))
    float(np.dot(m[0], m[0]))
    scipy.linalg.solve(m + 300 * np.eye(300), m[0])
    return [p["num_threads"] for p in threadpool_info()]


def test_a_child_runs_its_products_on_one_thread():
    # The workers are the parallelism (one child per core); a BLAS pool per child would spin
    # its threads against the other children. The parent keeps its own pools.
    from threadpoolctl import threadpool_info

    before = [p["num_threads"] for p in threadpool_info()]
    box = Sandbox(Limits())
    try:
        pools = box.call(_pool_sizes)
    finally:
        box.close()
    assert pools and set(pools) == {1}
    assert [p["num_threads"] for p in threadpool_info()] == before
