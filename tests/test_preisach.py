"""Preisach operator properties (docs/model.md §3): bounds, monotonicity, wiping-out,
congruent minor loops, inverse round trip, FOD identification."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_mujoco.wire import preisach
from sma_mujoco.wire.materials import FLEXINOL_150UM
from sma_mujoco.wire.preisach import EverettTable, Preisach

TABLE = preisach.plant_everett(FLEXINOL_150UM)


def gaussian_table(levels=41):
    def density(a, b):
        return np.exp(-((a - 0.65) ** 2 + (b - 0.35) ** 2) / 0.02)
    return EverettTable.from_density(density, 0.0, 1.0, levels)


SYNTH = gaussian_table()
inputs = st.lists(st.floats(min_value=-30, max_value=230, allow_nan=False), min_size=1, max_size=40)


@settings(max_examples=200, deadline=None)
@given(inputs)
def test_output_bounded(us):
    p = Preisach(TABLE)
    ys = p.run(us)
    assert np.all(ys >= -1e-12) and np.all(ys <= 1 + 1e-12)


@settings(max_examples=100, deadline=None)
@given(inputs, st.floats(min_value=-30, max_value=230), st.booleans())
def test_monotone_along_monotone_input(history, end, _):
    p = Preisach(TABLE)
    p.run(history)
    start = p.input[0]
    path = np.linspace(start, end, 30)
    ys = p.run(path)
    d = np.diff(ys)
    if end >= start:
        assert np.all(d >= -1e-12)
    else:
        assert np.all(d <= 1e-12)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(min_value=0, max_value=1), min_size=2, max_size=12),
       st.floats(min_value=0, max_value=1))
def test_wiping_out(extrema, probe):
    """A new maximum above every stored one erases them: the state then equals the
    state reached by a single monotone rise from the base."""
    top = max(extrema) + 0.01
    p = Preisach(SYNTH)
    p.run(list(extrema) + [top])
    q = Preisach(SYNTH)
    q.run([top])
    assert np.allclose(p.memory(), q.memory())
    # and the future is identical for any continuation
    assert np.isclose(p.trial([probe])[0], q.trial([probe])[0], atol=1e-12)


def test_wiping_out_of_minima():
    p = Preisach(SYNTH)
    p.run([0.9, 0.2, 0.8, 0.3, 0.7, 0.1])  # 0.1 is below minima 0.2 and 0.3
    q = Preisach(SYNTH)
    q.run([0.9, 0.1])
    assert np.allclose(p.memory(), q.memory())


@settings(max_examples=100, deadline=None)
@given(st.floats(0.3, 0.45), st.floats(0.55, 0.7), st.floats(0.0, 0.25), st.floats(0.0, 0.25),
       st.floats(0.75, 1.0), st.floats(0.75, 1.0))
def test_congruent_minor_loops(u1, u2, lo_a, lo_b, hi_a, hi_b):
    """Loops between the same two input extrema are vertical translates (Mayergoyz),
    whatever the history before them."""
    def loop(history):
        p = Preisach(SYNTH)
        p.run(history)
        path = np.r_[np.linspace(u2, u1, 15), np.linspace(u1, u2, 15)]
        return p.run(path)
    a = loop([hi_a, lo_a, u2])
    b = loop([hi_b, lo_b, u2])
    diff = a - b
    assert np.allclose(diff, diff[0], atol=1e-9)
    assert np.isclose(a[0], a[-1], atol=1e-12)  # the loop closes (return-point memory)


@settings(max_examples=200, deadline=None)
@given(inputs, st.floats(0.0, 1.0))
def test_inverse_round_trip(history, target):
    p = Preisach(TABLE)
    p.run(history)
    u = p.inverse([target])
    y = p.trial(u)[0]
    lo_reach = p.trial([TABLE.lo])[0]
    hi_reach = p.trial([TABLE.hi])[0]
    expected = min(max(target, lo_reach), hi_reach)
    assert y == pytest.approx(expected, abs=1e-7)


@pytest.mark.parametrize("table", [TABLE, SYNTH], ids=["plant", "gaussian"])
def test_a_vanishing_minor_loop_changes_the_output_by_a_vanishing_amount(table):
    """docs/model.md §3.2: F is continuous and 0 on α = β, also inside a cell the diagonal cuts
    (bilinear there gave F(β⁺, β) = F(u_i+1, u_i)·f·(1 − f): a finite step for a vanishing loop)."""
    span = table.hi - table.lo
    delta = 3 * preisach.REVERSAL_EPS * span   # just above the reversal threshold: a real extremum
    slope = float(np.max(np.diff(table.values, axis=0))) / table.du
    for x in np.linspace(table.lo + 0.01 * span, table.hi - 0.01 * span, 997):
        assert 0.0 <= table(x + delta, x) <= 1.01 * slope * delta
        p = Preisach(table)
        y = p.run([table.hi, x, x + delta, x])   # down to x, a tiny rise, back: the loop closes
        assert len(p.memory()) == 3              # the rise was stored (and wiped again)
        assert abs(y[2] - y[1]) <= 1.01 * slope * delta and y[3] == pytest.approx(y[1], abs=1e-15)


def test_inverse_respects_wiping_out():
    p = Preisach(SYNTH)
    p.run([0.8, 0.3])
    u = p.inverse([SYNTH(0.9, SYNTH.lo)])  # needs an input above the stored max
    assert u[0] > 0.8
    p.update(u)
    assert len(p.memory()) == 2  # the old extrema are wiped


def test_trial_does_not_change_memory():
    p = Preisach(TABLE)
    p.run([80, 50, 70])
    before = p.get_state()
    p.trial([10.0]); p.trial([150.0]); p.inverse([0.3])
    after = p.get_state()
    for x, y in zip(before, after):
        assert np.array_equal(x, y)


def test_fod_identification_recovers_everett_table():
    grid = SYNTH.grid[::4]
    p = Preisach(SYNTH)
    y_alpha = np.zeros(grid.size)
    y_ab = np.zeros((grid.size, grid.size))
    for i, a in enumerate(grid):
        p.reset()
        y_alpha[i] = p.update([a])[0]
        for j in range(i, -1, -1):
            y_ab[i, j] = p.update([grid[j]])[0]
    ident = EverettTable.from_fod(grid, y_alpha, y_ab)
    for a in np.linspace(0, 1, 9):
        for b in np.linspace(0, a, 5):
            assert ident(a, b) == pytest.approx(SYNTH(a, b), abs=0.05)  # coarse-grid interpolation
    assert np.allclose(ident.values, SYNTH.values[::4, ::4], atol=1e-12)


def test_plant_major_loop_places_branches():
    """Heating branch between As and Af (≈85 % done at Af), cooling between Ms and Mf."""
    m = FLEXINOL_150UM
    p = Preisach(TABLE)
    up = np.linspace(TABLE.lo, TABLE.hi, 961)
    y_up = p.run(up)
    y_dn = p.run(up[::-1])[::-1]
    at = lambda y, u: float(np.interp(u, up, y))
    assert at(y_up, m.as_c) < 0.1
    assert 0.75 < at(y_up, m.af_c) < 0.95
    assert at(y_up, m.af_c + 60) > 0.97
    assert at(y_dn, m.ms_c) > 0.5
    assert at(y_dn, m.mf_c - 5) < 0.05
    assert at(y_up, 60.0) < 0.01 and at(y_dn, 60.0) > 0.8  # hysteresis gap


def test_bad_table_rejected():
    with pytest.raises(ValueError, match="square"):
        EverettTable(values=np.zeros((3, 4)), lo=0, du=1)
    with pytest.raises(ValueError, match="NaN"):
        EverettTable(values=np.full((3, 3), np.nan), lo=0, du=1)
    with pytest.raises(ValueError, match="du"):
        EverettTable(values=np.zeros((3, 3)), lo=0, du=0)


def test_nan_input_rejected():
    with pytest.raises(ValueError, match="NaN"):
        Preisach(TABLE).update([np.nan])
