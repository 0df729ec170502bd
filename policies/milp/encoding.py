"""MTL formulas (the library's AST) as MILP constraints over a receding horizon, with cvxpy.

Positions are relative to the current sample ``l``: ``r = -P..0`` is the known past (and
present), ``r = 1..N`` the planned future, ``r > N`` lies beyond the horizon and takes the
**weak** view's value (atoms true), as the paper's MILP requires.

The formula is first put in negation normal form; then every subformula at every position
gets a *literal* ``L`` in ``[0, 1]`` with ``L > 0  =>  the subformula holds``:

- an atom of the past, or of data signals only, is a 0/1 **Parameter** computed by the MTL
  library from the known trace (so the past is fixed exactly as by progression: the residual
  ``[phi]^l_0`` is ``phi`` with past atoms replaced by their truth values, docs/design.md 3);
- an atom on the decision signal at a future position is a binary with big-M constraints
  whose big-M is a Parameter, recomputed at each solve from the reachable box of the leader
  (intersected with a hard region such as ``G in(y0, D)``) and the known data;
- ``&``/``|`` are continuous variables with ``z <= L_k`` / ``z <= sum L_k``; ``G``/``F``/``U``
  expand over their window, clipped at the horizon (past it, the weak tail value).

The formula must be a conjunction of ``G psi`` (any ``psi`` of the fragment without negated
until); each ``G psi`` is required at every position whose window reaches the future, and a
top-level ``G`` of atoms becomes plain linear constraints. The problem's structure is fixed:
one cvxpy problem serves every re-solve (DPP), only Parameters change.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from intermittent_env.mtl import (
    Always,
    And,
    Box,
    Const,
    Distance,
    Eventually,
    Formula,
    Implies,
    InRegion,
    Linear,
    Not,
    Or,
    Until,
    necessary_length,
)
from intermittent_env.mtl.predicates import atom_holds, atom_margin, is_atom
from intermittent_env.mtl.progression import tail_value

from .geometry import box_faces, circumscribed, inscribed

__all__ = ["HorizonEncoder", "EncodingError", "to_nnf"]


class EncodingError(ValueError):
    """The formula lies outside what the MILP encoder supports."""


_FLIP = {"<": ">=", "<=": ">", ">": "<=", ">=": "<"}


def to_nnf(phi: Formula) -> Formula:
    """Negation normal form: negations only directly above ``in(...)`` atoms."""
    if isinstance(phi, Not):
        c = phi.child
        if isinstance(c, Not):
            return to_nnf(c.child)
        if isinstance(c, Const):
            return Const(not c.value)
        if isinstance(c, Linear):
            return Linear(c.terms, c.offset, _FLIP[c.op])  # type: ignore[arg-type]
        if isinstance(c, Distance):
            return Distance(c.a, c.b, _FLIP[c.op], c.radius)  # type: ignore[arg-type]
        if isinstance(c, InRegion):
            return phi
        if isinstance(c, And):
            return Or(tuple(to_nnf(Not(a)) for a in c.args))
        if isinstance(c, Or):
            return And(tuple(to_nnf(Not(a)) for a in c.args))
        if isinstance(c, Implies):
            return And((to_nnf(c.left), to_nnf(Not(c.right))))
        if isinstance(c, Always):
            return Eventually(to_nnf(Not(c.child)), c.lo, c.hi)
        if isinstance(c, Eventually):
            return Always(to_nnf(Not(c.child)), c.lo, c.hi)
        raise EncodingError(f"negated until is not supported by the MILP encoder: {phi}")
    if isinstance(phi, Implies):
        return Or((to_nnf(Not(phi.left)), to_nnf(phi.right)))
    if isinstance(phi, (And, Or)):
        return type(phi)(tuple(to_nnf(a) for a in phi.args))
    if isinstance(phi, (Always, Eventually)):
        return type(phi)(to_nnf(phi.child), phi.lo, phi.hi)
    if isinstance(phi, Until):
        return Until(to_nnf(phi.left), to_nnf(phi.right), phi.lo, phi.hi)
    return phi


@dataclass
class Requirement:
    """A top-level ``G[lo, inf] psi``, required at relative positions ``first..N``."""

    name: str
    formula: Formula
    lo: int
    first: int
    active: cp.Parameter | None  # 0/1 per position: the position exists and is >= lo
    slack: cp.Variable | None  # relaxed problems only


@dataclass
class _Primitive:
    """An atom on the decision signal: a convex set ("within": ``H y <= G``) or the outside
    of one ("outside": ``H_f y >= G_f`` for some face ``f``), with ``G`` per position."""

    kind: str  # "within" | "outside"
    H: np.ndarray  # (F, d)
    G: cp.Parameter  # (N, F)
    M: cp.Parameter  # (N, F) big-M, recomputed each solve
    binary: cp.Variable | None = None  # (N,) the atom's literal
    compute_G: object = None  # callable(future_data) -> (N, F)
    bits: cp.Variable | None = None  # (N, ceil(log2 F)): the face code of "outside"


class HorizonEncoder:
    """Builds the constraints of ``formula`` over ``N`` future and ``P`` past samples.

    Args:
        formula: the specification (library AST).
        y: cvxpy expression ``(N, d)``, the decision signal at positions ``1..N``.
        decision: the decision signal's name (``"y0"``).
        regions: named boxes.
        past: ``P``, samples of history the windows can reach back to.
        relaxed: add a non-negative slack to every requirement (minimum-violation problem).
        names: a name for each top-level conjunct, for reports (default: its text).
        tolerance: every atom is enforced this much inside (1 mm by default), so plans stay
            right when the state they start from is known only to float32 precision (the
            Gymnasium observation) or sit on a face.
        polytope_sides, within_height, margin: geometry of the 2-norm balls (see geometry).
    """

    def __init__(self, formula: Formula, y: cp.Expression, decision: str,
                 regions: Mapping[str, Box], past: int, relaxed: bool = False,
                 polytope_sides: int = 6, within_height: float = 0.5, margin: float = 1e-3,
                 tolerance: float = 1e-3, names: list[str] | None = None):
        self.N, self.d = y.shape
        self.y, self.decision, self.regions = y, decision, dict(regions)
        self.P, self.relaxed = past, relaxed
        self.sides, self.height, self.margin, self.tol = (polytope_sides, within_height,
                                                          margin, tolerance)
        self.constraints: list[cp.Constraint] = []
        self._memo: dict[tuple[Formula, int], object] = {}
        self._past: dict[Formula, cp.Parameter] = {}  # (P + 1,) truths at r = -P..0
        self._data: dict[Formula, cp.Parameter] = {}  # (N,) truths of data-only atoms
        self._prims: dict[Formula, _Primitive] = {}
        self._hard_rows: list[tuple[np.ndarray, np.ndarray]] = []  # hard boxes for bounds
        self.requirements: list[Requirement] = []
        self._aux: list[cp.Variable] = []
        self._aux_used = 0
        self.formula = formula
        self._names = names
        self._encode(formula)
        self._exclusive_pairs()

    # ------------------------------------------------------------------ structure
    def _conjuncts(self, phi: Formula) -> list[Formula]:
        return list(phi.args) if isinstance(phi, And) else [phi]

    def _encode(self, formula: Formula) -> None:
        nnf = to_nnf(formula)
        originals = self._conjuncts(formula)
        for k, c in enumerate(self._conjuncts(nnf)):
            name = (self._names[k] if self._names and len(self._names) == len(originals)
                    else str(originals[k]))
            if isinstance(c, Const):
                if c.value:
                    continue
                raise EncodingError(f"the specification contains 'false': {name}")
            if not (isinstance(c, Always) and c.hi == math.inf):
                raise EncodingError(
                    "the MILP encoder needs a conjunction of G(...) (unbounded always) at the "
                    f"top level; got {c}")
            psi, lo = c.child, c.lo
            need = necessary_length(psi)
            first = max(-self.P, 1 - int(need)) if need != math.inf else -self.P
            if not self.relaxed and lo == 0 and self._is_hard_set(psi):
                self._require_hard(psi)
                self.requirements.append(Requirement(name, c, lo, 1, None, None))
                continue
            positions = list(range(first, self.N + 1))
            active = cp.Parameter(len(positions), nonneg=True, name=f"active{k}")
            slack = cp.Variable(len(positions), nonneg=True) if self.relaxed else None
            for idx, r in enumerate(positions):
                lit = self.lit(psi, r)
                if slack is None and isinstance(lit, (int, float)) and lit >= 1:
                    continue
                lhs = lit + slack[idx] if slack is not None else lit
                self.constraints.append(lhs >= active[idx])
            self.requirements.append(Requirement(name, c, lo, first, active, slack))

    def _exclusive_pairs(self) -> None:
        """An atom and its negation cannot both hold: ``b + b' <= 1`` (a valid cut that
        tightens the LP relaxation, e.g. "within eta" against "farther than eta")."""
        done: set[frozenset] = set()
        for atom, prim in self._prims.items():
            neg = to_nnf(Not(atom))
            other = self._prims.get(neg)
            pair = frozenset((atom, neg))
            if other is not None and pair not in done:
                done.add(pair)
                self.constraints.append(prim.binary + other.binary <= 1)

    def _is_hard_set(self, psi: Formula) -> bool:
        atoms = psi.args if isinstance(psi, And) else (psi,)
        return all(isinstance(a, InRegion) and a.signal == self.decision for a in atoms)

    def _require_hard(self, psi: Formula) -> None:
        for a in psi.args if isinstance(psi, And) else (psi,):
            box = self.regions[a.region]  # type: ignore[attr-defined]
            lo = np.asarray(box.lo) + self.tol
            hi = np.asarray(box.hi) - self.tol
            self.constraints += [self.y >= lo[None, :], self.y <= hi[None, :]]
            self._hard_rows.append((np.asarray(box.lo, float), np.asarray(box.hi, float)))

    # ------------------------------------------------------------------ literals
    def _new_aux(self) -> cp.Expression:
        if self._aux_used % 256 == 0:
            self._aux.append(cp.Variable(256, nonneg=True))
        v = self._aux[-1][self._aux_used % 256]
        self._aux_used += 1
        self.constraints.append(v <= 1)
        return v

    def lit(self, phi: Formula, r: int):
        """The literal of ``phi`` at relative position ``r``: a constant or an expression."""
        if r > self.N:
            return 1 if tail_value(phi, "weak") > 0 else 0
        key = (phi, r)
        hit = self._memo.get(key)
        if hit is None:
            hit = self._memo[key] = self._lit(phi, r)
        return hit

    def _lit(self, phi: Formula, r: int):
        if isinstance(phi, Const):
            return 1 if phi.value else 0
        if is_atom(phi) or (isinstance(phi, Not) and isinstance(phi.child, InRegion)):
            return self._atom_lit(phi, r)
        if isinstance(phi, (And, Or)):
            return self._combine(isinstance(phi, And), [self.lit(a, r) for a in phi.args])
        if isinstance(phi, (Always, Eventually)):
            top = self.N + 1 if phi.hi == math.inf else min(r + int(phi.hi), self.N + 1)
            lits = [self.lit(phi.child, q) for q in range(r + phi.lo, top + 1)]
            return self._combine(isinstance(phi, Always), lits)
        if isinstance(phi, Until):
            top = self.N + 1 if phi.hi == math.inf else min(r + int(phi.hi), self.N + 1)
            options = []
            for q in range(r + phi.lo, top + 1):
                parts = [self.lit(phi.right, q)] + [self.lit(phi.left, s) for s in range(r, q)]
                options.append(self._combine(True, parts))
            return self._combine(False, options)
        raise EncodingError(f"cannot encode {phi!r}")

    def _combine(self, conjunctive: bool, lits: list):
        consts = [x for x in lits if isinstance(x, (int, float))]
        exprs = [x for x in lits if not isinstance(x, (int, float))]
        if conjunctive:
            if any(c < 1 for c in consts):
                return 0
            if not exprs:
                return 1
            if len(exprs) == 1:
                return exprs[0]
            z = self._new_aux()
            self.constraints += [z <= e for e in exprs]
            return z
        if any(c >= 1 for c in consts):
            return 1
        if not exprs:
            return 0
        if len(exprs) == 1:
            return exprs[0]
        z = self._new_aux()
        self.constraints.append(z <= cp.sum(cp.hstack(exprs)))
        return z

    # ------------------------------------------------------------------ atoms
    def _signals(self, atom: Formula) -> set[str]:
        if isinstance(atom, Not):
            atom = atom.child
        if isinstance(atom, Linear):
            return {r.name for r, _ in atom.terms}
        if isinstance(atom, InRegion):
            return {atom.signal}
        if isinstance(atom, Distance):
            return {atom.a, atom.b}
        return set()

    def _atom_lit(self, atom: Formula, r: int):
        if r <= 0:
            if atom not in self._past:
                self._past[atom] = cp.Parameter(self.P + 1, nonneg=True)
            return self._past[atom][r + self.P]
        if self.decision not in self._signals(atom):
            if atom not in self._data:
                self._data[atom] = cp.Parameter(self.N, nonneg=True)
            return self._data[atom][r - 1]
        prim = self._prims.get(atom)
        if prim is None:
            prim = self._prims[atom] = self._primitive(atom)
        return prim.binary[r - 1]  # type: ignore[index]

    def _primitive(self, atom: Formula) -> _Primitive:
        N, d, tol = self.N, self.d, self.tol
        if isinstance(atom, Not):  # outside a box
            box = self.regions[atom.child.region]  # type: ignore[attr-defined]
            faces = box_faces(np.asarray(box.lo), np.asarray(box.hi))
            # outside: some face reversed, H_f y >= g_f (+ tol)
            G = np.tile(faces.g + tol, (N, 1))
            return self._outside(faces.H, G, None)
        if isinstance(atom, InRegion):
            box = self.regions[atom.region]
            faces = box_faces(np.asarray(box.lo), np.asarray(box.hi))
            return self._within(faces.H, np.tile(faces.g - tol, (N, 1)), None)
        if isinstance(atom, Linear):
            h = np.zeros(d)
            data_terms = []
            for ref, coef in atom.terms:
                if ref.name == self.decision:
                    if ref.index is None:
                        raise EncodingError(f"use {self.decision}[k] in linear predicates: {atom}")
                    h[ref.index] += coef
                else:
                    data_terms.append((ref, coef))
            strict = atom.op in ("<", ">")
            sign = 1.0 if atom.op in ("<", "<=") else -1.0
            eps = tol + (self.margin if strict else 0.0)

            def compute(data, h=h, sign=sign, eps=eps, terms=tuple(data_terms),
                        offset=atom.offset):
                c = np.full(N, offset)
                for ref, coef in terms:
                    arr = data[ref.name]
                    c = c + coef * (arr if arr.ndim == 1 else arr[:, ref.index or 0])
                return (-sign * c - eps)[:, None]  # sign*(h.y + c) <= -eps

            return self._within((sign * h)[None, :], None, compute)
        if isinstance(atom, Distance):
            other = atom.b if atom.a == self.decision else atom.a
            if other == self.decision:
                raise EncodingError(f"dist between the decision signal and itself: {atom}")
            if atom.op in ("<", "<="):
                poly = inscribed(atom.radius, d, self.sides, self.height, self.margin)
                return self._within(poly.H, None, lambda data, p=poly, o=other:
                                    (data[o] @ p.H.T) + p.g[None, :] - tol)
            poly = circumscribed(atom.radius, d, self.sides, self.margin)
            return self._outside(poly.H, None, lambda data, p=poly, o=other:
                                 (data[o] @ p.H.T) + p.g[None, :] + tol)
        raise EncodingError(f"cannot encode atom {atom}")

    def _within(self, H: np.ndarray, G_const, compute) -> _Primitive:
        N, F = self.N, H.shape[0]
        G = cp.Parameter((N, F))
        M = cp.Parameter((N, F), nonneg=True)
        b = cp.Variable(N, boolean=True)
        off = cp.reshape(1 - b, (N, 1), order="F") @ np.ones((1, F))
        self.constraints.append(self.y @ H.T - G <= cp.multiply(M, off))  # b = 1 => H y <= G
        prim = _Primitive("within", H, G, M, b, compute)
        if G_const is not None:
            prim.compute_G = lambda data, g=G_const: g
        return prim

    def _outside(self, H: np.ndarray, G_const, compute) -> _Primitive:
        N, F = self.N, H.shape[0]
        G = cp.Parameter((N, F))
        M = cp.Parameter((N, F), nonneg=True)
        b = cp.Variable(N, boolean=True)
        bits = max(1, math.ceil(math.log2(F)))
        w = cp.Variable((N, bits), boolean=True)
        for code in range(2**bits):
            f = code % F
            pattern = np.array([(code >> k) & 1 for k in range(bits)], float)
            mismatch = w @ (1 - 2 * pattern) + pattern.sum()  # 0 iff w == code
            # b = 1 and w == code  =>  H_f y_r >= G_rf
            self.constraints.append(
                self.y @ H[f] - G[:, f] >= -cp.multiply(M[:, f], mismatch + 1 - b))
        prim = _Primitive("outside", H, G, M, b, compute, w)
        if G_const is not None:
            prim.compute_G = lambda data, g=G_const: g
        return prim

    # ------------------------------------------------------------------ values
    @property
    def binaries(self) -> int:
        n = 0
        for p in self._prims.values():
            n += self.N
            if p.kind == "outside":
                n += self.N * max(1, math.ceil(math.log2(p.H.shape[0])))
        return n

    def hard_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        if not self._hard_rows:
            return None
        lo = np.max([r[0] for r in self._hard_rows], axis=0)
        hi = np.min([r[1] for r in self._hard_rows], axis=0)
        return lo, hi

    def set_values(self, past: Mapping[str, np.ndarray], future: Mapping[str, np.ndarray],
                   y_lo: np.ndarray, y_hi: np.ndarray, now: int) -> None:
        """Set every Parameter for one solve.

        Args:
            past: every signal (the decision one included) at positions ``-P..0``,
                arrays ``(P + 1,)`` or ``(P + 1, d)``.
            future: every data signal at positions ``1..N``.
            y_lo, y_hi: ``(N, d)`` bounds on the decision signal (reachable set).
            now: the current sample ``l``; a requirement ``G[lo, inf]`` holds from absolute
                sample ``lo``, so earlier positions (and those before 0) are switched off.
        """
        for atom, param in self._past.items():
            param.value = self._truth(atom, past)
        for atom, param in self._data.items():
            param.value = self._truth(atom, future)
        for prim in self._prims.values():
            G = np.asarray(prim.compute_G(future), float)  # type: ignore[operator]
            prim.G.value = G
            prim.M.value = self._big_m(prim, G, y_lo, y_hi)
        self.now = now
        for req in self.requirements:
            if req.active is not None:
                req.active.value = self.active_positions(req).astype(float)

    def active_positions(self, req: Requirement, now: int | None = None) -> np.ndarray:
        """Which of the requirement's positions ``first..N`` are in force at ``now`` (by
        default the sample of the last :meth:`set_values`)."""
        absolute = (self.now if now is None else now) + np.arange(req.first, self.N + 1)
        return absolute >= req.lo

    def _truth(self, atom: Formula, trace: Mapping[str, np.ndarray]) -> np.ndarray:
        """0/1 truth of an atom (or ``!in(...)``) at every sample of ``trace``."""
        if isinstance(atom, Not):
            return (atom_margin(atom.child, trace, self.regions) < 0).astype(float)
        return atom_holds(atom, atom_margin(atom, trace, self.regions)).astype(float)

    @staticmethod
    def _big_m(prim: _Primitive, G: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        pos, neg = np.maximum(prim.H, 0).T, np.minimum(prim.H, 0).T
        hy_max = hi @ pos + lo @ neg  # max of H_f y over the box, per position
        hy_min = lo @ pos + hi @ neg
        if prim.kind == "within":
            return np.maximum(hy_max - G, 0.0) + 1.0
        return np.maximum(G - hy_min, 0.0) + 1.0

    def slack_report(self) -> list[tuple[str, float]]:
        """``(conjunct, total slack)`` for every requirement that needed slack."""
        out = []
        for req in self.requirements:
            if req.slack is not None and req.slack.value is not None:
                total = float(np.sum(req.slack.value))
                if total > 1e-6:
                    out.append((req.name, total))
        return out

