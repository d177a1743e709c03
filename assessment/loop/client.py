"""The reference client of live sessions: a PID or any Python callable as the external controller.

    python -m assessment.loop.client --url http://127.0.0.1:8000 --session 12 --token TOKEN \\
        --kp 1.0 --ti 100
    python -m assessment.loop.client --url http://127.0.0.1:8000 --assessment 7 --api-token KEY \\
        --controller mypackage.control:output

It follows the protocol a gateway follows (docs/live-api.md), over one persistent HTTP/1.1
connection per session (the standard library's http.client, keep-alive):

1. ``GET /api/live/<id>/`` until the session is no longer queued; its ``info`` holds the step,
   the output limits and the bumpless start point {r, y, u};
2. ``GET /api/live/<id>/observation/``: the step awaiting u. A step above 0 means the session
   was resumed: ``GET .../trajectory/`` and the controller replays the exchanges so far to
   rebuild its own state (a deterministic controller then continues exactly as if never
   interrupted);
3. per step ``POST .../step/`` with {"step": k, "u": u}: the answer is the next observation,
   until its state is done (or timed_out, failed, cancelled).

A 409 for a step answered already (a retried call whose answer was lost) is not an error: the
client reads the current observation and goes on.

The built-in PID is ``assessment.loop.controllers.PidController``, the same discrete equations as the
engine's own PID, so a live session run with this client gives the KPIs of the built-in run.
``--controller module:attr`` names either a callable ``f(observation) -> u`` (observation: the
dict of the API, u in percent) or an object (or a class, instantiated without arguments) with
``reset(*, r0, y0, u0)`` and ``step(t, r, y, z) -> u``.
"""

from __future__ import annotations

import argparse
import http.client
import importlib
import json
import math
import sys
import threading
import time
import urllib.parse
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from assessment.loop.controllers import ANTI_WINDUP, PidController

ENDED = ("done", "timed_out", "failed", "cancelled")


class ClientError(Exception):
    """The server refused a call in a way the client cannot go on from."""


class Http:
    """One keep-alive connection to the server; reconnects once when the server closed it."""

    def __init__(self, url: str, *, headers: Mapping[str, str], timeout: float = 60.0):
        parts = urllib.parse.urlsplit(url)
        if parts.scheme not in ("http", "https"):
            raise ValueError(f"the URL must start with http:// or https://, not {url!r}")
        self.https = parts.scheme == "https"
        self.host, self.port = parts.hostname or "127.0.0.1", parts.port
        self.prefix = parts.path.rstrip("/")
        self.headers = {"Accept": "application/json", **headers}
        self.timeout = timeout
        self.conn: http.client.HTTPConnection | None = None

    def _connect(self) -> http.client.HTTPConnection:
        cls = http.client.HTTPSConnection if self.https else http.client.HTTPConnection
        return cls(self.host, self.port, timeout=self.timeout)

    def call(self, method: str, path: str, body: Any = None) -> tuple[int, dict]:
        """(status, JSON body) of one request; the connection stays open."""
        data = None if body is None else json.dumps(body).encode()
        headers = dict(self.headers)
        if data is not None:
            headers["Content-Type"] = "application/json"
        for attempt in (1, 2):
            if self.conn is None:
                self.conn = self._connect()
            try:
                self.conn.request(method, self.prefix + path, body=data, headers=headers)
                response = self.conn.getresponse()
                raw = response.read()
            except (http.client.HTTPException, ConnectionError, OSError):
                self.close()
                if attempt == 2:
                    raise
                continue  # a kept-alive connection the server closed: once more on a new one
            try:
                return response.status, json.loads(raw) if raw else {}
            except ValueError:
                return response.status, {"detail": raw[:200].decode(errors="replace")}
        raise AssertionError("unreachable")

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
            self.conn = None


# --------------------------------------------------------------------------- controllers


class FunctionController:
    """A callable ``f(observation) -> u`` as a controller; reset does nothing."""

    def __init__(self, fn: Callable[[dict], float]):
        self.fn = fn

    def reset(self, *, r0: float, y0: float, u0: float) -> None:
        pass

    def output(self, observation: dict) -> float:
        return float(self.fn(observation))


