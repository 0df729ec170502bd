"""Leader action types: raw inputs (the paper's model), velocity set-points, target choice.

==========  ==========================  ===================================================
type        space                       meaning
==========  ==========================  ===================================================
input       ``Box(-1, 1, (4,))``        the quadrotor inputs (vertical velocity, roll, pitch
                                        and yaw rates), scaled to ``scenario.input_bound``
velocity    ``Box(-1, 1, (3,))``        velocity set-point, scaled to ``max_speed`` (m/s),
                                        tracked by the deadbeat inner loop
target      ``MultiDiscrete``           ``(a, b)`` in ``[12, 12]``: fly through target
                                        ``a`` heading for target ``b``; a target is
                                        follower ``i``'s estimate at ``service_altitude``
                                        (``0..5``) or charging station ``s``'s centre
                                        (``6..11``, by name); a slot with no follower or
                                        station is the leader's position. In a team of
                                        leaders: ``[30, 30]``, followers ``0..23``,
                                        stations ``24..29``
==========  ==========================  ===================================================

The ``target`` inner loop (:class:`~intermittent_env.dynamics.Interceptor`) plans, when a
choice is made, the flight through ``a`` and on to ``b`` (each 1 to 4 samples, shortest
first) that is *at* ``a``, then ``b``, at samples (a follower's estimate as the leader's
observers predict it for that sample), with the rates within bound, at most ``max_speed``
at ``b`` and every sample inside the region ``D`` (when the scenario has one), a deadbeat
stop after ``b`` included. Only the leg to ``a`` is flown: the choice commits the leader
until it arrives at ``a`` (actions taken during the flight are ignored: a temporally
extended action), and ``b`` only shapes how it passes ``a``. When no flight meets the
limits, the leader brakes for one sample and chooses again. The samples left to arrival
and the target ``a`` are part of the leader's observation.
"""

from __future__ import annotations

from typing import Literal

import numba
import numpy as np
from gymnasium import spaces

from ..dynamics import NO_REGION, Autopilot, Interceptor, first_plans
from ..scenarios import MAX_FOLLOWERS, Scenario
from ..simulation import Simulation, pull3
from ..utils.numpy_order import clip

__all__ = ["ActionType", "ACTION_TYPES", "MAX_STATIONS", "LeaderActions", "clipped_scaled",
           "real_array", "component_masks"]

ActionType = Literal["input", "velocity", "target"]
ACTION_TYPES: tuple[str, ...] = ("input", "velocity", "target")
MAX_STATIONS = 6


def real_array(value: object, what: str) -> np.ndarray:
    """``value`` as a ``float64`` array, or a ``ValueError`` naming ``what`` when it is not
    real numbers (strings, complex numbers, booleans, ``None``, ragged lists)."""
    try:
        a = np.asarray(value)
    except ValueError:  # ragged nested lists
        raise ValueError(f"{what} must be an array of real numbers, got {value!r:.80}") from None
    if a.dtype == object:
        try:
            if not all(isinstance(v, (int, float, np.integer, np.floating))
                       and not isinstance(v, (bool, np.bool_)) for v in a.ravel()):
                raise TypeError
            a = a.astype(float)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be an array of real numbers, got "
                             f"{value!r:.80}") from None
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{what} must be an array of real numbers, got dtype {a.dtype} "
                         f"({value!r:.80})")
    return a.astype(float, copy=False)


@numba.njit(cache=True, nogil=True)
def clipped_scaled(a: np.ndarray, scale: float, out: np.ndarray) -> bool:
    """``np.minimum(np.maximum(a, -1.0), 1.0) * scale`` of a flat array, as ``float64``,
    into ``out``; ``False`` (and ``out`` unfinished) if an entry of ``a`` is not finite."""
    for k in range(a.shape[0]):
        v = np.float64(a[k])
        if not np.isfinite(v):
            return False
        out[k] = clip(v, 1.0) * scale
    return True


def component_masks(pairs: np.ndarray) -> np.ndarray:
    """sb3-contrib's ``MultiDiscrete`` mask ``(..., 24)`` of pair masks ``(..., 12, 12)``:
    ``a`` is allowed when some ``b`` is safe with it, ``b`` when some ``a`` is."""
    return np.concatenate([pairs.any(axis=-1), pairs.any(axis=-2)], axis=-1)


