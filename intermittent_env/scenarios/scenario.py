"""The :class:`Scenario`: everything that defines one mission, validated field by field."""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import numpy as np

from ..dwell import (
    lambda_max,
    max_dwell_samples,
    max_dwell_time,
    min_dwell_samples,
    vt_upper_bound,
)
from ..mtl import Box, Formula, MTLSyntaxError, parse
from ..mtl.predicates import is_atom
from ..mtl.syntax import Distance, InRegion, Linear, subformulas
from ..utils import vectors

__all__ = ["require_one_leader", "Follower", "Leader", "Scenario", "ScenarioError",
           "TheoremWarning", "MAX_FOLLOWERS", "MAX_LEADERS", "MAX_SCENARIO_FOLLOWERS",
           "DEFAULT_INPUT_BOUND", "MAX_REGIONS", "MAX_STATIONS", "LIMITS", "MAX_COORDINATE",
           "RANGES"]

MAX_FOLLOWERS = 6  # observation spaces are padded to this many followers (the envs' limit)
MAX_SCENARIO_FOLLOWERS = 24  # a scenario's limit (the expert and the simulation, for studies)
MAX_LEADERS = 4  # leaders a scenario may have
DEFAULT_INPUT_BOUND = (100.0, 100.0, 100.0, 100.0)  # the quadrotor's inputs (model units)
MAX_REGIONS = 6  # ... and to this many regions
MAX_STATIONS = 6  # the target action's station slots
LEADER_SIGNAL = "y0"
# Bounds that protect the machine: the work of an episode grows with these counts (samples
# per episode, sub-steps per sample, the MILP expert's horizon, the recharge window).
LIMITS: Mapping[str, int] = MappingProxyType({
    "N": 100, "episode_steps": 100_000, "substeps": 1_000, "recharge_period": 100_000})
# Positions (m) and boxes stay within this, so squared distances stay far from overflow.
MAX_COORDINATE = 1e6


class ScenarioError(ValueError):
    """An invalid scenario; the message names the field and the rule it breaks."""

    def __init__(self, field_name: str, rule: str):
        self.field_name, self.rule = field_name, rule
        super().__init__(f"scenario field {field_name!r}: {rule}")


class TheoremWarning(UserWarning):
    """The scenario breaks a condition of the paper's theorems; guarantees do not hold."""