class ProtocolController:
    """An object with reset/step (``assessment.loop.controllers.Controller``), fed from observations."""

    def __init__(self, obj):
        self.obj = obj

    def reset(self, *, r0: float, y0: float, u0: float) -> None:
        self.obj.reset(r0=r0, y0=y0, u0=u0)

    def output(self, observation: dict) -> float:
        o = observation
        return float(self.obj.step(o["t"], o["r"], o["y"], o.get("z") or {}))


@dataclass(frozen=True)
class PidOptions:
    """The PID the client runs: gains Kp (%/K), Ti (s, None for P only), Td (s) and the parts
    of a real PID (see ``assessment.loop.controllers``)."""

    kp: float
    ti: float | None
    td: float = 0.0
    anti_windup: str = "clamping"
    tracking_time: float | None = None
    derivative_filter: float = 10.0
    sample_time: float | None = None

    def build(self, info: Mapping[str, Any]) -> ProtocolController:
        return ProtocolController(
            PidController(
                self.kp,
                self.ti,
                self.td,
                h=float(info["h"]),
                u_min=float(info["u_min"]),
                u_max=float(info["u_max"]),
                action=info.get("action", "direct"),
                anti_windup=self.anti_windup,
                tracking_time=self.tracking_time,
                derivative_filter=self.derivative_filter,
                sample_time=self.sample_time,
            )
        )


