"""The batched online monitor gives exactly the single monitors' verdicts and robustness."""

import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from intermittent_env.mtl import Monitor
from intermittent_env.mtl.batch_monitor import BatchMonitor
from intermittent_env.mtl.predicates import box_margins
from intermittent_env.scenarios import get_scenario, random_scenario

from .mtl_random import REGIONS, random_formula, random_trace


def _assert_same(batch, monitors):
    assert batch.t.tolist() == [m.t for m in monitors]
    assert batch.strong.tolist() == [m.strong for m in monitors]
    assert batch.weak.tolist() == [m.weak for m in monitors]
    assert batch.strong_robustness.tolist() == [m.strong_robustness for m in monitors]
    assert batch.weak_robustness.tolist() == [m.weak_robustness for m in monitors]


def _batch_monitor(phi, regions, n, compiled):
    """A batch monitor stepped by its compiled tables, or by the numpy path (the one of
    atom tables too wide for the tables)."""
    batch = BatchMonitor(phi, regions, n)
    assert batch._tables is not None  # these tables are narrow enough
    if not compiled:
        batch._tables = None
    return batch


@pytest.mark.parametrize("compiled", [True, False])
@settings(max_examples=120, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 14))
def test_batch_monitor_equals_single_monitors(compiled, seed, length):
    """Five traces of a random formula, fed together (all, or some skipped at some samples),
    some restarted: every verdict and robustness equals a single monitor's, exactly."""
    rng = np.random.default_rng(seed)
    phi = random_formula(rng)
    _feed_against_single_monitors(_batch_monitor(phi, REGIONS, 5, compiled), phi, rng, length)


def _feed_against_single_monitors(batch, phi, rng, length):
    """Feed ``batch`` and single monitors random traces (all, or some skipped at some
    samples, some restarted), checking after every sample that they agree."""
    n = batch.n
    traces = [random_trace(rng, length) for _ in range(n)]
    monitors = [Monitor(phi, REGIONS) for _ in range(n)]
    _assert_same(batch, monitors)
    pos = [0] * n
    for _ in range(length):
        envs = np.flatnonzero(rng.random(n) < 0.8)
        if rng.random() < 0.15:
            restart = np.array([int(rng.integers(n))])
            batch.reset(restart)
            monitors[restart[0]].reset()
        sample = {k: np.stack([traces[e][k][pos[e] % length] for e in envs])
                  for k in traces[0]} if len(envs) else None
        if sample is not None:  # all traces fed: as envs, or as None (every trace)
            batch.update(sample, None if len(envs) == n and rng.random() < 0.5 else envs)
            for e in envs.tolist():
                monitors[e].update({k: v[pos[e] % length] for k, v in traces[e].items()})
                pos[e] += 1
        _assert_same(batch, monitors)


class _CompactingMonitor(BatchMonitor):
    """Interns its residuals again past 2 ids, counting how often."""

    max_residuals = 2
    compactions = 0

    def _compact(self):
        on_tables = self._tables is not None
        super()._compact()
        type(self).compactions += 1
        assert len(self._formulas) <= 3 * self.n  # the roots, residuals and skeletons held
        assert (self._tables is not None) == on_tables


@pytest.mark.parametrize("compiled", [True, False])
def test_batch_monitor_compacting_its_residual_ids_keeps_the_values(compiled):
    """With ``max_residuals`` tiny the monitor interns its residuals again at almost every
    sample, restarts included: still exactly the single monitors' values."""
    _CompactingMonitor.compactions = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        phi = random_formula(rng)
        batch = _CompactingMonitor(phi, REGIONS, 5)
        if not compiled:
            batch._tables = None
        _feed_against_single_monitors(batch, phi, rng, 12)
    assert _CompactingMonitor.compactions > 100


@pytest.mark.parametrize("compiled", [True, False])
def test_batch_monitor_on_the_mission_specs(compiled):
    rng = np.random.default_rng(0)
    for scenario in [get_scenario("paper-1"), get_scenario("paper-2"), random_scenario(3)]:
        regions = dict(scenario.regions)
        batch = _batch_monitor(scenario.phi_p, regions, 64, compiled)
        monitors = [Monitor(scenario.phi_p, regions) for _ in range(64)]
        y = np.cumsum(rng.normal(0, 5, (100, 64, 3)), axis=0) * [1, 1, 0.2] + [0, 0, 6]
        for sample in y:
            batch.update({"y0": sample})
            for m, p in zip(monitors, sample, strict=True):
                m.update({"y0": p})
            _assert_same(batch, monitors)
        assert not batch.weak.all() and np.isfinite(batch.weak_robustness).any()


