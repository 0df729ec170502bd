"""The sweep file (``training/configs/sweep.yaml``): algorithms, seeds and a grid of
hyperparameters, expanded into one :class:`TrialSpec` per training run."""

from __future__ import annotations

import itertools
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from .train import ALGOS, TRAINING_KEYS, VEC_KINDS, TrainConfig, load_config

__all__ = ["AlgoSweep", "SweepConfig", "TrialSpec", "load_sweep"]

_TOP = {"env", "timesteps", "seeds", "max_concurrent_trials", "vec", "algos"}
_ALGO = {"config", "set", "grid"}


@dataclass(frozen=True)
class AlgoSweep:
    """One algorithm: its base zoo-style file, fixed replacements and a grid."""

    algo: str
    config: str
    set: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list] = field(default_factory=dict)


@dataclass(frozen=True)
class TrialSpec:
    """One training run of the sweep (JSON data, as Tune passes it to the trial)."""

    name: str
    algo: str
    env: str
    config: str
    seed: int
    timesteps: int
    vec: str | None
    changes: dict[str, Any]

    def train_config(self) -> TrainConfig:
        """The base entry with this trial's changes (training keys or SB3 hyperparameters)."""
        base = load_config(self.config, self.algo, self.env)
        training = {k: v for k, v in self.changes.items() if k in TRAINING_KEYS}
        if "normalize" in training and training["normalize"] is True:
            training["normalize"] = {"norm_obs": True, "norm_reward": True}
        hyper = {k: v for k, v in self.changes.items() if k not in TRAINING_KEYS}
        return replace(base, **training, hyperparams=base.hyperparams | hyper)


@dataclass(frozen=True)
class SweepConfig:
    env: str
    timesteps: int
    seeds: tuple[int, ...]
    algos: tuple[AlgoSweep, ...]
    max_concurrent_trials: int = 2
    vec: str | None = None

    def __post_init__(self) -> None:
        if self.timesteps < 1 or not self.seeds or not self.algos:
            raise ValueError("a sweep needs timesteps >= 1, one seed and one algorithm")
        if self.max_concurrent_trials < 1:
            raise ValueError("max_concurrent_trials must be >= 1")
        if self.vec is not None and self.vec not in VEC_KINDS:
            raise ValueError(f"vec must be one of {VEC_KINDS} or null, got {self.vec!r}")

    def trials(self) -> list[TrialSpec]:
        """Every (algorithm, grid point, seed), named after what it changes."""
        out = []
        for a in self.algos:
            keys = sorted(a.grid)
            for values in itertools.product(*(a.grid[k] for k in keys)):
                point = dict(zip(keys, values, strict=True))
                for seed in self.seeds:
                    label = "-".join(f"{k}={v}" for k, v in point.items())
                    name = re.sub(r"[^A-Za-z0-9_.=-]", "_",
                                  "-".join(p for p in (a.algo, label, f"seed{seed}") if p))
                    out.append(TrialSpec(name, a.algo, self.env, a.config, int(seed),
                                         self.timesteps, self.vec, a.set | point))
        names = [t.name for t in out]
        if len(set(names)) != len(names):
            raise ValueError("two trials of the sweep have the same name (repeated values?)")
        return out


def load_sweep(path: str | os.PathLike) -> SweepConfig:
    """Read and check a sweep file (``safe_load``); relative base-config paths are taken
    from the current folder and made absolute (trials run in other folders)."""
    path = Path(path)
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a sweep file is a mapping (see training/configs/sweep.yaml)")
    unknown = set(data) - _TOP
    if unknown:
        raise ValueError(f"{path}: unknown key {sorted(unknown)[0]!r} (known: {sorted(_TOP)})")
    algos = []
    for algo, entry in (data.get("algos") or {}).items():
        entry = entry or {}
        if algo not in ALGOS:
            raise ValueError(f"{path}: algos.{algo}: not one of {ALGOS}")
        if set(entry) - _ALGO:
            raise ValueError(f"{path}: algos.{algo}: unknown key "
                             f"{sorted(set(entry) - _ALGO)[0]!r} (known: {sorted(_ALGO)})")
        grid = entry.get("grid") or {}
        for k, v in grid.items():
            if not isinstance(v, list) or not v:
                raise ValueError(f"{path}: algos.{algo}.grid.{k}: a non-empty list of values")
        base = Path(entry.get("config") or f"training/configs/{algo}.yaml").resolve()
        if not base.is_file():
            raise ValueError(f"{path}: algos.{algo}.config: no file {base}")
        algos.append(AlgoSweep(algo, str(base), dict(entry.get("set") or {}), dict(grid)))
    seeds = data.get("seeds", [0])
    return SweepConfig(env=str(data.get("env", "IntermittentMAS-v0")),
                       timesteps=int(data.get("timesteps", 20_000)),
                       seeds=tuple(int(s) for s in (seeds if isinstance(seeds, list)
                                                    else [seeds])),
                       algos=tuple(algos),
                       max_concurrent_trials=int(data.get("max_concurrent_trials", 2)),
                       vec=data.get("vec"))