def _is_number(value: object) -> bool:
    """A real number (``bool`` is not one, although Python makes it an ``int``)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


# The range of every positive number (its units in the Scenario docstring): far beyond any
# physical mission, but inside what the models can compute (a tiny gravity or Ts makes the
# inner loops singular; a tiny gain k makes m_i overflow; a huge one, the followers' state).
RANGES: Mapping[str, tuple[float, float]] = MappingProxyType({
    "R": (1e-6, MAX_COORDINATE), "Rg": (1e-6, MAX_COORDINATE), "V_T": (1e-6, MAX_COORDINATE),
    "Ts": (1e-3, 1e3), "follower_input_bound": (1e-6, 1e4), "gravity": (1e-2, 1e3),
    "max_speed": (1e-6, 1e4), "service_altitude": (1e-6, MAX_COORDINATE),
    "followers[].k": (1e-6, 1e3), "followers[].dbar": (1e-9, 1e6),
})


def _positive(name: str, value: object) -> float:
    lo, hi = RANGES[name]
    if type(value) is float and lo <= value <= hi:  # the common case (NaN fails the test)
        return value
    if not (_is_number(value) and math.isfinite(value)  # type: ignore[arg-type]
            and lo <= value <= hi):  # type: ignore[operator]
        raise ScenarioError(name, f"must be a number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)  # type: ignore[arg-type]


def _vector(name: str, value: object, length: int | None = None,
            bound: float = MAX_COORDINATE) -> tuple[float, ...]:
    if (isinstance(value, tuple) and all(type(v) is float for v in value)  # the common case
            and (length is None or len(value) == length)
            and all(math.isfinite(v) and abs(v) <= bound for v in value)):
        return value
    items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else None
    if items is None or not all(_is_number(v) for v in np.asarray(items, dtype=object).ravel()):
        raise ScenarioError(name, f"must be a list of numbers, got {value!r}")
    arr = np.asarray(items, dtype=float).reshape(-1)
    if length is not None and arr.size != length:
        raise ScenarioError(name, f"must have {length} entries, got {arr.size}: {arr.tolist()}")
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(name, f"must be finite, got {arr.tolist()}")
    if np.any(np.abs(arr) > bound):
        raise ScenarioError(name, f"entries must lie within +-{bound:g}, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


@functools.lru_cache(maxsize=64)
def _follower_model(A: tuple[tuple[float, ...], ...], B: tuple[tuple[float, ...], ...]
                    ) -> tuple[float, bool]:
    """``lambda_max(A)``, and whether law (6) applies: ``B B^+ A = A`` (``B B^+ = I`` where
    the goal is held; the paper has B of full row rank, we accept a rank-deficient B when
    the unactuated rows of A are zero). Cached: the scenarios of a batch share A and B."""
    A_, B_ = np.array(A), np.array(B)
    return lambda_max(A_), bool(np.allclose(B_ @ np.linalg.pinv(B_) @ A_, A_))


@functools.lru_cache(maxsize=1024)
def _atoms(phi: Formula) -> tuple[Formula, ...]:
    """The atoms of a formula, each occurrence (formulas are immutable: cached)."""
    return tuple(a for a in subformulas(phi) if is_atom(a))


@functools.lru_cache(maxsize=64)
def _vt_bound(R: float, Rg: float, eta: float) -> float:
    """Theorem 4's bound on ``V_T`` with the followers' ``C = I``."""
    return vt_upper_bound(R, Rg, eta, np.eye(3))


def _leader_state(name: str, value: object) -> tuple[float, ...]:
    """A leader's start: 3 positions (m, at rest) or the 8 states of the hover model."""
    state = _vector(name, value)
    if len(state) == 3:
        state = state + (0.0,) * 5
    if len(state) != 8:
        raise ScenarioError(name, "must have 3 (position) or 8 (state) entries")
    return state


def _input_bound(name: str, value: object) -> tuple[float, ...]:
    bound = _vector(name, value, 4)
    if any(not 1e-6 <= b <= 1e4 for b in bound):
        raise ScenarioError(name, f"entries must lie in [1e-06, 1e4], got {list(bound)}")
    return bound


@dataclass(frozen=True)
class Leader:
    """A leader, the paper's quadrotor: its start (3 positions in m, at rest, or the 8
    states of the hover model) and its input bounds (thrust, roll, pitch and yaw rates, in
    the model's units)."""

    start: tuple[float, ...]
    input_bound: tuple[float, ...] = DEFAULT_INPUT_BOUND

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _leader_state("leaders[].start", self.start))
        object.__setattr__(self, "input_bound",
                           _input_bound("leaders[].input_bound", self.input_bound))


def require_one_leader(scenario: Scenario, user: str) -> None:
    """Raise a :class:`ScenarioError` when ``scenario`` has several leaders and ``user`` (an
    env, the expert) flies one: its other leaders would hover at their starts, servicing."""
    if scenario.n_leaders > 1:
        raise ScenarioError("leaders", f"{user} flies one leader, and scenario "
                                       f"{scenario.name!r} has {scenario.n_leaders}; scenarios "
                                       "with several leaders run in the Simulation and the "
                                       "PettingZoo parallel env so far")


@dataclass(frozen=True)
class Follower:
    """A follower robot: initial state ``x_i(0)`` (m), gain ``k_i`` (1/s) of law (6) and
    disturbance bound ``dbar_i`` (m/s, Assumption 3)."""

    position: tuple[float, ...]
    k: float
    dbar: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vector("followers[].position", self.position, 3))
        object.__setattr__(self, "k", _positive("followers[].k", self.k))
        object.__setattr__(self, "dbar", _positive("followers[].dbar", self.dbar))


def _matrix(name: str, value: object) -> tuple[tuple[float, ...], ...]:
    if (isinstance(value, tuple) and value and all(  # the common case: already normalised
            isinstance(row, tuple) and len(row) == len(value[0])
            and all(type(v) is float and math.isfinite(v) and abs(v) <= 1e6 for v in row)
            for row in value)):
        return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.empty(0)
    if (arr.ndim != 2 or not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > 1e6)
            or not all(_is_number(v) for v in np.asarray(value, dtype=object).ravel())):
        raise ScenarioError(name, f"must be a 2-D matrix of finite numbers within +-1e6, "
                                  f"got {value!r}")
    return tuple(tuple(float(v) for v in row) for row in arr)


