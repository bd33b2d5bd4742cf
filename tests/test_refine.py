"""analysis.refine on synthetic label functions (no simulation): the fine grid's axes, a planted
boundary located to the finest cell, the fill, the criterion's keys, and the shell's use of it is
in tests/test_refine_map.py."""

import numpy as np
import pytest

from analysis import refine as rf
from analysis.validate import ParameterError


def run(label_fn, ny, nx, levels, criterion=rf.Criterion(on=("label",))):
    """Refine label_fn(iy, ix) (fine indices) and return (state, filled labels, evaluated count)."""
    calls = []

    def evaluate(r, iy, ix):
        calls.append(len(iy))
        return dict(label=label_fn(iy, ix))

    state = rf.refine(ny, nx, levels, criterion, evaluate)
    lab = np.zeros(state.known.shape, np.int64)
    iy, ix = np.nonzero(state.known)
    lab[iy, ix] = label_fn(iy, ix)
    for plan in rf.edge_fill_plans(state) + [rf.fill_plan(state)]:  # skipped edge midpoints first
        ny_, nx_ = plan.nearest
        lab[plan.iy, plan.ix] = lab[ny_, nx_]
    return state, lab, sum(calls)


def uniform(label_fn, shape):
    gy, gx = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    return label_fn(gy, gx)


def test_fine_axis_is_the_uniform_linspace_to_the_bit_and_halves_lists():
    for a, b, n in ((0.0, 354.0, 60), (2.5, 6.0, 36), (0.1, 0.7, 7)):
        coarse = np.linspace(a, b, n)
        for levels in (1, 2, 3):
            fine = rf.fine_axis(coarse, levels)
            assert np.array_equal(fine, np.linspace(a, b, (n - 1) * 2 ** levels + 1))
            assert np.array_equal(fine[::2 ** levels], coarse)  # the coarse points are fine points, bit for bit
    listed = rf.fine_axis([0.0, 58.0, 120.0], 2)
    assert listed.tolist() == [0.0, 14.5, 29.0, 43.5, 58.0, 73.5, 89.0, 104.5, 120.0]
    with pytest.raises(ParameterError):
        rf.fine_axis([1.0], 1)


def test_grid_level():
    iy, ix = np.meshgrid(np.arange(9), np.arange(9), indexing="ij")
    lev = rf.grid_level(iy, ix, 3)
    assert lev[0, 0] == lev[8, 0] == lev[0, 8] == 0 and lev[4, 4] == 1 and lev[2, 6] == 2 and lev[1, 0] == 3
    assert (lev[::8, ::8] == 0).all() and (lev[1::2, :] == 3).all()


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_a_planted_boundary_is_located_to_the_finest_cell(levels):
    """Label 1 below the curve y = c(x), 2 above it (a smooth curve that crosses the map), on a
    coarse 9 x 12 grid: every finest cell the curve crosses has its four corners computed, the
    refined map equals the uniform one at every point, and far fewer points were computed."""
    ny, nx = 9, 12
    shape = (rf.fine_size(ny, levels), rf.fine_size(nx, levels))
    s = 2 ** levels

    def label_fn(iy, ix):
        x, y = np.asarray(ix) / s, np.asarray(iy) / s  # coarse units
        return np.where(y > 4.0 + 2.5 * np.sin(0.5 * x + 0.3), 2, 1)

    state, lab, evaluated = run(label_fn, ny, nx, levels)
    ref = uniform(label_fn, shape)
    np.testing.assert_array_equal(lab, ref)
    crossed = (ref[:-1, :-1] != ref[1:, :-1]) | (ref[:-1, :-1] != ref[:-1, 1:]) | (ref[:-1, :-1] != ref[1:, 1:])
    corners = state.known[:-1, :-1] & state.known[1:, :-1] & state.known[:-1, 1:] & state.known[1:, 1:]
    assert crossed.any() and (corners[crossed]).all()  # located to the finest cell
    assert (state.owner[crossed] == levels).all()
    assert evaluated == state.known.sum() and len(state.rounds) >= levels + 1
    if levels >= 2:
        assert evaluated < 0.5 * ref.size
    # every point computed once: the rounds are disjoint
    seen = np.concatenate([iy * shape[1] + ix for iy, ix in state.rounds])
    assert len(seen) == len(np.unique(seen))


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_computing_only_disagreeing_edges_locates_the_boundary_with_fewer_points(levels):
    """Criterion.edges "disagreeing" on the planted boundary above: a split cell computes its centre
    and only the midpoints of edges whose points disagree; the others are skipped and filled from
    their edge. The refined map still equals the uniform one at every point, every finest cell the
    curve crosses is a finest leaf whose corners are computed or skipped, a skipped point's edge
    ends carry its label, and fewer points are computed than with every edge."""
    ny, nx = 9, 12
    shape = (rf.fine_size(ny, levels), rf.fine_size(nx, levels))
    s = 2 ** levels

    def label_fn(iy, ix):
        x, y = np.asarray(ix) / s, np.asarray(iy) / s
        return np.where(y > 4.0 + 2.5 * np.sin(0.5 * x + 0.3), 2, 1)

    ref = uniform(label_fn, shape)
    _, _, every = run(label_fn, ny, nx, levels)
    state, lab, evaluated = run(label_fn, ny, nx, levels, rf.Criterion(on=("label",), edges="disagreeing"))
    np.testing.assert_array_equal(lab, ref)
    assert evaluated == state.known.sum() < every and state.skipped.any() and not (state.skipped & state.known).any()
    crossed = (ref[:-1, :-1] != ref[1:, :-1]) | (ref[:-1, :-1] != ref[:-1, 1:]) | (ref[:-1, :-1] != ref[1:, 1:])
    have = state.known | state.skipped
    corners = have[:-1, :-1] & have[1:, :-1] & have[:-1, 1:] & have[1:, 1:]
    assert crossed.any() and corners[crossed].all() and (state.owner[crossed] == levels).all()
    for plan in rf.edge_fill_plans(state):
        assert (ref[plan.y0, plan.x0] == ref[plan.iy, plan.ix]).all() and (ref[plan.y1, plan.x1] == ref[plan.iy, plan.ix]).all()
        assert ((plan.y0 == plan.y1) | (plan.x0 == plan.x1)).all()  # an edge, not a cell
    levels_of = rf.levels_of(state)
    assert (levels_of[state.skipped] == rf.grid_level(*np.nonzero(state.skipped), levels) - 1).all()


