"""Differential test against rtamt 0.4.10 (a dev dependency; never skipped)."""

import numpy as np

from intermittent_env.mtl import necessary_length, robustness, robustness_signal

from .mtl_random import SCALARS, random_formula
from .rtamt_bridge import rtamt_robustness

N_FORMULAS = 1000


def test_robustness_agrees_with_rtamt_on_1000_random_formulas():
    rng = np.random.default_rng(20261213)
    checked = 0
    for _ in range(N_FORMULAS):
        phi = random_formula(rng, depth=3, max_bound=4, unbounded=False, vectors=False,
                             constants=False)
        need = int(necessary_length(phi))
        # long enough to cover every window at t=0 (rtamt 0.4.10 fails on 1-sample traces)
        n = max(2, need + 1 + int(rng.integers(0, 6)))
        trace = {name: np.round(rng.normal(size=n), 3) for name in SCALARS}
        theirs = rtamt_robustness(phi, trace)
        ours = robustness(phi, trace, view="complete")
        assert abs(ours - theirs[0]) <= 1e-9, (str(phi), ours, theirs[0])
        covered = robustness_signal(phi, trace, view="complete")
        np.testing.assert_allclose(covered, theirs[: len(covered)], atol=1e-9, rtol=0,
                                   err_msg=str(phi))
        checked += 1
    assert checked == N_FORMULAS
