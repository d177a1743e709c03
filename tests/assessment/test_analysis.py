"""eta, worst cases, the parameter cluster, improvement and vendor terms by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from assessment.advice.analysis import (
    cluster_parameters,
    derivative_negligible,
    eta,
    eta_statistics,
    improvement,
    select_worst_cases,
    vendor_terms,
)


def test_eta_of_the_papers_example_scenario():
    # Fig. 8: ITAE 869 501 K s^2 tested, 9064 K s^2 optimal -> "the ITAE-index results in 0.01".
    assert eta(9064.0, 869501.0) == pytest.approx(0.010424, abs=1e-6)


def test_eta_is_the_raw_ratio_and_may_exceed_one():
    assert eta(102.0, 100.0) == pytest.approx(1.02)


def test_eta_edge_cases():
    assert eta(0.0, 0.0) == 1.0
    assert eta(1.0, 0.0) == math.inf
    assert math.isnan(eta(math.nan, 3.0))
    with pytest.raises(ValueError):
        eta(-1.0, 2.0)


ETAS = [0.5, None, 0.1, 0.9, 0.1, math.nan, 0.3]


def test_worst_cases_are_the_lowest_skipping_failed_ones():
    # Usable: 0:0.5, 2:0.1, 3:0.9, 4:0.1, 6:0.3; ties keep index order.
    assert select_worst_cases(ETAS, count=2) == [2, 4]
    assert select_worst_cases(ETAS, count=3) == [2, 4, 6]


def test_worst_cases_add_every_eta_below_the_threshold():
    assert select_worst_cases(ETAS, count=1, eta_below=0.6) == [2, 4, 6, 0]
    assert select_worst_cases(ETAS, count=3, eta_below=0.05) == [2, 4, 6]


def test_worst_cases_with_more_requested_than_usable():
    assert select_worst_cases(ETAS, count=10) == [2, 4, 6, 0, 3]
    assert select_worst_cases([None, None], count=5) == []


def test_eta_statistics_by_hand():
    stats = eta_statistics([0.2, None, 0.4, math.nan, 0.9])
    assert stats == {"mean": pytest.approx(0.5), "median": 0.4, "min": 0.2, "max": 0.9}
    assert eta_statistics([None]) == {"mean": None, "median": None, "min": None, "max": None}


def test_cluster_centre_odd_count_by_hand():
    params = np.array([[1.0, 100.0, 0.0], [16.0, 800.0, 1.0], [4.0, 200.0, 5.0]])
    cluster = cluster_parameters(params, indices=[7, 3, 9])
    assert (cluster.kp, cluster.ti, cluster.td) == pytest.approx((4.0, 200.0, 1.0))
    assert cluster.members == [7, 3, 9]


def test_cluster_centre_even_count_is_the_geometric_mean_of_the_middle_pair():
    # Kp sorted 1, 4, 9, 100 -> sqrt(4 * 9) = 6; Ti 10, 40, 90, 1000 -> sqrt(40 * 90) = 60;
    # Td 0, 2, 4, 10 -> (2 + 4) / 2 = 3. Kp IQR with linear interpolation: 25 % at position
    # 0.75 -> 1 + 0.75 * 3 = 3.25; 75 % at 2.25 -> 9 + 0.25 * 91 = 31.75.
    params = np.array([[9, 90, 4], [1, 10, 0], [100, 1000, 10], [4, 40, 2]], dtype=float)
    cluster = cluster_parameters(params)
    assert cluster.kp == pytest.approx(6.0)
    assert cluster.ti == pytest.approx(60.0)
    assert cluster.td == 3.0
    assert cluster.kp_range == pytest.approx((3.25, 31.75))


def test_cluster_drops_unusable_rows_and_serialises():
    params = np.array([[2.0, 50.0, 0.0], [np.nan, 10.0, 0.0], [8.0, 200.0, 0.0]])
    cluster = cluster_parameters(params, indices=[0, 1, 2])
    assert cluster.members == [0, 2]
    assert cluster.kp == pytest.approx(4.0)
    data = cluster.to_dict()
    assert data["kp_range"] == list(cluster.kp_range) and data["members"] == [0, 2]
    with pytest.raises(ValueError, match="no usable"):
        cluster_parameters(np.array([[np.nan, 1.0, 0.0]]))


def test_improvement_of_the_papers_pump_loop():
    # ITAE 358.66 before, 54.01 after: "approx. 85 %".
    assert improvement(358.66, 54.01) == pytest.approx(0.8494, abs=1e-4)
    assert improvement(10.0, 12.0) == pytest.approx(-0.2)
    assert improvement(0.0, 0.0) == 0.0
    assert math.isnan(improvement(0.0, 1.0))


def test_derivative_negligible():
    assert derivative_negligible(100.0, 101.0, tolerance=0.02)
    assert not derivative_negligible(100.0, 103.0, tolerance=0.02)
    assert derivative_negligible(100.0, 95.0, tolerance=0.02)  # better without Td


def test_vendor_terms_by_hand():
    # The paper's improved pump loop: Kp = 11.25 %/K, Ti = 300 s, Td = 0.
    terms = vendor_terms(11.25, 300.0, 0.0)
    assert terms["xp"] == pytest.approx(100 / 11.25)  # 8.89 K for the full 0-100 % span
    assert terms["tn"] == 300.0 and terms["tv"] == 0.0
    assert terms["ki"] == pytest.approx(0.0375) and terms["kd"] == 0.0
    assert vendor_terms(2.0, 100.0, 30.0, u_range=80.0)["xp"] == 40.0
    assert vendor_terms(2.0, 100.0, 30.0)["kd"] == 60.0
    no_integral = vendor_terms(2.0, None, 0.0)
    assert no_integral["tn"] is None and no_integral["ki"] is None
