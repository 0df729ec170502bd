"""Linear models of the paper (Section II-A, V): systems, zero-order-hold discretisation,
the quadrotor leader, the followers, their observers and control law.

Units: metres, seconds, radians; inputs in the model's own units (the leader's are a
vertical velocity in m/s and body rates in rad/s).

Time: the leader applies its input at the samples ``t[j] = j Ts`` and holds it (zero-order
hold). Followers on the paper's law (6) run it in continuous time, as the paper's model
(and the proof of Theorem 2, ``||e2(t)|| = ||e2(t_s)|| e^{-k (t - t_s)}``) has it; followers
driven by external inputs (the PettingZoo env's agents) hold them over the sample. The
estimate error ``e1 = xhat - x`` does not depend on the input (``e1' = A e1 - d``, eq. (8)),
so Theorem 1 holds exactly either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.linalg import expm

from .utils.numpy_order import clip, dot4, sum3

__all__ = [
    "LinearSystem", "DiscreteSystem", "zoh", "quadrotor_hover", "planar_follower",
    "follower_law", "closed_loop_propagator", "deadbeat_gain", "Autopilot", "Interceptor",
]


@dataclass(frozen=True, eq=False)
class LinearSystem:
    """Continuous-time ``x' = A x + B u``, ``y = C x``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    def __post_init__(self) -> None:
        A, B, C = (np.atleast_2d(np.asarray(M, float)) for M in (self.A, self.B, self.C))
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"A must be square, got shape {A.shape}")
        if B.shape[0] != n:
            raise ValueError(f"B must have {n} rows (as A), got shape {B.shape}")
        if C.shape[1] != n:
            raise ValueError(f"C must have {n} columns (as A), got shape {C.shape}")
        for name, M in (("A", A), ("B", B), ("C", C)):
            if not np.all(np.isfinite(M)):
                raise ValueError(f"{name} must be finite")
            M.setflags(write=False)
            object.__setattr__(self, name, M)

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    def discretize(self, dt: float) -> DiscreteSystem:
        """Zero-order-hold discretisation with sample time ``dt`` (s)."""
        Ad, Bd = zoh(self.A, self.B, dt)
        return DiscreteSystem(Ad, Bd, self.C, dt)