@dataclass(frozen=True)
class Scenario:
    """One mission of the paper's Section V, generalised.

    Positions are in metres, times in seconds, ``N`` and ``episode_steps`` in samples.
    ``spec`` is the leader's practical specification ``phi_p`` as MTL text over the leader
    position ``y0`` and the named ``regions`` (axis-aligned boxes); ``stations`` name the
    charging stations among the regions. The followers' model is ``x' = A x + B u + d`` with
    ``C = I`` (positions are states); the leader is the quadrotor hover model.

    One leader starts at ``leader_start`` with bounds ``input_bound``. Several leaders are
    given by ``leaders`` instead (at most :data:`MAX_LEADERS`; ``leader_start`` and
    ``input_bound`` are then the first leader's, and may be left out): each flies ``spec``
    on its own position (its own ``phi_p``), and any of them within ``eta`` of a follower's
    estimate and ``R`` of the robot services it (docs/design.md 3.28). :attr:`team` lists
    the leaders either way; ``leaders`` of one entry is the one-leader scenario itself.
    """

    name: str
    followers: tuple[Follower, ...]
    leader_start: tuple[float, ...]  # may be None when ``leaders`` gives the starts
    regions: Mapping[str, Box]
    spec: str
    stations: tuple[str, ...] = ("G1", "G2")
    R: float = 5.0
    Rg: float = 5.0
    V_T: float = 1.0
    eta: float = 4.0
    Ts: float = 0.5
    N: int = 20
    x_goal: tuple[float, ...] = (0.0, 0.0, 0.0)
    input_bound: tuple[float, ...] = DEFAULT_INPUT_BOUND
    follower_input_bound: float = 100.0
    follower_A: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.0))
    follower_B: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.0))
    gravity: float = 9.81
    episode_steps: int = 200
    substeps: int = 10
    max_speed: float = 50.0
    service_altitude: float = 1.5
    recharge_period: int = 6
    leaders: tuple[Leader, ...] = ()
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        self._normalise()
        self._validate()
        self._check_theorems()

    # ------------------------------------------------------------------ validation
    def _normalise(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.name, str) or not self.name:
            raise ScenarioError("name", f"must be a non-empty string, got {self.name!r}")
        if not isinstance(self.spec, str):
            raise ScenarioError("spec", f"must be MTL text (a string), got {self.spec!r}")
        if not isinstance(self.description, str):
            raise ScenarioError("description", f"must be a string, got {self.description!r}")
        followers = tuple(self.followers) if isinstance(self.followers, (list, tuple)) else None
        if not followers:
            raise ScenarioError("followers", "must be a non-empty list of followers")
        if len(followers) > MAX_SCENARIO_FOLLOWERS:
            raise ScenarioError("followers", f"at most {MAX_SCENARIO_FOLLOWERS}, got "
                                             f"{len(followers)}")
        if not all(isinstance(f, Follower) for f in followers):
            raise ScenarioError("followers", "must hold Follower entries")
        set_(self, "followers", followers)
        self._normalise_leaders()
        if not isinstance(self.regions, Mapping):
            raise ScenarioError("regions", "must map region names to boxes")
        if not self.regions:
            raise ScenarioError("regions", "must hold at least one box (the stations), got {}")
        if len(self.regions) > MAX_REGIONS:
            raise ScenarioError("regions", f"at most {MAX_REGIONS} fit the observation, got "
                                           f"{len(self.regions)}")
        boxes = {}
        for key, box in self.regions.items():
            if not isinstance(key, str) or not key.isidentifier():
                raise ScenarioError("regions", f"a region name is an identifier, got {key!r}")
            if not isinstance(box, Box):
                raise ScenarioError(f"regions.{key}", f"must be a Box, got {box!r}")
            if len(box.lo) != 3:
                raise ScenarioError(f"regions.{key}", f"must be a 3-D box, got {box}")
            if max(map(abs, box.lo + box.hi)) > MAX_COORDINATE:
                raise ScenarioError(f"regions.{key}",
                                    f"bounds must lie within +-{MAX_COORDINATE:g}, got {box}")
            boxes[key] = box
        set_(self, "regions", MappingProxyType(boxes))
        if not isinstance(self.stations, (list, tuple)) or not all(
                isinstance(st, str) for st in self.stations):
            raise ScenarioError("stations", f"must be a list of region names, got "
                                            f"{self.stations!r}")
        set_(self, "stations", tuple(self.stations))
        if not self.stations:
            raise ScenarioError("stations", "must name at least one region (where the leader "
                                            "recharges), got []")
        if len(set(self.stations)) != len(self.stations) or len(self.stations) > MAX_STATIONS:
            raise ScenarioError("stations", f"at most {MAX_STATIONS} distinct names, got "
                                            f"{list(self.stations)}")
        set_(self, "x_goal", _vector("x_goal", self.x_goal, 3))
        set_(self, "follower_A", _matrix("follower_A", self.follower_A))
        set_(self, "follower_B", _matrix("follower_B", self.follower_B))

    def _normalise_leaders(self) -> None:
        """``leaders``, ``leader_start`` and ``input_bound`` made consistent: one leader keeps
        the one-leader fields (``leaders`` empty); several set them from the first."""
        set_ = object.__setattr__
        leaders = self.leaders
        if not isinstance(leaders, (list, tuple)) or not all(
                isinstance(leader, Leader) for leader in leaders):
            raise ScenarioError("leaders", f"must be a list of Leader entries, got {leaders!r:.80}")
        if len(leaders) > MAX_LEADERS:
            raise ScenarioError("leaders", f"at most {MAX_LEADERS}, got {len(leaders)}")
        if not leaders:
            if self.leader_start is None:
                raise ScenarioError("leader_start", "is required (or give leaders)")
            set_(self, "leader_start", _leader_state("leader_start", self.leader_start))
            set_(self, "input_bound", _input_bound("input_bound", self.input_bound))
            return
        first = leaders[0]
        if (self.leader_start is not None
                and _leader_state("leader_start", self.leader_start) != first.start):
            raise ScenarioError("leader_start", "is the first leader's start when leaders are "
                                                "given: set leaders[0].start (or leave it out)")
        bound = _input_bound("input_bound", self.input_bound)
        if bound not in (DEFAULT_INPUT_BOUND, first.input_bound):
            raise ScenarioError("input_bound", "is the first leader's bound when leaders are "
                                               "given: set leaders[0].input_bound")
        set_(self, "leader_start", first.start)
        set_(self, "input_bound", first.input_bound)
        set_(self, "leaders", () if len(leaders) == 1 else tuple(leaders))

    def _validate(self) -> None:
        positive = ("R", "Rg", "V_T", "Ts", "follower_input_bound", "gravity", "max_speed",
                    "service_altitude")
        for name in positive:
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        for name, limit in LIMITS.items():
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, (bool, np.bool_)) or v < 1:
                raise ScenarioError(name, f"must be a positive integer, got {v!r}")
            if v > limit:
                raise ScenarioError(name, f"must be at most {limit} (a bound on the work of an "
                                          f"episode), got {v}")
            object.__setattr__(self, name, int(v))
        if not (_is_number(self.eta) and 0 <= self.eta < self.R):
            raise ScenarioError("eta", f"must satisfy 0 <= eta < R = {self.R}, got {self.eta!r}")
        object.__setattr__(self, "eta", float(self.eta))
        A, B = self.follower_A, self.follower_B  # normalised: rectangular, non-empty
        m = len(A)
        if len(A[0]) != m:
            raise ScenarioError("follower_A", f"must be square, got shape {(m, len(A[0]))}")
        if len(B) != m:
            raise ScenarioError("follower_B", f"must have {m} rows as follower_A, got "
                                              f"{(len(B), len(B[0]))}")
        if m != 3:
            raise ScenarioError("follower_A", "followers move in 3-D: the state has 3 entries")
        lam, law_6_applies = _follower_model(self.follower_A, self.follower_B)
        if lam <= 0:
            raise ScenarioError("follower_A", "needs lambda_max(A) > 0 (Section II-A)")
        if not law_6_applies:
            raise ScenarioError("follower_B", "its range must contain the range of A (law 6)")
        for i, f in enumerate(self.followers):
            if len(f.position) != m:
                raise ScenarioError(f"followers[{i}].position", f"must have {m} entries")
        missing = [s for s in self.stations if s not in self.regions]
        if missing:
            raise ScenarioError("stations", f"name regions that do not exist: {missing}")
        try:
            phi = parse(self.spec)
        except MTLSyntaxError as err:
            raise ScenarioError("spec", str(err)) from None
        for atom in _atoms(phi):
            if isinstance(atom, InRegion):
                if atom.signal != LEADER_SIGNAL:
                    raise ScenarioError("spec", f"in(...) must test {LEADER_SIGNAL}, got {atom}")
                if atom.region not in self.regions:
                    raise ScenarioError("spec", f"region {atom.region!r} is not in regions "
                                                f"({', '.join(self.regions)})")
            elif isinstance(atom, Linear):
                bad = [str(r) for r, _ in atom.terms if r.name != LEADER_SIGNAL]
                if bad:
                    raise ScenarioError("spec", f"only {LEADER_SIGNAL} can appear; got {bad}")
            elif isinstance(atom, Distance):
                raise ScenarioError("spec", "dist(...) belongs in the dwell specs, not phi_p")

    def _check_theorems(self) -> None:
        bound = _vt_bound(self.R, self.Rg, self.eta)
        if bound + 1e-12 < self.V_T:
            warnings.warn(
                f"scenario {self.name!r}: V_T = {self.V_T} exceeds Theorem 4's bound "
                f"min(Rg/2, R - eta) = {bound}; consensus is not guaranteed",
                TheoremWarning, stacklevel=3)
        for i, (n, m) in enumerate(zip(self.max_dwell, self.initial_min_dwell, strict=True)):
            if n < 1:
                f = self.followers[i]
                t_max = max_dwell_time(self.lambda_A, self.V_T, f.dbar)
                raise ScenarioError(
                    "Ts", f"must be at most follower {i + 1}'s T_max = {t_max:.4g} s (Theorem 1, "
                          f"from V_T = {self.V_T:g}, dbar = {f.dbar:g}, lambda_max(A) = "
                          f"{self.lambda_A:.4g}), got Ts = {self.Ts:g}, so n_{i + 1} = 0: no "
                          f"service schedule can meet it (lower Ts or followers[{i}].dbar, or "
                          "raise V_T)")
            if m > n:
                warnings.warn(
                    f"scenario {self.name!r}: follower {i + 1} has m = {m} > n = {n} at the "
                    "start: the dwell-time pair of Theorems 1-2 cannot be met (Remark 2)",
                    TheoremWarning, stacklevel=3)

    # ------------------------------------------------------------------ derived
    @property
    def n_followers(self) -> int:
        return len(self.followers)

    @cached_property
    def team(self) -> tuple[Leader, ...]:
        """All the leaders (``leaders``, or the one of ``leader_start`` and ``input_bound``)."""
        return self.leaders or (Leader(self.leader_start, self.input_bound),)

    @property
    def n_leaders(self) -> int:
        return len(self.team)

    @cached_property
    def phi_p(self) -> Formula:
        """The practical specification, parsed."""
        return parse(self.spec)

    @cached_property
    def lambda_A(self) -> float:
        return _follower_model(self.follower_A, self.follower_B)[0]

    @cached_property
    def max_dwell(self) -> tuple[int, ...]:
        """``n_i`` for every follower (Theorem 1), in samples."""
        lam = self.lambda_A
        return tuple(max_dwell_samples(lam, self.V_T, f.dbar, self.Ts) for f in self.followers)

    @cached_property
    def initial_min_dwell(self) -> tuple[int, ...]:
        """``m_i`` at the start (Theorem 2 with ``e2(0) = x_g - x_i(0)``), in samples."""
        return tuple(min_dwell_samples(vectors.distance(self.x_goal, f.position), self.V_T,
                                       f.k, self.Ts) for f in self.followers)

    def __hash__(self) -> int:
        return hash((self.name, self.followers, self.leader_start, self.leaders, self.spec))