@pytest.mark.parametrize("points,boxes", [
    ((1024, 1, 3), (4, 3)),  # a batch against shared boxes (the transposed path)
    ((1024, 1, 3), (1024, 6, 3)),  # each env its own boxes
    ((40, 12, 1, 3), (40, 1, 5, 3)),  # planned positions, per-env boxes
    ((5, 3), (3,)),  # a few points, one box (one reduction)
    ((3,), (3,)),
])
def test_box_margins_equal_the_reduction_they_replace(points, boxes):
    rng = np.random.default_rng(4)
    p = rng.normal(0, 10, points)
    lo = rng.normal(-15, 5, boxes)
    hi = lo + rng.uniform(20, 40, boxes)
    expected = np.minimum(p - lo, hi - p).min(axis=-1)
    got = box_margins(p, lo, hi)
    assert got.shape == expected.shape
    np.testing.assert_array_equal(got, expected)
    if np.size(got) > 100:  # inside and outside both occur
        assert (got > 0).any() and (got < 0).any()


@pytest.mark.parametrize("per_env", [False, True])
def test_compiled_box_margins_equal_box_margins(per_env):
    """Points ``(n, 3)`` against shared boxes or each row its env's (some rows picked
    twice, some boxes empty: margin -inf), with points on faces and corners."""
    from intermittent_env.mtl.predicates import box_margins_of_rows, inside_any_box
    rng = np.random.default_rng(5)
    tables, A, n = (7 if per_env else 1), 4, 300
    lo = rng.normal(-15, 5, (tables, A, 3))
    hi = lo + rng.uniform(20, 40, (tables, A, 3))
    lo[:, -1], hi[:, -1] = np.inf, -np.inf  # an absent region: the empty box
    rows = rng.integers(0, tables, n) if per_env else np.zeros(0, dtype=np.int64)
    p = rng.normal(0, 10, (n, 3))
    t = rows if per_env else np.zeros(n, dtype=np.int64)
    p[:20] = lo[t[:20], 0]  # on a corner
    p[20:40, 1] = hi[t[20:40], 1, 1]  # on a face
    got = np.empty((n, A))
    assert box_margins_of_rows(p, lo, hi, rows, got)
    bad = p.copy()
    bad[7, 2] = np.nan
    assert not box_margins_of_rows(bad, lo, hi, rows, np.empty((n, A)))
    expected = box_margins(p[:, None, :], lo[t], hi[t])
    np.testing.assert_array_equal(got, expected)
    assert (got[:, 0] > 0).any() and (got[:, 0] < 0).any() and (got[:40] == 0).any()
    inside = np.empty(n, dtype=bool)
    inside_any_box(p, lo, hi, rows, inside)
    assert np.array_equal(inside, (expected >= 0).any(axis=1)) and 0 < inside.sum() < n


def test_batch_monitor_of_a_wide_atom_table_takes_the_numpy_path():
    """More atoms than the compiled Boolean table's columns allow: the numpy path, the same
    values as single monitors."""
    from intermittent_env.mtl import parse
    from intermittent_env.mtl.compiled_monitor import MAX_DENSE_ATOMS

    phi = parse(" & ".join(f"F[0,2] x <= {i / 10}" for i in range(MAX_DENSE_ATOMS + 1)))
    batch = BatchMonitor(phi, None, 3)
    assert batch._tables is None
    monitors = [Monitor(phi) for _ in range(3)]
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.uniform(-0.5, 1.5, 3)
        batch.update({"x": x})
        for m, v in zip(monitors, x.tolist(), strict=True):
            m.update({"x": v})
        _assert_same(batch, monitors)


def test_batch_monitor_outgrowing_its_compiled_table_goes_on_in_numpy(monkeypatch, caplog):
    """Past ``TransitionTables.max_cells`` the monitor compacts its residual ids; when the
    residuals its traces hold still do not fit, it drops its dense table mid-run, says so,
    and goes on by the numpy path with the same state: still exactly the single monitors'
    values."""
    from intermittent_env.mtl import parse
    from intermittent_env.mtl.compiled_monitor import TransitionTables

    monkeypatch.setattr(TransitionTables, "max_cells", 16)
    phi = parse("G[0,30] (x <= 0.5 -> F[0,6] x >= 0.7)")
    batch = BatchMonitor(phi, None, 4)
    monitors = [Monitor(phi) for _ in range(4)]
    rng = np.random.default_rng(2)
    compiled_samples = 0
    with caplog.at_level(logging.WARNING, logger="intermittent_env.mtl.batch_monitor"):
        for _ in range(40):
            compiled_samples += batch._tables is not None
            x = rng.uniform(0, 1, 4)
            batch.update({"x": x})
            for m, v in zip(monitors, x.tolist(), strict=True):
                m.update({"x": v})
            _assert_same(batch, monitors)
    assert batch._tables is None and 2 <= compiled_samples < 40
    assert "numpy path from now on" in caplog.text
