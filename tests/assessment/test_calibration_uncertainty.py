"""The calibration's standard errors and correlations: in closed form for linear residuals
whose parameters differ by eight orders of magnitude, and on the synthetic reheater against
an independent Jacobian (central differences in the FMU's units, steps relative to each value,
the covariance by a plain inverse in relative parameters)."""

from __future__ import annotations

import copy
import math
from types import SimpleNamespace

import numpy as np
import pytest

from assessment.measured.calibration import Objective, Simulator, calibrate
from assessment.measured.calibration_config import load_calibration
from assessment.measured.identifiability import scaled_covariance, uncertainty
from assessment.measured.synthetic import reheater_problem

# -- closed form ---------------------------------------------------------------------------------


def linear_case(rho: float, c: float):
    """Residuals r = A (p - p*) + e over three parameters of sizes 4e4 (W), 1.5e2 (s) and
    5e-4 (m3/s) with bounds of those widths. In normalised tuners the Jacobian's columns are
    u, c (rho u + sqrt(1 - rho^2) v) and 0.3 w (u, v, w orthonormal), so the covariance of
    the normalised tuners is s^2 [[1, -rho/c, 0], [-rho/c, 1/c^2, 0], [0, 0, 1/0.09]]
    / (1 - rho^2) (the last entry without the factor), scaled back by the widths."""
    rng = np.random.default_rng(3)
    m = 200
    q, _ = np.linalg.qr(rng.normal(size=(m, 4)))
    u, v, w, e = q.T
    jx = np.column_stack([u, c * (rho * u + math.sqrt(1 - rho**2) * v), 0.3 * w])
    residuals = 0.02 * e * math.sqrt(m - 3)  # s^2 = 0.02^2: e is orthogonal to the columns
    widths = np.array([4e4, 1.5e2, 5e-4])
    cov_x = np.array(
        [
            [1 / (1 - rho**2), -rho / (c * (1 - rho**2)), 0.0],
            [-rho / (c * (1 - rho**2)), 1 / (c**2 * (1 - rho**2)), 0.0],
            [0.0, 0.0, 1 / 0.09],
        ]
    )
    return jx, residuals, widths, 0.02**2 * cov_x * np.outer(widths, widths)


@pytest.mark.parametrize(("rho", "c"), [(0.0, 1.0), (0.6, 0.05), (-0.9, 20.0)])
def test_covariance_of_linear_residuals_is_the_closed_form(rho, c):
    jx, residuals, widths, expected = linear_case(rho, c)
    cov, corr, cond = scaled_covariance(jx, residuals, widths)
    se, want = np.sqrt(np.diag(cov)), np.sqrt(np.diag(expected))
    np.testing.assert_allclose(se, want, rtol=1e-9)
    assert corr[0, 1] == pytest.approx(-rho, abs=1e-9)
    assert corr[0, 2] == pytest.approx(0.0, abs=1e-9)
    # unit-norm columns: Gram [[1, rho, 0], [rho, 1, 0], [0, 0, 1]], eigenvalues 1 -+ rho, 1
    assert cond == pytest.approx(math.sqrt((1 + abs(rho)) / (1 - abs(rho))), rel=1e-9)


def test_a_tuner_the_goals_do_not_change_is_not_identifiable():
    jx, residuals, widths, expected = linear_case(0.3, 1.0)
    jx[:, 1] = 0.0
    cov, corr, _ = scaled_covariance(jx, residuals, widths)
    assert math.isinf(cov[1, 1]) and corr[0, 1] == 0.0
    assert math.sqrt(cov[0, 0]) == pytest.approx(0.02 * widths[0], rel=1e-9)
    tuners = [SimpleNamespace(name=n, low=0.0, high=w) for n, w in zip("abc", widths, strict=True)]
    out = uncertainty(
        tuners,
        {"a": 2e4, "b": 75.0, "c": 2.5e-4},
        np.full(3, 0.5),
        residuals,
        jx,
        tolerance=0.05,
        n_se=3,
        max_corr=0.95,
    )
    assert out["tuners"]["b"]["identifiable"] is False
    assert out["tuners"]["b"]["reason"] == "the goals do not change with it"
    assert out["tuners"]["b"]["standard_error"] is None


def test_two_tuners_with_the_same_effect_are_both_unfixed():
    jx, residuals, widths, _ = linear_case(0.0, 1.0)
    jx[:, 1] = 3.0 * jx[:, 0]
    cov, _, cond = scaled_covariance(jx, residuals, widths)
    assert math.isinf(cov[0, 0]) and math.isinf(cov[1, 1]) and not math.isinf(cov[2, 2])
    assert math.sqrt(cov[2, 2]) == pytest.approx(0.02 * widths[2] / 0.3, rel=1e-9)
    assert cond > 1e8


# -- the synthetic reheater against an independent Jacobian -------------------------------------


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """All four tuners in one class on day 1 of two, with the default screening."""
    problem = reheater_problem(tmp_path_factory.mktemp("uncertainty"), hours=48.0)
    config = copy.deepcopy(problem["config"])
    config["classes"] = [{"name": "all", "start": 0.0, "stop": 86400.0}]
    setup = load_calibration(config)
    return setup, calibrate(setup)


def independent_standard_errors(setup, values: dict) -> tuple[dict, np.ndarray]:
    """Central differences in FMU units with steps of 1e-4 of each value; the covariance
    s^2 (J_rel^T J_rel)^-1 in relative parameters (p_i d r / d p_i), scaled by the values."""
    cls = setup.classes[0]
    obj = Objective(Simulator.from_setup(setup), setup, [(cls.start, cls.stop)], setup.goals)
    names = list(values)

    def residuals(point: dict) -> np.ndarray:
        return obj.residuals_of(obj.simulate(point))

    r0 = residuals(values)
    cols = []
    for n in names:
        h = 1e-4 * values[n]
        up, down = residuals({**values, n: values[n] + h}), residuals({**values, n: values[n] - h})
        cols.append(values[n] * (up - down) / (2 * h))
    j_rel = np.column_stack(cols)
    s2 = float(r0 @ r0) / (r0.size - len(names))
    cov_rel = s2 * np.linalg.inv(j_rel.T @ j_rel)
    p = np.array([values[n] for n in names])
    cov = cov_rel * np.outer(p, p)
    se = np.sqrt(np.diag(cov))
    return dict(zip(names, se, strict=True)), cov / np.outer(se, se)


@pytest.mark.slow
def test_standard_errors_and_correlations_match_an_independent_jacobian(fitted):
    setup, result = fitted
    values = {n: p["value"] for n, p in result["parameters"].items()}
    # the four differ by eight orders of magnitude: W, s, W/K, m3/s
    assert values["Q_nom"] / values["V_flow_max"] > 1e7
    se, corr = independent_standard_errors(setup, values)
    unc = result["stages"][0]["uncertainty"]
    for name, want in se.items():
        assert result["parameters"][name]["standard_error"] == pytest.approx(want, rel=0.10), name
    assert unc["correlation"]["names"] == list(se)
    np.testing.assert_allclose(np.array(unc["correlation"]["matrix"]), corr, atol=0.10)
    assert all(abs(c) < 0.9 for c in np.array(unc["correlation"]["matrix"])[np.triu_indices(4, 1)])