class LeaderActions:
    """Maps a batch of leader actions to quadrotor inputs ``(E, 4)``."""

    def __init__(self, scenario: Scenario, action_type: ActionType,
                 follower_slots: int = MAX_FOLLOWERS):
        if action_type not in ACTION_TYPES:
            raise ValueError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
        self.scenario, self.action_type = scenario, action_type
        # target slots: follower_slots followers, then MAX_STATIONS stations (a team: 24)
        self.follower_slots = follower_slots
        self.n_targets = follower_slots + MAX_STATIONS
        self.bound = np.array(scenario.input_bound)
        self.autopilot = Autopilot(scenario.gravity, scenario.Ts, self.bound,
                                   scenario.max_speed)
        self.interceptor = Interceptor(scenario.gravity, scenario.Ts, self.bound,
                                       scenario.max_speed)
        self.keep_in, self.stations = _targets(scenario)
        self.n_stations: int | np.ndarray = len(self.stations)
        self._views()
        self._choice = np.empty(0, dtype=np.int64)
        self.reset(1)
        if action_type == "input":
            self.space: spaces.Space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        elif action_type == "velocity":
            self.space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        else:
            self.space = spaces.MultiDiscrete([self.n_targets, self.n_targets])

    def reset(self, n_envs: int, envs: np.ndarray | None = None) -> None:
        """Forget the target plans (at an episode's start): of all ``n_envs`` envs, or only
        of ``envs`` (a partial reset of a batch of ``n_envs``)."""
        if envs is not None and self._choice.shape[0] == n_envs:
            self._step[envs] = self._length[envs] = 0
            self._choice[envs] = -1
            return
        H = self.interceptor.horizon
        self._plan = np.zeros((n_envs, 2 * H + Interceptor.STOP_SAMPLES, 4))
        self._step = np.zeros(n_envs, dtype=np.int64)
        self._length = np.zeros(n_envs, dtype=np.int64)
        self._choice = np.full(n_envs, -1, dtype=np.int64)

    def configure(self, n_envs: int, rows: np.ndarray, scenarios: list[Scenario]) -> None:
        """Env ``rows[j]`` of a batch of ``n_envs`` flies in ``scenarios[j]`` (its stations
        and its region ``D``) from now on."""
        if isinstance(self.n_stations, int):  # per env from now on
            keep_in, stations = _targets(self.scenario, padded=True)
            self.keep_in = (np.tile(keep_in[0], (n_envs, 1)), np.tile(keep_in[1], (n_envs, 1)))
            self.stations = np.repeat(stations[None], n_envs, axis=0)
            self.n_stations = np.full(n_envs, self.n_stations, dtype=np.int64)
            self._views()
        for r, scenario in zip(rows.tolist(), scenarios, strict=True):
            keep_in, stations = _targets(scenario, padded=True)
            self.keep_in[0][r], self.keep_in[1][r] = keep_in
            self.stations[r] = stations
            self.n_stations[r] = len(scenario.stations)

    def _views(self) -> None:
        """The region to keep to, the stations and their counts as the compiled target
        loop takes them: one row for every env, or one per env (views, updated in place)."""
        self._keep_rows = ((NO_REGION, NO_REGION) if self.keep_in is None else
                           (np.atleast_2d(self.keep_in[0]), np.atleast_2d(self.keep_in[1])))
        self._station_rows = self.stations if self.stations.ndim == 3 else self.stations[None]
        self._station_counts = np.atleast_1d(self.n_stations)

    def fly(self, row: int, inputs: np.ndarray) -> None:
        """Fly ``inputs`` ``(k, 4)`` (N, rad/s; ``1 <= k <=`` the target loop's longest
        plan) from the current sample in env ``row``, as the plan in flight: the env's
        ``target`` action is ignored until they have flown, then it chooses again (a
        safety filter's backup plan, flown through the target loop's own mechanism)."""
        inputs = np.asarray(inputs, dtype=float)
        k = len(inputs)
        if self.action_type != "target" or not 1 <= k <= self.interceptor.horizon:
            raise ValueError(f"fly takes 1 to {self.interceptor.horizon} samples of inputs "
                             f"for target actions, got {k} ({self.action_type})")
        self._plan[row] = 0.0
        self._plan[row, :k] = inputs
        self._length[row], self._step[row], self._choice[row] = k, 0, -1

    def samples_to_arrival(self) -> np.ndarray:
        """Samples until the current target plan arrives, ``(E,)`` (0: no plan)."""
        return self._length - self._step

    def plan_target(self) -> np.ndarray:
        """The target ``a`` the current plan flies to, ``(E,)`` (-1: none)."""
        return self._choice

    def plan_point(self, sim: Simulation, e: int) -> np.ndarray | None:
        """Where env ``e``'s plan in flight flies to now, ``(3,)`` (m): its follower's
        estimate at ``service_altitude`` or its station's centre; ``None`` without a plan
        (or for an empty slot)."""
        a = int(self._choice[e]) if self._choice.shape[0] > e else -1
        if a < 0 or self._length[e] - self._step[e] <= 0:
            return None
        if a < sim.n_followers[e]:
            point = sim.follower_est[e, a].copy()
            point[2] = self.scenario.service_altitude
            return point
        s = a - self.follower_slots
        if 0 <= s < int(self._station_counts[e if len(self._station_counts) > 1 else 0]):
            return self._station_rows[e if len(self._station_rows) > 1 else 0, s].copy()
        return None

    def validate(self, action: np.ndarray) -> np.ndarray:
        """One environment's action, checked, or a ``ValueError`` naming the problem.

        ``target`` actions must be two whole numbers in ``[0, n_targets)`` (12 for one
        leader, 30 in a team). ``input`` and
        ``velocity`` actions must be real (not strings, complex or booleans), finite and of
        the space's shape; values outside ``[-1, 1]`` are **clipped** to it (the convention
        of Gymnasium's ``ClipAction`` and SB3: a policy's Gaussian samples overshoot), not
        rejected."""
        if type(action) is np.ndarray:  # the common case (a policy's or a space's sample)
            if self.action_type == "target":
                if action.dtype.kind in "iu" and action.shape == (2,):
                    a, b = action.tolist()
                    if 0 <= a < self.n_targets and 0 <= b < self.n_targets:
                        return np.array((a, b), dtype=np.int64)
            elif action.dtype.char in "fd" and action.shape == self.space.shape:
                out = np.empty(action.shape)
                if clipped_scaled(action.reshape(-1), 1.0, out.reshape(-1)):
                    return out
        try:
            a = np.asarray(action)
        except ValueError:  # ragged nested lists
            raise ValueError(f"leader action must be an array of shape {self.space.shape} of "
                             f"numbers, got {action!r:.80}") from None
        return self.validate_batch(a[None], 1, single=True)[0]

    def validate_batch(self, actions: np.ndarray, n_envs: int,
                       single: bool = False) -> np.ndarray:
        """A batch of ``n_envs`` actions, checked as :meth:`validate` checks one (target
        actions as ``int64``, the others as ``float64`` clipped to ``[-1, 1]``)."""
        shape = (2,) if self.action_type == "target" else self.space.shape
        what = "" if single else f" (a batch of {n_envs})"
        try:
            a = np.asarray(actions)
        except ValueError:  # ragged
            a = np.asarray(None)
        if self.action_type == "target":
            whole = (np.issubdtype(a.dtype, np.integer) and a.dtype != np.bool_) or (
                np.issubdtype(a.dtype, np.floating) and bool(np.isfinite(a).all())
                and bool(np.all(np.mod(a, 1) == 0)))
            if a.shape != (n_envs, *shape) or not whole:
                got = actions[0] if single else actions
                raise ValueError(f"a target action is two integers (a, b) in [0, "
                                 f"{self.n_targets}){what}, got {got!r}")
            if not ((a >= 0) & (a < self.n_targets)).all():  # before the cast: no overflow
                bad = a[0] if single else a
                raise ValueError(f"target action {bad.tolist()} is outside [0, "
                                 f"{self.n_targets})")
            return a.astype(np.int64)
        a = real_array(actions[0] if single else actions, "leader action" + what)
        if single:
            a = a[None]
        if a.shape != (n_envs, *shape):
            got = a.shape[1:] if single else a.shape
            want = shape if single else (n_envs, *shape)
            raise ValueError(f"leader action must have shape {want}, got {got}")
        clipped = np.empty(a.shape)
        if not clipped_scaled(a.reshape(-1), 1.0, clipped.reshape(-1)):
            bad = a[0] if single else a
            raise ValueError(f"leader action must be finite, got {bad.tolist()}")
        return clipped

    def inputs(self, sim: Simulation, actions: np.ndarray,
               leg_range: np.ndarray | None = None) -> np.ndarray:
        """Quadrotor inputs for a batch of validated actions; ``target`` envs that plan
        now try the legs ``leg_range`` ``(E, 2)`` (:meth:`.Interceptor.leg_range`; default
        all, the earliest arrival first)."""
        if self.action_type == "input":
            return actions.reshape(sim.n_envs, 4) * self.bound
        if self.action_type == "velocity":
            v = actions.reshape(sim.n_envs, 3) * self.scenario.max_speed
            return self.autopilot.velocity_inputs(sim.x0, v)
        return self._target_inputs(sim, np.asarray(actions, dtype=np.int64).reshape(sim.n_envs, 2),
                                   leg_range)

    def _target_inputs(self, sim: Simulation, choice: np.ndarray,
                       leg_range: np.ndarray | None) -> np.ndarray:
        """The current sample's inputs of the envs' target plans: a plan in flight runs on,
        the others plan for their choice (:meth:`Interceptor.plan`'s search, compiled with
        the target points in one call: :func:`_fly_targets`)."""
        if self._choice.shape[0] != sim.n_envs:
            self.reset(sim.n_envs)
        it = self.interceptor
        keep_lo, keep_hi = self._keep_rows
        u = np.empty((sim.n_envs, 4))
        if leg_range is None:
            leg_range = it.every_leg(sim.n_envs)
        _fly_targets(choice, self._plan, self._step, self._length, self._choice, sim.xhat,
                     sim._gain_T, sim._P, sim.x_goal, sim.n_followers, self._station_rows,
                     self._station_counts, sim.x0, self.scenario.service_altitude,
                     keep_lo, keep_hi, self.keep_in is not None, it._rate_maps,
                     it._position_maps, it._speed_maps, it._legs, it._rate_bound[:, 0],
                     it.max_speed, it.dt, it.stop_gain, it.input_bound, it.horizon,
                     leg_range, self.follower_slots, u)
        return u

    def target_points(self, sim: Simulation, choice: np.ndarray, horizon: int = 1) -> np.ndarray:
        """Where each target action's point is ``1..horizon`` samples on, ``(horizon, E, 3)``
        (m): a follower's estimate as law (6) moves it (before any reset), a station's
        centre, or the leader's own position for an empty slot."""
        rows = np.arange(sim.n_envs)
        choice = np.asarray(choice, dtype=np.int64).reshape(sim.n_envs)
        out = np.empty((horizon, sim.n_envs, 3))
        self._forecast_points(sim, rows, choice, out)
        return out

    def _forecast_points(self, sim: Simulation, rows: np.ndarray, choice: np.ndarray,
                         out: np.ndarray) -> None:
        """:meth:`target_points` of envs ``rows`` choosing ``choice``, ``1..len(out)``
        samples on, into ``out`` (compiled: only each chosen follower's estimate is
        forecast; the followers' forecasts are independent)."""
        _target_points(sim.xhat, sim._gain_T, sim._P, sim.x_goal, rows, choice,
                       sim.n_followers, self._station_rows, self._station_counts, sim.x0,
                       self.scenario.service_altitude, self.follower_slots, out)


