"""The per-sample spec penalty: invariant windows against the offline robustness signal."""

import numpy as np
import pytest

from intermittent_env.envs.spec_windows import SpecWindows, invariants
from intermittent_env.mtl import parse, robustness_signal, satisfies
from intermittent_env.scenarios import get_scenario


def test_invariants_split_the_paper_specs():
    phi = get_scenario("paper-2").phi_p
    bodies, rest = invariants(phi)
    assert [length for _, length in bodies] == [6, 0, 2] and rest == []
    assert str(bodies[2][0]) == str(parse("!G[0,2] in(y0, E)"))
    bodies, rest = invariants(parse("F in(y0, G1) & G in(y0, D)"))
    assert len(bodies) == 1 and [str(r) for r in rest] == [str(parse("F in(y0, G1)"))]


NESTED = ("G F[0,4] G[1,2] (in(y0, G1) | in(y0, E)) & G (in(y0, D) | F[1,3] in(y0, E))"
          " & !F (G[0,2] in(y0, E) & F[1,2] !in(y0, D))")


# a bounded Until: the windows evaluate it with the library, on the leader positions
UNTIL = "G (in(y0, D) U[0,3] in(y0, G1)) & G in(y0, D)"


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("scenario,spec", [("paper-1", None), ("paper-2", None),
                                           ("paper-2", NESTED), ("paper-1", UNTIL)])
def test_windows_count_every_violated_window_of_the_offline_signal(scenario, spec, compiled):
    """Over a random walk, the windows reported violated at sample t are exactly the bodies
    whose offline (strong) robustness at t - L is negative; none is missed or repeated
    (also for nested windows), by the compiled code of the bodies and by the numpy signals
    (the only path of a body with ``U``)."""
    s = get_scenario(scenario)
    if spec is not None:
        from dataclasses import replace

        s = replace(s, spec=spec)
    regions = dict(s.regions)
    rng = np.random.default_rng(1)
    T = 120
    y = np.cumsum(rng.normal(0, 6, (T, 3)), axis=0) * [1, 1, 0.2] + [0, 0, 5]
    windows = SpecWindows(s.phi_p, regions, n_envs=2)
    assert (windows._pack() is not None) == (spec != UNTIL)
    if not compiled:
        windows._codes.append(None)  # a body without code: the numpy signals decide
        windows._packed = None
        assert windows._pack() is None
    counts = np.array([windows.update(np.stack([p, p]))[0] for p in y])
    expected = np.zeros(T)
    for body, length in windows.bodies:
        rho = robustness_signal(body, {"y0": y}, "strong", regions)
        expected[length:] += rho[:T - length] < 0
    np.testing.assert_array_equal(counts, expected)
    assert counts.sum() > 0  # the walk does violate the spec
    # no violated window at all <=> the run weakly satisfies phi_p so far
    assert (counts.sum() == 0) == satisfies(s.phi_p, {"y0": y}, 0, "weak", regions)
