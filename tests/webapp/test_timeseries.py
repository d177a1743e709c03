"""Compressed trajectories: exact round trip; the preview keeps peaks and the setpoint step."""

import numpy as np

from webapp.assessments import timeseries


def _trajectory(n=3601):
    t = np.arange(n, dtype=float)
    r = np.where(t < 1800, 292.15, 297.55)
    y = 292.15 + 5.4 * (1 - np.exp(-np.maximum(t - 1800, 0) / 300.0))
    if n > 2500:
        y[2500] += 3.0  # a one-sample spike
    u = np.clip(40 + 0.01 * t, 0, 100)
    return {
        "t": t.tolist(),
        "y": y.tolist(),
        "r": r.tolist(),
        "u": u.tolist(),
        "z": {"T_in": (288 + 0 * t).tolist()},
        "outputs": {"Q": (t * 2).tolist()},
    }


def test_pack_round_trip_is_exact():
    runs = {"tested": _trajectory(), "reference": _trajectory(11)}
    back = timeseries.unpack(timeseries.pack(runs))
    for run, traj in runs.items():
        for key in ("t", "y", "r", "u"):
            np.testing.assert_array_equal(back[run][key], np.asarray(traj[key]))
        np.testing.assert_array_equal(back[run]["z"]["T_in"], np.asarray(traj["z"]["T_in"]))
        np.testing.assert_array_equal(back[run]["outputs"]["Q"], np.asarray(traj["outputs"]["Q"]))


def test_pack_compresses_smooth_series():
    runs = {"tested": _trajectory()}
    raw_bytes = 6 * 3601 * 8
    assert len(timeseries.pack(runs)) < raw_bytes / 2


def test_preview_is_small_and_keeps_extremes_and_the_step():
    traj = _trajectory()
    preview = timeseries.unpack_preview(timeseries.pack_preview({"tested": traj}))["tested"]
    assert len(preview["t"]) <= 600
    assert len(preview["t"]) == len(preview["y"]) == len(preview["u"]) == len(preview["z"]["T_in"])
    assert max(preview["y"]) == max(traj["y"])  # the spike survives
    assert 2500.0 in preview["t"]
    assert min(preview["r"]) == 292.15 and max(preview["r"]) == 297.55
    # The first sample after the step is kept and the sample before it is still at the old
    # setpoint, so a step-shaped (hv) line shows the step at its time.
    k = preview["t"].index(1800.0)
    assert preview["r"][k] == 297.55 and preview["r"][k - 1] == 292.15


def test_nothing_to_store_gives_none():
    assert timeseries.pack({}) is None
    assert timeseries.pack_preview({}) is None
    assert timeseries.unpack(None) == {}