@numba.njit(cache=True, nogil=True)
def _target_points(xhat: np.ndarray, gain: np.ndarray, P: np.ndarray, x_goal: np.ndarray,
                   rows: np.ndarray, choice: np.ndarray, n_followers: np.ndarray,
                   stations: np.ndarray, n_stations: np.ndarray, x0: np.ndarray,
                   altitude: float, first_station: int, out: np.ndarray) -> None:
    """For env ``rows[k]`` choosing ``choice[k]``: where the target point is ``1..len(out)``
    samples on, into ``out[:, k]`` (m): the follower's estimate as law (6) moves it
    (:func:`..simulation.pull3`, before any reset) at ``altitude``, a station's centre
    (slots from ``first_station`` on; ``stations`` and ``n_stations`` one row for every
    env, or one per env), or the leader's position."""
    for k in range(rows.shape[0]):
        e, c = rows[k], choice[k]
        table = e if stations.shape[0] > 1 else 0
        if c < n_followers[e]:
            y0, y1, y2, g = xhat[e, c, 0], xhat[e, c, 1], xhat[e, c, 2], gain[e, c]
            for h in range(out.shape[0]):
                y0, y1, y2 = pull3(y0, y1, y2, g, P, x_goal)
                out[h, k, 0], out[h, k, 1], out[h, k, 2] = y0, y1, altitude
        elif first_station <= c < first_station + n_stations[table]:
            for h in range(out.shape[0]):
                out[h, k, :] = stations[table, c - first_station]
        else:
            for h in range(out.shape[0]):
                out[h, k, :] = x0[e, :3]


