"""Compressed storage of a scenario's trajectories, and the downsampled copy the pages plot.

A scenario result (``assessment.pipeline.run_scenario``) carries two trajectories, "tested"
and "reference", each {"t", "y", "r", "u", "z": {name: [...]}, "outputs": {name: [...]}}.
Full resolution goes into an npz archive (deflate, float64) keyed "run/series" or
"run/z/name"; the preview is the same shape as JSON, zlib-compressed, at most ~600 points.
"""

from __future__ import annotations

import io
import json
import zlib

import numpy as np

from assessment.report import plots

RUNS = ("tested", "reference", "suggested")
SERIES = ("t", "y", "r", "u")
GROUPS = ("z", "outputs")
PREVIEW_POINTS = 600


def trajectories_of(scenario: dict) -> dict[str, dict]:
    """The trajectories of a scenario result dict, by run name (runs without one are left out)."""
    out = {}
    for run in RUNS:
        part = scenario.get(run) or {}
        trajectory = part.get("trajectory")
        if trajectory:
            out[run] = trajectory
    return out


def pack(trajectories: dict[str, dict]) -> bytes | None:
    """npz bytes (deflate) of ``{run: trajectory dict}``; None when there is nothing to store."""
    arrays: dict[str, np.ndarray] = {}
    for run, traj in trajectories.items():
        for key in SERIES:
            if traj.get(key) is not None:
                arrays[f"{run}/{key}"] = np.asarray(traj[key], dtype=np.float64)
        for group in GROUPS:
            for name, values in (traj.get(group) or {}).items():
                arrays[f"{run}/{group}/{name}"] = np.asarray(values, dtype=np.float64)
    if not arrays:
        return None
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def unpack(blob: bytes | memoryview | None) -> dict[str, dict[str, object]]:
    """The inverse of ``pack``: {run: {"t": ndarray, ..., "z": {name: ndarray}, "outputs": {...}}}."""
    if not blob:
        return {}
    out: dict[str, dict] = {}
    with np.load(io.BytesIO(bytes(blob)), allow_pickle=False) as archive:
        for key in archive.files:
            parts = key.split("/", 2)
            run = out.setdefault(parts[0], {"z": {}, "outputs": {}})
            if len(parts) == 2:
                run[parts[1]] = archive[key]
            else:
                run[parts[1]][parts[2]] = archive[key]
    return out


def downsample(trajectories: dict[str, dict], max_points: int = PREVIEW_POINTS) -> dict[str, dict]:
    """``trajectories`` cut to at most ~``max_points`` common samples (lists of floats).

    Uses the figures' own downsampling (min and max per bucket), so the preview keeps the
    peaks the full-resolution plot would show.
    """
    out = {}
    for run, traj in trajectories.items():
        names = [k for k in ("y", "r", "u") if traj.get(k) is not None]
        groups = [(g, name) for g in GROUPS for name in (traj.get(g) or {})]
        arrays = [traj[k] for k in names] + [traj[g][name] for g, name in groups]
        t, *cut = plots.downsample(traj["t"], *arrays, max_points=max_points)
        small: dict = {"t": _floats(t), "z": {}, "outputs": {}}
        for key, values in zip(names, cut[: len(names)], strict=True):
            small[key] = _floats(values)
        for (group, name), values in zip(groups, cut[len(names) :], strict=True):
            small[group][name] = _floats(values)
        out[run] = small
    return out


def _floats(a: np.ndarray) -> list[float | None]:
    return [float(x) if np.isfinite(x) else None for x in a]


def pack_preview(trajectories: dict[str, dict]) -> bytes | None:
    """zlib-compressed JSON of the downsampled trajectories."""
    if not trajectories:
        return None
    text = json.dumps(downsample(trajectories), separators=(",", ":"))
    return zlib.compress(text.encode(), 6)


def unpack_preview(blob: bytes | memoryview | None) -> dict[str, dict]:
    """The inverse of ``pack_preview``."""
    if not blob:
        return {}
    return json.loads(zlib.decompress(bytes(blob)))


def as_lists(trajectories: dict[str, dict]) -> dict[str, dict]:
    """Unpacked arrays as JSON-ready lists (NaN -> None)."""
    out = {}
    for run, traj in trajectories.items():
        item: dict = {}
        for key, value in traj.items():
            if isinstance(value, dict):
                item[key] = {name: _floats(np.asarray(v)) for name, v in value.items()}
            else:
                item[key] = _floats(np.asarray(value))
        out[run] = item
    return out