def load_callable(spec: str):
    """``module:attr`` -> a controller factory taking the session info."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"name the controller as module:function, not {spec!r}")
    obj = importlib.import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    if isinstance(obj, type):
        return lambda info: ProtocolController(obj())
    if hasattr(obj, "step") and hasattr(obj, "reset"):
        return lambda info: ProtocolController(obj)
    if callable(obj):
        return lambda info: FunctionController(obj)
    raise ValueError(f"{spec} is neither callable nor a controller with reset and step")


# --------------------------------------------------------------------------- one session


@dataclass
class SessionRun:
    """How driving one session went: its final state, the steps this client answered, the
    seconds it took and the reason if it did not end done; ``stopped_early`` when
    ``max_steps`` ended the run with the session still open."""

    session: int
    scenario: int | None
    state: str
    answered: int
    seconds: float
    error: dict | None = None
    kpis: dict | None = None
    stopped_early: bool = False

    def line(self) -> str:
        rate = self.answered / self.seconds if self.seconds > 0 else math.inf
        text = (
            f"session {self.session} (scenario {self.scenario}): {self.state}, "
            f"{self.answered} steps answered in {self.seconds:.2f} s ({rate:.0f} steps/s)"
        )
        if self.stopped_early:
            text += ", stopped early (--max-steps)"
        if self.error:
            text += f": {self.error.get('message')}"
        return text


def drive(
    url: str,
    session: int,
    token: str,
    factory: Callable[[Mapping[str, Any]], Any],
    *,
    max_steps: int | None = None,
    queued_timeout: float = 600.0,
    log: Callable[[str], None] | None = None,
) -> SessionRun:
    """Run the controller made by ``factory(info)`` against live session ``session`` until it
    ends (or ``max_steps`` steps were answered). Raises ClientError for refusals it cannot
    handle (a wrong token, a session that does not exist, a rejected u)."""
    http_ = Http(url, headers={"Authorization": f"Bearer {token}"})
    base = f"/api/live/{int(session)}/"
    t_start = time.perf_counter()
    try:
        status = _wait_started(http_, base, queued_timeout)
        if status["state"] in ENDED:
            return SessionRun(session, status.get("scenario"), status["state"], 0, 0.0,
                              error=status.get("error"))  # fmt: skip
        info = status["info"]
        controller = factory(info)
        start = info["start"]
        controller.reset(r0=start["r"], y0=start["y"], u0=start["u"])
        obs = _observation(http_, base)
        if obs["state"] not in ENDED and obs["step"] > 0:
            _replay(http_, base, controller, obs["step"], log)
        answered = 0
        t_start = time.perf_counter()
        while obs["state"] not in ENDED:
            if max_steps is not None and answered >= max_steps:
                return SessionRun(session, obs.get("scenario"), obs["state"], answered,
                                  time.perf_counter() - t_start, stopped_early=True)  # fmt: skip
            u = controller.output(obs)
            obs = _answer(http_, base, obs["step"], u)
            answered += 1
        return SessionRun(
            session,
            obs.get("scenario"),
            obs["state"],
            answered,
            time.perf_counter() - t_start,
            error=obs.get("error"),
            kpis=obs.get("kpis"),
        )
    finally:
        http_.close()


def _check(status: int, body: dict, what: str) -> dict:
    if status in (200, 202):
        return body
    raise ClientError(f"{what}: HTTP {status} {body.get('code', '')}: {body.get('detail', body)}")


def _wait_started(http_: Http, base: str, timeout: float) -> dict:
    end = time.monotonic() + timeout
    while True:
        status = _check(*http_.call("GET", base), "reading the session status")
        if status["state"] != "queued":
            return status
        if time.monotonic() > end:
            raise ClientError(f"the session stayed queued for {timeout:g} s (no free worker?)")
        time.sleep(0.1)


def _observation(http_: Http, base: str) -> dict:
    while True:
        code, body = http_.call("GET", base + "observation/")
        if code == 200:
            return body
        if code == 409 and body.get("state") == "queued":
            time.sleep(0.1)
            continue
        if code == 409 and body.get("state") in ENDED:
            return {"state": body["state"], "error": body.get("error"), "step": -1}
        _check(code, body, "reading the observation")


def _answer(http_: Http, base: str, step: int, u: float) -> dict:
    code, body = http_.call("POST", base + "step/", {"step": step, "u": u})
    if code == 200:
        return body
    if code == 202 or (code == 409 and body.get("code") == "step_answered"):
        # Accepted but the answer is not ready (pacing), or the answer of a retried call was
        # lost: the current observation tells where the session is.
        while True:
            obs = _observation(http_, base)
            if obs["state"] in ENDED or obs["step"] != step:
                return obs
            time.sleep(0.01)
    if code == 409 and body.get("state") in ENDED:
        return {"state": body["state"], "error": body.get("error"), "step": step}
    raise ClientError(
        f"step {step}, u = {u!r}: HTTP {code} {body.get('code', '')}: {body.get('detail', body)}"
    )


def _replay(http_: Http, base: str, controller, upto: int, log) -> None:
    """Feed the controller the exchanges 0 .. upto-1 of the session so far (a resume)."""
    body = _check(*http_.call("GET", base + "trajectory/"), "reading the trajectory")
    rows = [r for r in body["rows"] if r[0] < upto]
    worst = 0.0
    for step, t, y, r, u, z in rows:
        obs = {"step": step, "t": t, "y": y, "r": r, "z": z, "u_prev": None}
        worst = max(worst, abs(controller.output(obs) - u))
    if log is not None:
        log(
            f"resumed at step {upto}: replayed {len(rows)} steps, largest difference to the "
            f"outputs sent before {worst:.3g} %"
        )


# --------------------------------------------------------------------------- an assessment


def sessions_of(url: str, assessment: int, api_token: str) -> list[dict]:
    """The live sessions of an assessment (with their tokens; the user must be an engineer)."""
    http_ = Http(url, headers={"Authorization": f"Token {api_token}"})
    try:
        out: list[dict] = []
        path = f"/api/live-sessions/?assessment={int(assessment)}"
        while path:
            body = _check(*http_.call("GET", path), "listing the live sessions")
            out += body["results"]
            nxt = body.get("next")
            path = urllib.parse.urlsplit(nxt)._replace(scheme="", netloc="").geturl() if nxt else ""
        return out
    finally:
        http_.close()


def wait_sessions(url: str, assessment: int, api_token: str, timeout: float = 600.0) -> list:
    """The sessions of an assessment once it has planned them."""
    end = time.monotonic() + timeout
    while True:
        found = sessions_of(url, assessment, api_token)
        if found:
            return found
        if time.monotonic() > end:
            raise ClientError(f"assessment {assessment} has no live sessions after {timeout:g} s")
        time.sleep(0.2)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m assessment.loop.client",
        description="Run a PID or a Python callable as the external controller of live sessions.",
    )
    p.add_argument("--url", required=True, help="the server, e.g. http://127.0.0.1:8000")
    who = p.add_argument_group("which sessions")
    who.add_argument("--session", type=int, help="one session id (with --token)")
    who.add_argument("--token", help="the session's token")
    who.add_argument("--assessment", type=int, help="every live session of an assessment")
    who.add_argument("--api-token", help="your API token (POST /api/token/), with --assessment")
    who.add_argument("--parallel", action="store_true", help="drive the sessions at once")
    pid = p.add_argument_group("the PID (unless --controller)")
    pid.add_argument("--kp", type=float, help="proportional gain Kp (%%/K)")
    pid.add_argument("--ti", type=float, help="integral time Ti (s); leave out for P only")
    pid.add_argument("--td", type=float, default=0.0, help="derivative time Td (s)")
    pid.add_argument("--anti-windup", choices=ANTI_WINDUP, default="clamping")
    pid.add_argument("--tracking-time", type=float, help="Tt of back-calculation (s)")
    pid.add_argument("--derivative-filter", type=float, default=10.0, help="N of Td/N")
    pid.add_argument("--sample-time", type=float, help="Ts (s), a whole multiple of the step")
    p.add_argument("--controller", help="module:function or module:Class instead of the PID")
    p.add_argument("--max-steps", type=int, help="stop answering after this many steps")
    p.add_argument("--quiet", action="store_true")
    return p


def _factory(p: argparse.ArgumentParser, args: argparse.Namespace) -> Callable:
    """What makes the controller of a session: --controller, else the PID of --kp etc."""
    if args.controller:
        return load_callable(args.controller)
    if args.kp is None:
        p.error("give --kp (and --ti, --td) for the PID, or --controller module:function")
    options = PidOptions(
        kp=args.kp,
        ti=args.ti,
        td=args.td,
        anti_windup=args.anti_windup,
        tracking_time=args.tracking_time,
        derivative_filter=args.derivative_filter,
        sample_time=args.sample_time,
    )
    return options.build


def _targets(p: argparse.ArgumentParser, args: argparse.Namespace) -> list[tuple[int, str]]:
    """The (session id, token) pairs to drive, in scenario order."""
    if args.session is not None:
        if not args.token:
            p.error("--session needs --token")
        return [(args.session, args.token)]
    if args.assessment is None:
        p.error("give --session and --token, or --assessment and --api-token")
    if not args.api_token:
        p.error("--assessment needs --api-token")
    found = wait_sessions(args.url, args.assessment, args.api_token)
    return [(s["id"], s["token"]) for s in sorted(found, key=lambda s: s["index"])]


def _drive_all(args: argparse.Namespace, factory: Callable, targets, say) -> int:
    """Drive every target (at once with --parallel); the exit code: 0 all done, 3 stopped at
    --max-steps, 1 otherwise."""
    runs: list[SessionRun] = []
    errors: list[str] = []

    def one(sid: int, token: str) -> None:
        try:
            run = drive(args.url, sid, token, factory, max_steps=args.max_steps, log=say)
        except (ClientError, OSError) as exc:
            errors.append(f"session {sid}: {exc}")
            say(f"session {sid}: {exc}")
            return
        runs.append(run)
        say(run.line())

    if args.parallel:
        threads = [threading.Thread(target=one, args=t) for t in targets]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    else:
        for sid, token in targets:
            one(sid, token)
            if args.max_steps is not None and runs and runs[-1].stopped_early:
                break
    if any(r.stopped_early for r in runs):
        return 3
    return 0 if not errors and all(r.state == "done" for r in runs) else 1


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    factory = _factory(p, args)
    targets = _targets(p, args)

    def say(text: str) -> None:
        if not args.quiet:
            print(text, flush=True)

    return _drive_all(args, factory, targets, say)


if __name__ == "__main__":
    sys.exit(main())