@numba.njit(cache=True, nogil=True)
def _fly_targets(choice: np.ndarray, plan: np.ndarray, step: np.ndarray, length: np.ndarray,
                 target: np.ndarray, xhat: np.ndarray, gain: np.ndarray, P: np.ndarray,
                 x_goal: np.ndarray, n_followers: np.ndarray, stations: np.ndarray,
                 n_stations: np.ndarray, x0: np.ndarray, altitude: float,
                 keep_lo: np.ndarray, keep_hi: np.ndarray, keep_in: bool,
                 rate_maps: np.ndarray, position_maps: np.ndarray, speed_maps: np.ndarray,
                 legs: np.ndarray, rate_bound: np.ndarray, max_speed: float, dt: float,
                 stop_gain: np.ndarray, input_bound: np.ndarray, horizon: int,
                 leg_range: np.ndarray, first_station: int, u: np.ndarray) -> None:
    """Every env whose plan has flown (``step >= length``) plans for its choice ``(a,
    b)``: the target points (:func:`_target_points`, ``horizon`` and ``2 horizon`` samples
    on) and the search (:func:`..dynamics.first_plans`; the region to keep to one row, or
    one per env; the legs ``leg_range`` ``(E, 2)`` to try), its inputs into ``plan[e]``,
    ``length[e] = h1`` (1 for a stop), ``target[e] = a``, ``step[e] = 0``. Then every env's
    input of the sample into ``u``, and ``step += 1``."""
    new = np.flatnonzero(step >= length)
    n = new.shape[0]
    if n:
        a, b = choice[new, 0], choice[new, 1]
        first, then = np.empty((horizon, n, 3)), np.empty((2 * horizon, n, 3))
        _target_points(xhat, gain, P, x_goal, new, a, n_followers, stations, n_stations, x0,
                       altitude, first_station, first)
        _target_points(xhat, gain, P, x_goal, new, b, n_followers, stations, n_stations, x0,
                       altitude, first_station, then)
        per_env = keep_lo.shape[0] > 1
        lo = keep_lo[new] if per_env else keep_lo
        hi = keep_hi[new] if per_env else keep_hi
        inputs = np.zeros((n, plan.shape[1], 4))
        chosen, found = np.empty((n, 2), dtype=np.int64), np.empty(n, dtype=np.bool_)
        first_plans(x0[new], first, then, lo, hi, keep_in, rate_maps, position_maps,
                    speed_maps, legs, rate_bound, max_speed, dt, stop_gain, input_bound,
                    leg_range[new], inputs, chosen, found)
        for k in range(n):
            e = new[k]
            plan[e] = inputs[k]
            length[e], target[e], step[e] = chosen[k, 0], a[k], 0
    for e in range(step.shape[0]):
        u[e] = plan[e, step[e]]
        step[e] += 1


def _targets(scenario: Scenario, padded: bool = False
             ) -> tuple[tuple[np.ndarray, np.ndarray] | None, np.ndarray]:
    """The region ``D`` the target loop keeps to (``None`` without one; ``padded``: the
    whole space instead) and the station centres, ``s``-th by name as in the observation's
    region slots (``padded``: ``MAX_STATIONS`` rows)."""
    D = scenario.regions.get("D")
    if D is not None:
        keep_in: tuple[np.ndarray, np.ndarray] | None = (np.array(D.lo), np.array(D.hi))
    elif padded:
        keep_in = (np.full(3, -np.inf), np.full(3, np.inf))
    else:
        keep_in = None
    boxes = [scenario.regions[s] for s in sorted(scenario.stations)]
    stations = np.zeros((MAX_STATIONS if padded else len(boxes), 3))
    # the centres (lo + hi) / 2, in floats (Box.center's values)
    stations[:len(boxes)] = [[(a + b) / 2 for a, b in zip(box.lo, box.hi, strict=True)]
                             for box in boxes]
    return keep_in, stations
