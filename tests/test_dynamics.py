"""Models and theorems: ZOH against scipy and analytic answers, dwell times of the paper,
Theorem 1 in simulation, the inner loops."""

import copy
import math

import numpy as np
import pytest
from scipy import stats
from scipy.signal import cont2discrete

from intermittent_env.disturbance import DisturbanceStream, _block_size
from intermittent_env.dwell import (
    e1_bound,
    max_dwell_samples,
    max_dwell_time,
    min_dwell_samples,
    min_dwell_samples_batch,
    min_dwell_samples_compiled,
    vt_upper_bound,
)
from intermittent_env.dynamics import (
    Autopilot,
    Interceptor,
    LinearSystem,
    closed_loop_propagator,
    planar_follower,
    quadrotor_hover,
    zoh,
)
from intermittent_env.scenarios import paper_scenario, random_scenario
from intermittent_env.simulation import Simulation


@pytest.mark.parametrize("system", [quadrotor_hover(), planar_follower()])
def test_zoh_matches_scipy(system):
    Ad, Bd, *_ = cont2discrete((system.A, system.B, system.C, np.zeros((3, system.n_inputs))),
                               0.5, method="zoh")
    d = system.discretize(0.5)
    np.testing.assert_allclose(d.Ad, Ad, atol=1e-12)
    np.testing.assert_allclose(d.Bd, Bd, atol=1e-12)


def test_zoh_analytic_cases():
    # follower A = B = diag(1, 1, 0): Ad = diag(e^T, e^T, 1), Bd = diag(e^T - 1, e^T - 1, 0)
    T = 0.5
    d = planar_follower().discretize(T)
    np.testing.assert_allclose(d.Ad, np.diag([math.exp(T), math.exp(T), 1.0]), atol=1e-14)
    np.testing.assert_allclose(d.Bd, np.diag([math.expm1(T), math.expm1(T), 0.0]), atol=1e-14)
    # quadrotor, pitch rate u3 held: p1 = g u3 T^3 / 6, v1 = g u3 T^2 / 2, pitch = u3 T
    q = quadrotor_hover(9.81).discretize(T)
    g = 9.81
    np.testing.assert_allclose(q.Bd[[0, 3, 6], 2], [g * T**3 / 6, g * T**2 / 2, T], atol=1e-14)
    np.testing.assert_allclose(q.Bd[[1, 4, 5], 1], [-g * T**3 / 6, -g * T**2 / 2, T], atol=1e-14)
    assert q.Bd[2, 0] == pytest.approx(T)
    with pytest.raises(ValueError):
        zoh(np.eye(2), np.eye(2), 0.0)


