"""analysis.periodicity.recurrence_period: the one periodicity detector (strobe points of the
sweep, the classification, the reproduction's simultaneity claim)."""

import math

import numpy as np
import pytest

from analysis.classify import classify
from analysis.periodicity import recurrence_period
from analysis.sections import stroboscopic


def test_period_two_from_a_stroboscopic_section():
    # x = cos(om t) + 0.3 cos(om t / 2): strobed at the period of om, it alternates between 1.3 and 0.7
    om = 1.7
    t = np.arange(0.0, 40 * 2 * math.pi / om, 0.041)
    x = np.cos(om * t) + 0.3 * np.cos(om * t / 2)
    v = -om * np.sin(om * t) - 0.15 * om * np.sin(om * t / 2)
    sec = stroboscopic(t, x, v, 2 * math.pi / om, t_start=20 * 2 * math.pi / om)
    pts = np.c_[sec.x, sec.v]
    p, err = recurrence_period(pts, 1e-3 * np.abs(pts).max())
    assert p == 2 and err < 1e-6  # the cubic Hermite strobe is exact to ~1e-7 here
    assert recurrence_period(pts[:, 0], 1e-3)[0] == 2


def test_exact_periods_and_none():
    assert recurrence_period(np.ones((10, 2)), 0.0) == (1, 0.0)
    assert recurrence_period(np.tile([1.0, 2.0, 3.0], 5), 1e-12)[0] == 3
    k = np.arange(40)
    p, err = recurrence_period(np.cos(2 * math.pi * math.sqrt(2) * k), 1e-3)  # irrational rotation
    assert p == 0 and err > 1e-3
    # a period is tested only when it repeats at least once: 5 points cannot show period 3
    assert recurrence_period([1.0, 2.0, 3.0, 1.0, 2.0], 1e-12, max_period=8)[0] == 0
    # the tolerance is absolute: a 1e-4 wobble on a period-1 orbit passes 1e-3, not 1e-5
    wobble = 1.0 + 1e-4 * np.cos(2.2 * np.arange(30))
    assert recurrence_period(wobble, 1e-3)[0] == 1 and recurrence_period(wobble, 1e-5)[0] == 0


def test_classify_reports_the_detectors_period():
    pts = np.tile(np.array([[0.1, 0.2], [0.3, -0.1], [0.0, 0.05], [-0.2, 0.1]]), (25, 1))
    pts += 1e-9 * np.random.default_rng(0).standard_normal(pts.shape)
    c = classify(pts)
    assert c.label == "periodic" and c.period == recurrence_period(pts, 1e-3 * c.scale)[0] == 4


def test_bad_input():
    with pytest.raises(ValueError, match="max_period"):
        recurrence_period(np.ones(5), 0.1, max_period=0)
    with pytest.raises(ValueError, match="tol"):
        recurrence_period(np.ones(5), -1.0)
    with pytest.raises(ValueError, match="finite"):
        recurrence_period([1.0, np.nan], 0.1)