def test_an_island_inside_an_agreed_cell_is_missed_and_the_halo_or_the_grid_bounds_it():
    """What a filled point can miss: an island of label 2 strictly inside one coarse cell touches no
    coarse point and is filled as 1; an island that holds a coarse point is found and resolved."""
    levels, s = 2, 4
    small = lambda iy, ix: np.where((abs(np.asarray(iy) - 10) <= 1) & (abs(np.asarray(ix) - 10) <= 1), 2, 1)
    _, lab, _ = run(small, 6, 6, levels)
    assert (lab == 1).all()  # missed: documented
    holds = lambda iy, ix: np.where((abs(np.asarray(iy) - 8) <= 2) & (abs(np.asarray(ix) - 8) <= 2), 2, 1)
    shape = (rf.fine_size(6, levels), rf.fine_size(6, levels))
    _, lab, _ = run(holds, 6, 6, levels)
    np.testing.assert_array_equal(lab, uniform(holds, shape))
    # an island one cell away from a boundary: missed with the closure alone, found with a halo of one
    # cell (the cell next to the split ones is split too and its centre, the island, computed)
    near = lambda iy, ix: np.where((np.asarray(ix) >= 8) | ((np.asarray(iy) == 6) & (np.asarray(ix) == 2)), 2, 1)
    shape = (rf.fine_size(4, levels), rf.fine_size(4, levels))
    ref = uniform(near, shape)
    _, no_halo, n0 = run(near, 4, 4, levels)
    _, halo, n1 = run(near, 4, 4, levels, rf.Criterion(on=("label",), halo=1))
    assert no_halo[6, 2] == 1 and (no_halo != ref).sum() == 1
    np.testing.assert_array_equal(halo, ref)
    assert n1 > n0


def test_filled_values_come_from_their_leaf():
    """Agreed cells filled: categorical values from the nearest corner, real ones bilinear."""
    state = rf.refine(3, 3, 2, rf.Criterion(on=("label",)), lambda r, iy, ix: dict(label=np.ones(len(iy), int)))
    assert state.known.sum() == 9 and len(state.rounds) == 1  # nothing disagrees: nothing refined
    plan = rf.fill_plan(state)
    assert plan.iy.size == 81 - 9 and (plan.level == 0).all()
    field = np.zeros((9, 9))
    field[::4, ::4] = np.arange(9.0).reshape(3, 3) * 10
    vals = plan.bilinear(field)
    k = np.flatnonzero((plan.iy == 2) & (plan.ix == 1))[0]  # between corners (0,0)=0,(0,4)=10,(4,0)=30,(4,4)=40
    assert vals[k] == pytest.approx(0.5 * (0.75 * 0 + 0.25 * 10) + 0.5 * (0.75 * 30 + 0.25 * 40))
    levels = rf.levels_of(state, plan)
    assert (levels[::4, ::4] == 0).all() and (levels == 0).all()


def test_the_criterion_keys():
    c = rf.Criterion()
    lab = np.array([1, 1, 1, 2, 2, 2, 3])
    per = np.array([1, 2, 1, 0, 0, 0, 0])
    lam = np.array([-0.5, -0.5, -0.5, 0.05, 0.3, np.nan, 0.3])
    err = np.array([0.0, 0.0, 0.0, 0.04, 0.01, np.nan, 0.2])
    k = c.key(lab, per, lam, err)
    assert k[0] != k[1]  # period differs
    assert k[0] == k[2]
    assert k[3] != k[4]  # 0.05 is inside 2 x 0.04; 0.3 is beyond 2 x 0.01
    assert len({k[3], k[4], k[5]}) == 3
    assert rf.Criterion(on=("label",)).key(lab, per, lam, err).tolist() == lab.tolist()
    loose = rf.Criterion(on=("sign",), sigmas=40)  # 0.3 is within 40 x 0.01: both inside the band
    assert loose.key(lab, per, lam, err)[4] == loose.key(lab, per, lam, err)[3]
    for bad in (dict(on=()), dict(on=("colour",)), dict(sigmas=-1), dict(halo=-1), dict(edges="some")):
        with pytest.raises(ParameterError):
            rf.Criterion(**bad)