def test_linear_system_validates_shapes():
    with pytest.raises(ValueError, match="square"):
        LinearSystem(np.zeros((2, 3)), np.zeros((2, 1)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="rows"):
        LinearSystem(np.zeros((2, 2)), np.zeros((3, 1)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="finite"):
        LinearSystem(np.full((2, 2), np.nan), np.zeros((2, 1)), np.zeros((1, 2)))


def test_paper_dwell_numbers():
    s = paper_scenario(1)
    assert s.max_dwell == (6, 7, 7)
    assert s.initial_min_dwell == (1, 1, 1)
    assert max_dwell_time(1.0, 1.0, 0.04) == pytest.approx(math.log(26.0))
    assert max_dwell_samples(1.0, 1.0, 0.04, 0.5) == 6
    # T_min in [(m-1) Ts, m Ts)
    t_min = math.log(28.284 / 27.284) / 0.1
    assert min_dwell_samples(28.284, 1.0, 0.1, 0.5) == math.floor(t_min / 0.5) + 1 == 1
    assert min_dwell_samples(1.5, 1.0, 0.1, 0.5) == 22  # ln 3 / 0.1 = 10.99 s
    assert min_dwell_samples(0.9, 1.0, 0.1, 0.5) == 0  # |e2| <= V_T: released
    assert vt_upper_bound(5.0, 5.0, 4.0, np.eye(3)) == 1.0  # Theorem 4


def _serviced_every(gap: int, follower: int) -> float:
    """Worst-case disturbance, the estimate of one follower reset every ``gap`` samples;
    returns the largest ||e1|| seen at any sub-step."""
    sim = Simulation(paper_scenario(1), disturbance="worst-case")
    sim.reset([0])
    worst = 0.0
    for j in range(1, 4 * gap + 1):
        # sub-step resolution: integrate the sample in pieces through the engine itself
        sim.step(np.zeros((1, 4)))
        worst = max(worst, float(sim.e1[0, follower]))
        if j % gap == 0:
            sim.xhat[0, follower] = sim.x[0, follower]  # a service
    return worst


@pytest.mark.parametrize("follower", [0, 1, 2])
def test_theorem_1_in_simulation(follower):
    """Service every n_i samples keeps ||e1|| <= V_T under worst-case disturbance; every
    n_i + 1 samples breaks it (the theorem's bound is tight for A = I in the plane)."""
    s = paper_scenario(1)
    n = s.max_dwell[follower]
    dbar = s.followers[follower].dbar
    within = _serviced_every(n, follower)
    beyond = _serviced_every(n + 1, follower)
    assert within <= s.V_T
    assert beyond > s.V_T
    # and the worst case reaches the proof's bound dbar/lam (e^{lam t} - 1)
    assert beyond == pytest.approx(e1_bound(1.0, dbar, (n + 1) * s.Ts), rel=1e-9)


def test_uniform_disturbance_respects_bound_and_e2_decays_as_in_theorem_2():
    s = paper_scenario(1)
    sim = Simulation(s, n_envs=4, disturbance="uniform")
    sim.reset([1, 2, 3, 4])
    e2, xhat = sim.e2.copy(), sim.follower_est.copy()
    for j in range(1, 7):
        sim.step(np.zeros((4, 4)))
        assert np.all(sim.e1 <= np.array([e1_bound(1.0, f.dbar, j * s.Ts) for f in s.followers]))
        # law (6) in continuous time: ||e2|| = ||e2(t_s)|| e^{-k (t - t_s)} between resets
        np.testing.assert_allclose(sim.e2 / e2, np.exp(-sim.k * s.Ts), rtol=1e-10)
        np.testing.assert_allclose(sim.follower_est, sim.predict_estimates(xhat), atol=1e-10)
        e2, xhat = sim.e2.copy(), sim.follower_est.copy()


def test_batched_and_compiled_min_dwell_are_the_scalar_one_even_at_integer_boundaries():
    """Random ``||e2||`` and gains, and ``||e2||`` a few ulps around each value where
    ``T_min / Ts`` is an integer (where numpy's log and math.log could floor apart)."""
    rng = np.random.default_rng(0)
    v_t, ts = 0.35, 0.5
    k = rng.uniform(0.05, 2.0, 4000)
    e2 = np.concatenate([rng.uniform(0.0, 1.0, 2000), rng.uniform(0.3, 60.0, 2000)])
    m = rng.integers(1, 40, 300)
    r = np.exp(m * k[:300] * ts)  # e2 / (e2 - V_T) = e^{m k Ts} at the boundary
    edge = v_t * r / (r - 1.0)
    ulps = np.arange(-4, 5)
    around = edge[:, None] + ulps * np.spacing(edge)[:, None]
    e2 = np.concatenate([e2, around.ravel(), [v_t, np.nextafter(v_t, 1.0)]])
    k = np.concatenate([k, np.repeat(k[:300], len(ulps)), k[:2]])
    expected = [min_dwell_samples(d, v_t, ki, ts)
                for d, ki in zip(e2.tolist(), k.tolist(), strict=True)]
    got = min_dwell_samples_batch(e2, v_t, k, ts)
    assert got.dtype == np.int64 and got.tolist() == expected
    assert len(set(expected)) > 30
    # and the servicing kernel's compiled copy
    compiled = [min_dwell_samples_compiled(d, v_t, ki, ts)
                for d, ki in zip(e2.tolist(), k.tolist(), strict=True)]
    assert compiled == expected


def test_forecast_is_the_one_sample_prediction_repeated():
    sim = Simulation(random_scenario(4), n_envs=5, width=6)
    sim.reset([0, 1, 2, 3, 4])
    rows = np.array([3, 0, 3])
    xhat, expected = sim.follower_est[rows], []
    for _ in range(4):
        xhat = sim.predict_estimates(xhat, rows)
        expected.append(xhat)
    np.testing.assert_array_equal(sim.forecast_estimates(rows, 4), np.stack(expected))


def test_target_points_follow_the_forecast_stations_and_the_leader():
    """Every target choice of a batch of random scenarios: a follower's forecast estimate
    (bit for bit) at the service altitude, a station's centre, or, for an empty slot, the
    leader's position."""
    from intermittent_env.envs.actions import LeaderActions
    from intermittent_env.envs.observations import region_order

    scenarios = [random_scenario(seed) for seed in range(6)]
    sim = Simulation(scenarios[0], n_envs=6, width=6)
    sim.reset(list(range(6)), scenarios=scenarios)
    actions = LeaderActions(scenarios[0], "target")
    actions.configure(6, np.arange(6), scenarios)
    forecast = sim.forecast_estimates(np.arange(6), 3)
    kinds = set()
    for c in range(12):
        points = actions.target_points(sim, np.full(6, c), horizon=3)
        for e, s in enumerate(scenarios):
            stations = [name for name in region_order(s) if name in s.stations]
            kinds.add(0 if c < s.n_followers else 1 if 6 <= c < 6 + len(stations) else 2)
            if c < s.n_followers:
                np.testing.assert_array_equal(points[:, e, :2], forecast[:, e, c, :2])
                assert np.all(points[:, e, 2] == s.service_altitude)
            elif 6 <= c < 6 + len(stations):
                box = s.regions[stations[c - 6]]
                np.testing.assert_allclose(points[:, e], np.tile(box.center, (3, 1)))
            else:
                np.testing.assert_array_equal(points[:, e], np.tile(sim.leader_pos[e], (3, 1)))
    assert kinds == {0, 1, 2}


@pytest.mark.parametrize("preset", [1, 2])
def test_closed_form_law_is_the_matrix_exponential(preset):
    """The engine's closed form of law (6) over a sample equals e^{M Ts} of the full
    follower-observer system (dynamics.closed_loop_propagator), from random states."""
    s = paper_scenario(preset)
    sim = Simulation(s, n_envs=3, disturbance="zero")
    sim.reset([0, 1, 2])
    rng = np.random.default_rng(3)
    sim.x = rng.uniform(-30, 30, sim.x.shape)
    sim.xhat = sim.x + rng.uniform(-2, 2, sim.x.shape)
    w = np.concatenate([sim.x, sim.xhat, np.ones(sim.x.shape[:-1] + (1,))], axis=-1)
    law = closed_loop_propagator(np.array(s.follower_A), np.array(s.follower_B), sim.k[0],
                                 sim.x_goal, s.Ts)
    expected = np.einsum("qab,eqb->eqa", law, w)
    sim._step_law()
    np.testing.assert_allclose(sim.x, expected[..., :3], atol=1e-12)
    np.testing.assert_allclose(sim.xhat, expected[..., 3:6], atol=1e-12)


def test_disturbance_samples_lie_in_the_ball_and_plane():
    sim = Simulation(paper_scenario(1), n_envs=2)
    sim.reset([5, 6])
    u = sim._stream.draw()
    assert u.shape == (2, 3, 10, 2)
    assert np.all(np.linalg.norm(u, axis=-1) <= 1.0)
    x = np.zeros_like(sim.x)
    sim._add_uniform(x)
    assert np.all(x[..., 2] == 0) and np.all(x[..., :2] != 0)  # the paper's d_i = [d1, d2, 0]


def _pairwise_dot(u, h):
    """The documented order of the disturbance sums, in plain Python floats."""
    t, i = 0.0, 0
    while i + 4 <= len(u):
        t += u[i] * h[i] + u[i + 1] * h[i + 1]
        t += u[i + 2] * h[i + 2] + u[i + 3] * h[i + 3]
        i += 4
    for k in range(i, len(u)):
        t += u[k] * h[k]
    return 0.0 + t


@pytest.mark.parametrize("n", [1, 3, 4, 7, 20, 30])
def test_disturbance_kernel_sums_in_its_documented_order(n):
    """``x += dbar (u H)`` per env and follower: the sums in the kernel's order exactly,
    and numpy's ``u @ H`` to rounding (bit for bit where numpy's BLAS sums in that order,
    as OpenBLAS's dgemv does on this project's machines: the trajectory hashes)."""
    from intermittent_env.simulation import _add_disturbance
    rng = np.random.default_rng(n)
    E, Q = 3, 4
    H = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-3, 4, size=(n, 1))
    table = rng.uniform(-1, 1, size=(7, Q * n))
    rows = rng.integers(0, 7, size=E)
    dbar = rng.uniform(0, 2, size=(E, Q))
    x0 = rng.normal(size=(E, Q, 3))
    x = x0.copy()
    _add_disturbance(x, table, rows, H, dbar)
    u = table[rows].reshape(E, Q, n)
    expected = np.array([[[x0[e, q, j] + _pairwise_dot(u[e, q], H[:, j]) * dbar[e, q]
                           for j in range(3)] for q in range(Q)] for e in range(E)])
    assert np.array_equal(x, expected)
    np.testing.assert_allclose(x, x0 + (u[..., None, :] @ H)[..., 0, :] * dbar[..., None],
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("kd", [1, 2, 3])
def test_disturbance_is_uniform_in_the_ball(kd):
    """Radius CDF r^kd and no preferred direction (rejection from the cube)."""
    stream = DisturbanceStream(1, (50, 40), kd)
    stream.seed([0], [7])
    u = np.concatenate([stream.draw().reshape(-1, kd) for _ in range(5)])
    r = np.linalg.norm(u, axis=-1)
    assert stats.kstest(r**kd, "uniform").pvalue > 1e-3
    assert np.all(np.abs(u.mean(axis=0)) < 0.02)
    # and the direction is uniform on the sphere: each coordinate of u/r has mean 0,
    # variance 1/kd
    np.testing.assert_allclose(((u / r[:, None]) ** 2).mean(axis=0), 1.0 / kd, atol=0.02)


def _rejection_reference(seed: int, kd: int, points: int) -> np.ndarray:
    """The first ``points`` points of a seed's stream, drawn the slow way: kd uniforms on
    [-1, 1) at a time, kept when inside the unit ball."""
    rng, out = np.random.default_rng(seed), []
    while len(out) < points:
        u = 2.0 * rng.random(kd) - 1.0
        if u @ u <= 1.0:
            out.append(u)
    return np.array(out)


def test_disturbance_stream_is_independent_of_batch_and_block():
    """Env e's disturbance is its seed's sequence of accepted points, taken sample by sample:
    alone or in a batch (another block size), across re-seeds and changes of its follower
    count without a re-seed (the stream goes on)."""
    S, kd = 10, 2
    alone = DisturbanceStream(1, (6, S), kd)
    batch = DisturbanceStream(3000, (6, S), kd, prefetch=False)
    # blocks tile 25 draws, and each env's next block is filled in the background
    tiled = DisturbanceStream(3000, (6, S), kd, horizon=24)
    assert tiled.prefetch and not batch.prefetch
    assert len({alone.block, batch.block, tiled.block}) == 3
    alone.seed([0], [11], [3])
    for stream in (batch, tiled):
        stream.seed(range(3000), [11] * 3000, [3] * 3000)
    reference, used = _rejection_reference(11, kd, 20_000), 0
    counts = {5: 6, 40: 1, 41: 4}  # at these steps the follower count changes
    for k in range(2 * batch.block + alone.block + 3):
        if k in counts:
            alone.seed([0], [None], [counts[k]])
            batch.seed([2345], [None], [counts[k]])
            tiled.seed([2345], [None], [counts[k]])
        q = int(alone.counts[0])
        a, b, c = alone.draw(), batch.draw(), tiled.draw()
        assert np.array_equal(a[0, :q], b[2345, :q])
        assert np.array_equal(a[0, :q], c[2345, :q])
        expected = reference[used:used + q * S].reshape(q, S, kd)
        used += q * S
        np.testing.assert_array_equal(a[0, :q], expected)


def test_disturbance_prefetch_gives_the_same_streams():
    """Blocks filled ahead in the background give each env the stream it gets without:
    through re-seeds and follower-count changes at random steps (some while a fill is under
    way), and across a deep copy mid-stream."""
    E, shape, kd = 80, (4, 5), 2
    rng = np.random.default_rng(0)
    plain = DisturbanceStream(E, shape, kd, horizon=30, prefetch=False)
    ahead = DisturbanceStream(E, shape, kd, horizon=30, prefetch=True)
    for stream in (plain, ahead):
        stream.seed(range(E), range(E), [4] * E)
    for k in range(120):
        if k == 60:
            ahead = copy.deepcopy(ahead)
        envs = np.flatnonzero(rng.random(E) < 0.05).tolist()
        seeds = [int(s) if s < 500 else None for s in rng.integers(0, 1000, len(envs))]
        counts = rng.integers(1, 5, len(envs)).tolist()
        for stream in (plain, ahead):
            stream.seed(envs, seeds, counts)
        a, b = plain.draw(), ahead.draw()
        for e in range(E):
            q = int(plain.counts[e])
            assert np.array_equal(a[e, :q], b[e, :q]), (k, e)


def _streamed_sum(seed: int) -> float:
    stream = DisturbanceStream(64, (3, 5), 2, horizon=20, prefetch=True)
    stream.seed(range(64), range(seed, seed + 64))
    return float(sum(stream.draw().sum() for _ in range(60)))


def test_disturbance_prefetch_works_in_a_forked_child():
    """A child forked after the parent's background fill thread started gets its own
    (the parent's is not copied by fork), so its streams neither hang nor differ."""
    import multiprocessing

    expected = _streamed_sum(3)  # starts the parent's fill thread
    with multiprocessing.get_context("fork").Pool(1) as pool:
        got = pool.apply_async(_streamed_sum, (3,)).get(timeout=60)
    assert got == expected


@pytest.mark.parametrize("n_envs", [1, 1024, 3000, 10**6])
def test_disturbance_blocks_tile_an_episode(n_envs):
    """With the episode's length known, its 201 draws (200 samples and the autoreset
    step's) fill as few blocks as the size cap allows, with fewer unused draws than
    blocks."""
    values = n_envs * 3 * 10 * 2  # a sample's coordinates: 3 followers, 10 sub-steps, kd 2
    capped, block = _block_size(values, None), _block_size(values, 200)
    blocks = -(-201 // block)
    assert block <= capped and blocks == -(-201 // capped)
    assert blocks * block - 201 < blocks  # fewer unused draws than blocks


def test_disturbance_stream_rejects_a_subspace_beyond_the_state():
    with pytest.raises(ValueError, match="dimension 1 to 3"):
        DisturbanceStream(1, (3, 10), 4)


def test_autopilot_reaches_targets_without_overshoot():
    s = paper_scenario(1)
    sim = Simulation(s, disturbance="zero")
    sim.reset([0])
    pilot = Autopilot(s.gravity, s.Ts, np.array(s.input_bound), s.max_speed)
    target = np.array([[20.0, 30.0, 2.0]])
    start = sim.leader_pos.copy()
    dists = []
    for _ in range(8):
        sim.step(pilot.goto_inputs(sim.x0, target))
        dists.append(float(np.linalg.norm(sim.leader_pos - target)))
    assert dists[-1] < 1e-6
    assert all(b <= a + 1e-9 for a, b in zip(dists, dists[1:], strict=False))
    # projection on the flight line never passes the target
    line = (target - start)[0] / np.linalg.norm(target - start)
    assert np.dot(sim.leader_pos[0] - target[0], line) <= 1e-6
    v_ref = np.array([[10.0, -5.0, 1.0]])
    for _ in range(3):
        sim.step(pilot.velocity_inputs(sim.x0, v_ref))
    np.testing.assert_allclose(sim.x0[0, 3:5], v_ref[0, :2], atol=1e-9)


def test_velocity_reference_inverts_the_velocity_loop():
    s = paper_scenario(1)
    pilot = Autopilot(s.gravity, s.Ts, np.array(s.input_bound), s.max_speed)
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(50, 8)) * [10, 10, 3, 20, 20, 0.5, 0.5, 0]
    u = rng.uniform(-60, 60, (50, 4))
    u[:, 3] = 0.0  # the loop drives yaw (0 here) itself
    np.testing.assert_allclose(pilot.velocity_inputs(x0, pilot.velocity_reference(x0, u)), u,
                               atol=1e-9)


def _interceptor(s):
    return Interceptor(s.gravity, s.Ts, np.array(s.input_bound), s.max_speed)


def _paper_pilot():
    """Paper-1, its interceptor and the corners of its region D."""
    s = paper_scenario(1)
    D = s.regions["D"]
    return s, _interceptor(s), np.array(D.lo), np.array(D.hi)


def _fly(s, x0, inputs):
    """Leader states after each input, by the scenario's own discrete model."""
    sim = Simulation(s, disturbance="zero")
    sim.reset([0])
    sim.set_state(0, x0, sim.x[0], sim.xhat[0])
    out = []
    for u in inputs:
        sim.step(u[None])
        out.append(sim.x0[0].copy())
    return np.array(out)


def _still(point, n):
    return np.tile(np.array(point, float), (n, 1, 1))


def test_interceptor_is_at_the_target_at_the_arrival_sample():
    s = paper_scenario(1)
    pilot = _interceptor(s)
    H = pilot.horizon
    x0 = np.array(s.leader_start, float)
    for a, b in (([-20.0, -20.0, 2.0], [20.0, 30.0, 2.0]), ([-3.0, -28.0, 2.0], [25, 0, 2.5]),
                 ([25.0, 0.0, 2.5], [18.0, -17.0, 2.0])):
        inputs, h1, h2, ok = pilot.plan(x0[None], _still(a, H), _still(b, 2 * H))
        assert ok[0]
        states = _fly(s, x0, inputs[0, :h1[0] + h2[0]])
        np.testing.assert_allclose(states[h1[0] - 1, :3], a, atol=1e-9)
        np.testing.assert_allclose(states[-1, :3], b, atol=1e-9)
    near = x0[:3] + [3.0, 0.0, 0.0]
    assert pilot.plan(x0[None], _still(near, H), _still(near + [10, 0, 0], 2 * H))[1][0] == 1
    far = [25.0, 0.0, 2.5]  # 40 m: not in one sample
    assert pilot.plan(x0[None], _still(far, H), _still([0, 0, 2], 2 * H))[1][0] > 1


def test_interceptor_heads_for_the_next_target():
    """Through the same point, the velocity on arrival leans towards ``b``: east of ``a``
    it passes faster eastwards than with ``b`` west of it, likewise north and south."""
    s = paper_scenario(1)
    pilot = _interceptor(s)
    H = pilot.horizon
    x0 = np.array(s.leader_start, float)
    a = np.array([-5.0, -10.0, 2.0])

    def velocity(b):
        inputs, h1, _, ok = pilot.plan(x0[None], _still(a, H), _still(b, 2 * H))
        assert ok[0]
        return _fly(s, x0, inputs[0, :h1[0]])[-1, 3:5]

    assert velocity([20.0, -10.0, 2.0])[0] > velocity([-25.0, -10.0, 2.0])[0] + 10.0
    assert velocity([-5.0, 15.0, 2.0])[1] > velocity([-5.0, -28.0, 2.0])[1] + 10.0


def test_interceptor_certificates_keep_D_and_end_at_rest():
    """Random moving states and target pairs in D: every feasible certificate (through a,
    through b, the stop), flown on the real model, is exact at a and b, within the rate
    bound and the speed limit at b, inside D at every sample, and at rest at the end."""
    s, pilot, lo, hi = _paper_pilot()
    H = pilot.horizon
    rng = np.random.default_rng(3)
    E = 400
    x0 = np.zeros((E, 8))
    x0[:, :3] = rng.uniform(lo + [0, 0, 1], hi - [0, 0, 10], (E, 3))
    x0[:, 3:5] = rng.uniform(-30, 30, (E, 2))
    x0[:, 5:7] = rng.uniform(-1, 1, (E, 2))
    a = np.tile(rng.uniform(lo + [0, 0, 1], [hi[0], hi[1], 3.0], (E, 3)), (H, 1, 1))
    b = np.tile(rng.uniform(lo + [0, 0, 1], [hi[0], hi[1], 3.0], (E, 3)), (2 * H, 1, 1))
    inputs, h1, h2, ok = pilot.plan(x0, a, b, (lo, hi))
    assert 0.2 < ok.mean() < 1.0  # both cases occur
    for e in np.flatnonzero(ok)[:60]:
        n = h1[e] + h2[e] + pilot.STOP_SAMPLES
        assert np.all(np.abs(inputs[e, :n]) <= np.array(s.input_bound) + 1e-9)
        states = _fly(s, x0[e], inputs[e, :n])
        np.testing.assert_allclose(states[h1[e] - 1, :3], a[0, e], atol=1e-8)
        np.testing.assert_allclose(states[h1[e] + h2[e] - 1, :3], b[0, e], atol=1e-8)
        assert np.hypot(*states[h1[e] + h2[e] - 1, 3:5]) <= s.max_speed + 1e-9
        assert np.all(states[:, :3] >= lo - 1e-9) and np.all(states[:, :3] <= hi + 1e-9)
        np.testing.assert_allclose(states[-1, 3:7], 0.0, atol=1e-8)  # at rest, level
    bad = np.flatnonzero(~ok)  # no plan: one sample of a stop, within bound
    assert np.all(h1[bad] == 1) and np.all(h2[bad] == 0)
    assert np.all(np.abs(inputs[bad, 0]) <= np.array(s.input_bound))


def _plan_leg_by_leg(pilot, x0, first, then, keep_in=None):
    """The planner's rule written leg by leg, as the docstring states it: the first
    ``(h1, h2)`` (shortest ``h1``, then ``h2``) within the rate bound, the speed limit at
    ``b`` and ``keep_in``."""
    E = x0.shape[0]
    inputs = np.zeros((E, 2 * pilot.horizon + pilot.STOP_SAMPLES, 4))
    inputs[:, 0] = pilot.stop(x0)
    h1s, h2s, found = np.ones(E, dtype=int), np.zeros(E, dtype=int), np.zeros(E, bool)
    tilts = np.stack([x0[:, 6], -x0[:, 5]], axis=1)
    for e in range(E):
        inside = keep_in is not None and np.all((x0[e, :3] >= keep_in[0])
                                                & (x0[e, :3] <= keep_in[1]))
        for (h1, h2), (rate_map, position_map, speed_map) in pilot.legs.items():
            a, b = first[h1 - 1, e], then[h1 + h2 - 1, e]
            z = np.stack([x0[e, 0:2] - a[:2], x0[e, 3:5], tilts[e], b[:2] - a[:2]], axis=1)
            rates = z @ rate_map.T  # (2, h + 3)
            v = z @ speed_map
            ok = np.all(np.abs(rates) <= pilot._rate_bound) and np.hypot(*v) <= pilot.max_speed
            if inside:
                p = z @ position_map.T + a[:2, None]
                ok = ok and np.all((p >= keep_in[0][:2, None]) & (p <= keep_in[1][:2, None]))
                ok = ok and keep_in[0][2] <= a[2] <= keep_in[1][2]
            if ok:
                n = h1 + h2 + pilot.STOP_SAMPLES
                inputs[e, :n] = pilot._inputs(x0[e:e + 1], rates[None], a[None, 2])[0]
                inputs[e, h1, 0] = (b[2] - a[2]) / pilot.dt
                h1s[e], h2s[e], found[e] = h1, h2, True
                break
    return inputs, h1s, h2s, found


@pytest.mark.parametrize("keep", [True, False])
def test_interceptor_takes_the_first_leg_that_meets_every_limit(keep):
    """The planner (each leg for the envs still without a plan, in one batched call)
    against its rule applied env by env, on random moving states and moving targets, some
    of them outside D."""
    s, pilot, lo, hi = _paper_pilot()
    H = pilot.horizon
    rng = np.random.default_rng(8)
    E = 300
    x0 = np.zeros((E, 8))
    x0[:, :3] = rng.uniform(lo - 5, hi + 5, (E, 3))
    x0[:, 3:5] = rng.uniform(-40, 40, (E, 2))
    x0[:, 5:8] = rng.uniform(-1, 1, (E, 3))
    spread = np.array([60.0, 60.0, 0.0])  # some targets out of reach in 4 samples
    a = rng.uniform(lo - spread, [hi[0], hi[1], 4.0] + spread, (E, 3)) + rng.normal(0, 3, (H, E, 3))
    b = rng.uniform(lo - spread, [hi[0], hi[1], 4.0] + spread, (E, 3)) + rng.normal(
        0, 3, (2 * H, E, 3))
    keep_in = (lo, hi) if keep else None
    inputs, h1, h2, ok = pilot.plan(x0, a, b, keep_in)
    ref_inputs, ref_h1, ref_h2, ref_ok = _plan_leg_by_leg(pilot, x0, a, b, keep_in)
    assert 0.1 < ok.mean() < (0.95 if keep else 1.01)  # with D: found and not found
    assert len(set(zip(h1[ok], h2[ok], strict=True))) > 6  # many legs chosen
    np.testing.assert_array_equal(ok, ref_ok)
    np.testing.assert_array_equal(h1, ref_h1)
    np.testing.assert_array_equal(h2, ref_h2)
    np.testing.assert_allclose(inputs, ref_inputs, rtol=1e-12, atol=1e-9)


def test_leader_step_sums_in_its_documented_order():
    """The leader's ``Ad x0 + Bd clip(u)`` of every env: the kernel's sums in their stated
    order exactly (8 terms: even and odd lanes, each from its last term onto a zero; 4
    terms: :func:`utils.numpy_order.dot4`'s), and numpy's einsums to rounding."""
    from intermittent_env.simulation import _leader_step
    rng = np.random.default_rng(4)
    Ad, Bd = rng.normal(size=(8, 8)), rng.normal(size=(8, 4))
    x0 = rng.normal(size=(6, 8)) * 10.0 ** rng.integers(-3, 4, size=(6, 8))
    u, bound = rng.normal(size=(6, 4)) * 3, np.array([1.0, 2.0, 0.5, 4.0])
    clipped = np.empty((6, 4))
    got = _leader_step(x0, Ad, Bd, u, np.tile(bound, (6, 1)), clipped)  # each leader's bound
    z = np.minimum(np.maximum(u, -bound), bound)
    assert clipped.tobytes() == z.tobytes() and (z != u).any()
    for e in range(6):
        for i in range(8):
            t = [Ad[i, j] * x0[e, j] for j in range(8)]
            even = t[0] + (t[2] + (t[4] + (t[6] + 0.0)))
            odd = t[1] + (t[3] + (t[5] + (t[7] + 0.0)))
            b = [Bd[i, j] * z[e, j] for j in range(4)]
            assert got[e, i] == (0.0 + (even + odd)) + (0.0 + ((b[0] + b[2]) + (b[1] + b[3])))
    np.testing.assert_allclose(got, x0 @ Ad.T + z @ Bd.T, rtol=1e-12, atol=1e-12)


def test_plan_without_a_pair_is_one_sample_of_the_deadbeat_stop():
    """Targets out of reach: no leg pair passes, and the compiled search's fallback is
    :meth:`Interceptor.stop`'s input bit for bit (its 3-term einsum and clip), ``(1, 0)``,
    nothing after; reachable targets in the same batch still get their plans."""
    s = paper_scenario(1)
    pilot = _interceptor(s)
    rng = np.random.default_rng(8)
    E, H = 40, pilot.horizon
    x0 = np.zeros((E, 8))
    x0[:, :3] = rng.uniform(-20, 20, (E, 3)) + [0, 0, 25]
    x0[:, 3:] = rng.normal(0, 3, (E, 5))
    far = x0[:, :3] + rng.choice([-1, 1], (E, 3)) * [5000.0, 5000.0, 0.0]
    near = x0[:, :3] + [1.0, 0.5, 0.0]
    reach = np.arange(E) % 4 == 0
    a = np.where(reach[:, None], near, far)
    inputs, h1, h2, found = pilot.plan(x0, _still_rows(a, H), _still_rows(a, 2 * H))
    assert found.tolist() == reach.tolist()
    lost = ~found
    assert inputs[lost, 0].tobytes() == pilot.stop(x0[lost]).tobytes()
    assert not inputs[lost, 1:].any()
    assert (h1[lost] == 1).all() and (h2[lost] == 0).all() and (h1[found] > 0).all()


def _still_rows(points, n):
    """Each env's point, still over ``n`` samples, ``(n, E, 3)``."""
    return np.repeat(points[None], n, axis=0)