@dataclass(frozen=True, eq=False)
class DiscreteSystem:
    """``x[j+1] = Ad x[j] + Bd u[j]``, ``y = C x``, sample time ``dt`` (s)."""

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    dt: float


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH: ``Ad = e^{A dt}``, ``Bd = int_0^dt e^{A s} ds B`` (one matrix exponential of
    the block matrix ``[[A, B], [0, 0]]``)."""
    if not dt > 0:
        raise ValueError(f"sample time must be positive, got {dt}")
    A, B = np.asarray(A, float), np.asarray(B, float)
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    E = expm(block * dt)
    return E[:n, :n], E[:n, n:]


def quadrotor_hover(gravity: float = 9.81) -> LinearSystem:
    """The leader: a quadrotor linearised at hover (Section V).

    States ``[p1, p2, p3, v1, v2, roll, pitch, yaw]``, inputs ``[vertical velocity, roll rate,
    pitch rate, yaw rate]``: ``p1' = v1, p2' = v2, p3' = u1, v1' = g pitch, v2' = -g roll,
    roll' = u2, pitch' = u3, yaw' = u4``; output the position ``[p1, p2, p3]``.
    """
    A = np.zeros((8, 8))
    A[0, 3] = A[1, 4] = 1.0
    A[3, 6] = gravity
    A[4, 5] = -gravity
    B = np.zeros((8, 4))
    B[2, 0] = B[5, 1] = B[6, 2] = B[7, 3] = 1.0
    C = np.eye(3, 8)
    return LinearSystem(A, B, C)


def planar_follower() -> LinearSystem:
    """The paper's follower (eq. 27): ``A = B = diag(1, 1, 0)``, ``C = I``; the third
    coordinate (height) is constant."""
    A = np.diag([1.0, 1.0, 0.0])
    return LinearSystem(A, A.copy(), np.eye(3))


def follower_law(
    A: np.ndarray, B: np.ndarray, k: np.ndarray, xhat: np.ndarray, x_goal: np.ndarray,
    B_pinv: np.ndarray | None = None,
) -> np.ndarray:
    """Follower control law (6): ``u = -B^+ A xhat + k B^+ (x_g - xhat)``.

    ``xhat`` has shape ``(..., Q, m)``, ``k`` shape ``(Q,)`` or ``(..., Q)``; returns
    ``(..., Q, n_u)``.
    ``B_pinv`` may pass a precomputed pseudo-inverse of ``B``.
    """
    if B_pinv is None:
        B_pinv = np.linalg.pinv(B)
    e2 = x_goal - xhat
    return -xhat @ (B_pinv @ A).T + (np.asarray(k)[..., None] * e2) @ B_pinv.T


def closed_loop_propagator(A: np.ndarray, B: np.ndarray, k: np.ndarray, x_goal: np.ndarray,
                           dt: float) -> np.ndarray:
    """Exact map over ``dt`` of a follower and its observer under the continuous law (6).

    With ``w = [x, xhat, 1]``: ``xhat' = A xhat + B u``, ``x' = A x + B u`` (plus ``d``) and
    ``u = -B^+ A xhat + k B^+ (x_g - xhat)`` make ``w' = M w``; returns ``e^{M dt}`` for
    every follower, shape ``(Q, 2m + 1, 2m + 1)``. The disturbance enters the ``x`` block
    only, through ``e^{A t}``, so it is added separately. ``e2 = x_g - xhat`` then decays as
    ``e^{-k t}`` on the actuated coordinates, exactly as in the proof of Theorem 2.
    """
    m = A.shape[0]
    P = B @ np.linalg.pinv(B)
    out = []
    for ki in np.atleast_1d(k):
        K = -P @ A - ki * P  # u's effect, B u = K xhat + ki P x_g
        M = np.zeros((2 * m + 1, 2 * m + 1))
        M[:m, :m], M[:m, m:2 * m], M[:m, -1] = A, K, ki * P @ x_goal
        M[m:2 * m, m:2 * m], M[m:2 * m, -1] = A + K, ki * P @ x_goal
        out.append(expm(M * dt))
    return np.array(out)


def deadbeat_gain(Ad: np.ndarray, Bd: np.ndarray) -> np.ndarray:
    """State feedback ``u = -K x`` placing every closed-loop pole of a single-input system at
    0 (Ackermann's formula): the state reaches 0 in ``n`` samples when unsaturated."""
    n = Ad.shape[0]
    ctrb = np.hstack([np.linalg.matrix_power(Ad, i) @ Bd for i in range(n)])
    last = np.zeros((1, n))
    last[0, -1] = 1.0
    return last @ np.linalg.solve(ctrb, np.linalg.matrix_power(Ad, n))


def _tilt_chain(gravity: float, dt: float) -> DiscreteSystem:
    """One horizontal axis of the hover model, ``p' = v, v' = g tilt, tilt' = rate``."""
    return LinearSystem(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, gravity], [0.0, 0.0, 0.0]]),
                        np.array([[0.0], [0.0], [1.0]]), np.eye(3)).discretize(dt)


class Autopilot:
    """Inner loops for the quadrotor leader: velocity set-points and fly-to targets.

    Each horizontal axis is the chain ``p' = v, v' = g tilt, tilt' = rate``. Velocity mode: a
    deadbeat loop on ``(v - v_ref, tilt)`` reaches the set-point in 2 samples when the inputs
    do not saturate. Fly-to mode: a deadbeat loop on ``(p - target, v, tilt)`` reaches the
    target at rest in 3 samples, without overshoot, from anywhere within ``100 / K_p``
    (about 120 m with the paper's bounds; farther targets saturate and take longer).
    Vertically ``u1 = (z_ref - z) / Ts`` or ``vz_ref`` (``p3' = u1``); yaw is driven to 0.
    All arrays carry a leading batch axis.
    """

    def __init__(self, gravity: float, dt: float, input_bound: np.ndarray, max_speed: float):
        g = gravity
        vel = LinearSystem(np.array([[0.0, g], [0.0, 0.0]]), np.array([[0.0], [1.0]]),
                           np.eye(2)).discretize(dt)
        pos = _tilt_chain(g, dt)
        self.velocity_gain = deadbeat_gain(vel.Ad, vel.Bd)[0]  # on (v - v_ref, tilt)
        self.position_gain = deadbeat_gain(pos.Ad, pos.Bd)[0]  # on (p - p_ref, v, tilt)
        self.dt, self.max_speed = dt, float(max_speed)
        self.input_bound = np.asarray(input_bound, float)

    @staticmethod
    def _tilts(x0: np.ndarray) -> np.ndarray:
        """Tilt per horizontal axis with ``v' = g tilt``: ``(pitch, -roll)``, ``(E, 2)``."""
        return np.stack([x0[:, 6], -x0[:, 5]], axis=1)

    def _inputs(self, x0: np.ndarray, tilt_rate: np.ndarray, vz: np.ndarray) -> np.ndarray:
        u = np.empty((x0.shape[0], 4))
        u[:, 2] = tilt_rate[:, 0]  # pitch rate
        u[:, 1] = -tilt_rate[:, 1]  # roll rate
        u[:, 0] = vz
        u[:, 3] = -x0[:, 7] / self.dt
        return np.clip(u, -self.input_bound, self.input_bound)

    def velocity_inputs(self, x0: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
        """Inputs ``(E, 4)`` tracking velocity set-points ``v_ref`` ``(E, 3)`` (m/s)."""
        k = self.velocity_gain
        rate = -(k[0] * (x0[:, 3:5] - v_ref[:, :2]) + k[1] * self._tilts(x0))
        return self._inputs(x0, rate, v_ref[:, 2])

    def velocity_reference(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The set-points ``(E, 3)`` (m/s) for which :meth:`velocity_inputs` applies the
        inputs ``u`` ``(E, 4)`` (the loop is linear in ``v_ref``, so it inverts exactly when
        nothing saturates; the yaw input is the loop's own)."""
        k = self.velocity_gain
        tilt_rate = np.stack([u[:, 2], -u[:, 1]], axis=1)
        v_ref = np.empty((x0.shape[0], 3))
        v_ref[:, :2] = x0[:, 3:5] + (tilt_rate + k[1] * self._tilts(x0)) / k[0]
        v_ref[:, 2] = u[:, 0]
        return v_ref

    def goto_inputs(self, x0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Inputs ``(E, 4)`` flying towards ``target`` positions ``(E, 3)`` (m)."""
        delta = target[:, :2] - x0[:, :2]
        k = self.position_gain
        rate = -(k[0] * -delta + k[1] * x0[:, 3:5] + k[2] * self._tilts(x0))
        return self._inputs(x0, rate, (target[:, 2] - x0[:, 2]) / self.dt)


@numba.njit(inline="always")
def _axis_state(x0: np.ndarray, a: np.ndarray, b: np.ndarray, axis: int
                ) -> tuple[float, float, float, float]:
    """One horizontal axis's ``z = (p - a, v, tilt, b - a)`` of leader state ``x0`` (8,),
    with ``v' = g tilt`` (the tilt is pitch on axis 0, minus roll on axis 1)."""
    tilt = x0[6] if axis == 0 else -x0[5]
    return (x0[axis] - a[axis], x0[3 + axis], tilt, b[axis] - a[axis])


@numba.njit(cache=True, nogil=True, inline="always")
def _stop_input(x0: np.ndarray, stop_gain: np.ndarray, dt: float, bound: np.ndarray,
                out: np.ndarray) -> None:
    """:meth:`Interceptor.stop` of one leader state ``x0`` (8,) into ``out`` (4,), its
    operations in order: per axis the rate ``-(g . (0, v, tilt))`` summed as numpy's einsum
    sums 3 terms here (two lanes: the third term onto the first, then the second), the
    altitude held, the yaw to 0, clipped."""
    for axis in range(2):
        tilt = x0[6] if axis == 0 else -x0[5]
        t0, t1, t2 = stop_gain[0] * 0.0, stop_gain[1] * x0[3 + axis], stop_gain[2] * tilt
        rate = -sum3(t0, t1, t2)
        out[2 - axis] = rate if axis == 0 else -rate
    out[0] = (x0[2] - x0[2]) / dt
    out[3] = -x0[7] / dt
    for j in range(4):
        out[j] = clip(out[j], bound[j])


@numba.njit(cache=True, nogil=True)
def first_plans(x0: np.ndarray, first: np.ndarray, then: np.ndarray, keep_lo: np.ndarray,
                keep_hi: np.ndarray, keep_in: bool, rate_maps: np.ndarray,
                position_maps: np.ndarray, speed_maps: np.ndarray, legs: np.ndarray,
                rate_bound: np.ndarray, max_speed: float, dt: float, stop_gain: np.ndarray,
                input_bound: np.ndarray, leg_range: np.ndarray, inputs: np.ndarray,
                chosen: np.ndarray, found: np.ndarray) -> None:
    """:meth:`Interceptor.plan`'s search, env by env (:func:`first_plan`; ``first``
    ``(H, E, 3)``, ``then`` ``(2H, E, 3)``, the region to keep to one row or one per env,
    the legs to try ``leg_range`` ``(E, 2)``), into the zeroed ``inputs`` ``(E, N, 4)``,
    ``chosen`` ``(E, 2)`` and ``found`` ``(E,)``."""
    for e in range(x0.shape[0]):
        row = e if keep_lo.shape[0] > 1 else 0
        found[e] = first_plan(x0[e], first[:, e], then[:, e], keep_lo[row], keep_hi[row],
                              keep_in, rate_maps, position_maps, speed_maps, legs,
                              rate_bound, max_speed, dt, stop_gain, input_bound,
                              leg_range[e, 0], leg_range[e, 1], inputs[e], chosen[e])


@numba.njit(cache=True, nogil=True)
def first_plan(x0: np.ndarray, first: np.ndarray, then: np.ndarray, keep_lo: np.ndarray,
               keep_hi: np.ndarray, keep_in: bool, rate_maps: np.ndarray,
               position_maps: np.ndarray, speed_maps: np.ndarray, legs: np.ndarray,
               rate_bound: np.ndarray, max_speed: float, dt: float, stop_gain: np.ndarray,
               input_bound: np.ndarray, leg_from: int, leg_to: int, inputs: np.ndarray,
               chosen: np.ndarray) -> bool:
    """:meth:`Interceptor.plan`'s search for one leader state ``x0`` (8,), ``a`` at
    ``first[h - 1]`` ``h`` samples on and ``b`` at ``then[h - 1]``: the first leg pair
    ``legs[l] = (h1, h2)``, ``leg_from <= l < leg_to`` (:meth:`Interceptor.leg_range`),
    whose rates (``rate_maps[l] @ z`` per axis) are within ``rate_bound``, whose speed at
    ``b`` is at most ``max_speed`` and (``keep_in``, for a leader inside ``[keep_lo,
    keep_hi]``) whose positions and ``a``'s altitude lie in it.
    Writes its inputs into the zeroed ``inputs`` ``(N, 4)`` (the pitch and roll rates, the
    climb to ``a`` in the first sample and to ``b`` in sample ``h1``, the yaw to 0) and
    ``(h1, h2)`` into ``chosen``; returns whether one passed. Where none does, one sample
    of the deadbeat stop (``_stop_input``) and ``(1, 0)``."""
    held = False  # a leader already outside D is not held to it
    if keep_in:
        held = True
        for axis in range(3):
            held = held and keep_lo[axis] <= x0[axis] <= keep_hi[axis]
    for l in range(leg_from, leg_to):
        h1, h2 = legs[l, 0], legs[l, 1]
        n = h1 + h2 + 3
        a, b = first[h1 - 1], then[h1 + h2 - 1]
        z = (_axis_state(x0, a, b, 0), _axis_state(x0, a, b, 1))
        ok = True
        for axis in range(2):
            for j in range(n):
                if not abs(dot4(rate_maps[l, j], z[axis])) <= rate_bound[axis]:
                    ok = False
                    break
            if not ok:
                break
        if not ok or not math.hypot(dot4(speed_maps[l], z[0]),
                                    dot4(speed_maps[l], z[1])) <= max_speed:
            continue
        if held:
            ok = keep_lo[2] <= a[2] <= keep_hi[2]
            for axis in range(2):
                for j in range(n):
                    p = dot4(position_maps[l, j], z[axis]) + a[axis]
                    ok = ok and keep_lo[axis] <= p <= keep_hi[axis]
            if not ok:
                continue
        for axis in range(2):  # pitch rate (input 2) on axis 1, roll rate (1) negated
            for j in range(n):
                rate = dot4(rate_maps[l, j], z[axis])
                inputs[j, 2 - axis] = rate if axis == 0 else -rate
        inputs[0, 0] = (a[2] - x0[2]) / dt  # the altitude of a in one sample
        inputs[0, 3] = -x0[7] / dt  # yaw to 0
        inputs[h1, 0] = (b[2] - a[2]) / dt  # the altitude of b
        chosen[0], chosen[1] = h1, h2
        return True
    _stop_input(x0, stop_gain, dt, input_bound, inputs[0])  # no plan: one sample of a stop
    chosen[0], chosen[1] = 1, 0
    return False


#: The keep-in bounds of no region (read only with ``keep_in``).
NO_REGION = np.zeros((1, 3))


class Interceptor:
    """Fly-through plans for the ``target`` action: be *at* a point ``a`` at a sample,
    already heading for the next point ``b``.

    The leader services a follower by being within ``eta`` of its estimate at a sample
    (Section III), so it need not stop there, and it should pass with a velocity that suits
    the next visit (a greedy plan to ``a`` alone arrives heading the wrong way: on paper-1 no
    such schedule met every deadline). For arrival times ``h1, h2 = 1..horizon`` samples,
    per horizontal axis, the plan minimises ``sum_j rate_j^2 + speed_weight v^2 +
    tilt_weight tilt^2`` (at ``b``) subject to ``p = a`` at sample ``h1`` and ``p = b`` at
    ``h1 + h2``: an equality-constrained least squares whose KKT solution is linear in the
    axis state ``z = (p - a, v, tilt, b - a)``, so every gain, every planned position and the
    deadbeat stop after ``b`` are linear maps computed once. The altitude reaches ``a``'s in
    one sample (``p3' = u1``); the yaw is driven to 0. :meth:`plan` takes the first
    ``(h1, h2)`` (shortest ``h1``, then ``h2``) whose rates are within the bound, whose speed
    at ``b`` is at most ``max_speed``, and whose samples, the stop included, lie in
    ``keep_in`` (the operating region ``D``, when given): so the leader can always stop
    inside ``D``. Only the leg to ``a`` is flown; the next choice plans again. Units: m, s,
    rad; arrays carry a leading batch axis ``E``.
    """

    STOP_SAMPLES = 3  # the deadbeat stop after b

    def __init__(self, gravity: float, dt: float, input_bound: np.ndarray, max_speed: float,
                 horizon: int = 4, speed_weight: float = 1.0, tilt_weight: float = 10.0):
        axis = _tilt_chain(gravity, dt)
        A, b = axis.Ad, axis.Bd[:, 0]
        W = np.diag([0.0, speed_weight, tilt_weight])
        e1 = np.array([1.0, 0.0, 0.0])
        self.stop_gain = deadbeat_gain(A, b[:, None])[0]  # on (p - p_stop, v, tilt)
        power = [np.linalg.matrix_power(A, j) for j in range(2 * horizon + 1)]
        # legs[(h1, h2)] = (rate map (h + 3, 4), position map (h + 3, 4) relative to a,
        # speed map at b (4,)), all acting on z; rows 0..h1-1 of the rates are flown.
        self.legs: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for h1 in range(1, horizon + 1):
            for h2 in range(1, horizon + 1):
                h = h1 + h2
                F = np.column_stack([power[h - 1 - i] @ b for i in range(h)])
                Fa = np.column_stack([power[h1 - 1 - i] @ b if i < h1 else np.zeros(3)
                                      for i in range(h)])
                C = np.vstack([e1 @ Fa, e1 @ F])
                kkt = np.zeros((h + 2, h + 2))
                kkt[:h, :h] = np.eye(h) + F.T @ W @ F
                kkt[:h, h:], kkt[h:, :h] = C.T, C
                rhs = np.zeros((h + 2, 4))  # columns: the components of z
                rhs[:h, :3] = -(F.T @ W @ power[h])
                rhs[h, :3] = -(e1 @ power[h1])
                rhs[h + 1, :3] = -(e1 @ power[h])
                rhs[h + 1, 3] = 1.0
                gain = np.linalg.solve(kkt, rhs)[:h]  # rates = gain @ z
                S = np.hstack([np.eye(3), np.zeros((3, 1))])  # state rel. to a, from z
                to_b = np.outer(e1, [0.0, 0.0, 0.0, 1.0])
                rates, positions, speed = [], [], None
                for j in range(h + self.STOP_SAMPLES):
                    r = gain[j] if j < h else -self.stop_gain @ (S - to_b)
                    S = A @ S + np.outer(b, r)
                    rates.append(r)
                    positions.append(S[0].copy())
                    if j == h - 1:
                        speed = S[1].copy()
                self.legs[(h1, h2)] = (np.array(rates), np.array(positions), speed)
        # the legs packed for the compiled search, in the order plan takes them
        N = 2 * horizon + self.STOP_SAMPLES
        self._legs = np.array(list(self.legs), dtype=np.int64)
        self._rate_maps, self._position_maps = np.zeros((2, len(self.legs), N, 4))
        for l, (rate_map, position_map, _) in enumerate(self.legs.values()):
            self._rate_maps[l, :len(rate_map)] = rate_map
            self._position_maps[l, :len(position_map)] = position_map
        self._speed_maps = np.array([speed for _, _, speed in self.legs.values()])
        self.dt = dt
        self.horizon, self.max_speed = horizon, float(max_speed)
        self.input_bound = np.asarray(input_bound, float)
        self._rate_bound = self.input_bound[[2, 1], None]  # pitch (axis 1), roll (axis 2)

    def _inputs(self, x0: np.ndarray, rates: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Input sequences ``(E, len, 4)`` from per-axis rates ``(E, 2, len)``."""
        u = np.zeros((x0.shape[0], rates.shape[2], 4))
        u[:, :, 2], u[:, :, 1] = rates[:, 0], -rates[:, 1]
        u[:, 0, 0] = (z - x0[:, 2]) / self.dt
        u[:, 0, 3] = -x0[:, 7] / self.dt
        return u

    def stop(self, x0: np.ndarray) -> np.ndarray:
        """The first input ``(E, 4)`` of a deadbeat stop at the current position."""
        s = np.stack([np.zeros((x0.shape[0], 2)), x0[:, 3:5], Autopilot._tilts(x0)], axis=2)
        rates = -np.einsum("k,eak->ea", self.stop_gain, s)[:, :, None]
        return np.clip(self._inputs(x0, rates, x0[:, 2])[:, 0], -self.input_bound,
                       self.input_bound)

    def leg_range(self, h1: int | None = None) -> tuple[int, int]:
        """The legs :meth:`plan` tries, as a range of its table's rows: all of them
        (shortest ``h1`` first), or those arriving at ``a`` in ``h1`` samples (shortest
        ``h2`` first; the rows are ``h1``-major)."""
        H = self.horizon
        return (0, H * H) if h1 is None else ((h1 - 1) * H, h1 * H)

    def every_leg(self, n: int) -> np.ndarray:
        """:meth:`leg_range` of all legs for ``n`` envs, ``(n, 2)``: the earliest arrival
        first (:meth:`plan`'s default)."""
        return np.tile(np.array(self.leg_range(), dtype=np.int64), (n, 1))

    def plan(self, x0: np.ndarray, first: np.ndarray, then: np.ndarray,
             keep_in: tuple[np.ndarray, np.ndarray] | None = None,
             leg_range: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Plans from leader states ``x0`` ``(E, 8)`` through ``first`` ``(horizon, E, 3)``
        (row ``h-1``: where ``a`` is ``h`` samples on, e.g. a predicted estimate) heading for
        ``then`` ``(2 horizon, E, 3)`` (where ``b`` is); ``leg_range`` ``(E, 2)``: the legs
        each env tries (:meth:`leg_range`; default all).

        Returns the whole certificate's inputs ``(E, 2 horizon + 3, 4)`` (the leg to ``a``,
        the leg to ``b``, the stop; only the first ``h1`` are meant to be flown), ``h1`` and
        ``h2`` ``(E,)`` and whether a plan met every limit ``(E,)``. Where none does, the
        inputs are one sample of a deadbeat stop (``h1 = 1``, ``h2 = 0``), to be planned
        again at the next sample.
        """
        E, H = x0.shape[0], self.horizon
        N = 2 * H + self.STOP_SAMPLES
        keep_lo, keep_hi = ((NO_REGION, NO_REGION) if keep_in is None else
                            (np.atleast_2d(keep_in[0]), np.atleast_2d(keep_in[1])))
        # the plans' inputs (zero past a plan's end) and (h1, h2); (1, 0) where none is found
        inputs, chosen = np.zeros((E, N, 4)), np.empty((E, 2), dtype=np.int64)
        found = np.empty(E, dtype=bool)
        first_plans(np.ascontiguousarray(x0, dtype=float), first, then, keep_lo, keep_hi,
                    keep_in is not None, self._rate_maps, self._position_maps,
                    self._speed_maps, self._legs, self._rate_bound[:, 0], self.max_speed,
                    self.dt, self.stop_gain, self.input_bound,
                    self.every_leg(E) if leg_range is None
                    else np.asarray(leg_range, dtype=np.int64), inputs, chosen, found)
        return inputs, chosen[:, 0], chosen[:, 1], found
