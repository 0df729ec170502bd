"""Learning curves: every training episode's outcome against env-steps, and their figure.

``train`` records, for each episode that ends while learning, the env-steps so far, whether
it reached consensus (``is_success``), whether ``phi_p`` held (``spec_weak``), its dwell
violations (late services and lockout breaks, as ``evaluate`` counts them) and its L1
effort (the applied inputs), in ``curves.csv`` of the run folder. :func:`plot_curves` bins
them by env-steps and draws the four against a reference policy's level (an ``evaluate``
record, e.g. the expert's), as ``intermittent-mas curves RUN --reference RESULTS.json``.
"""

from __future__ import annotations

import csv
import json
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

log = logging.getLogger(__name__)

__all__ = ["CURVE_INFO_KEYS", "CURVE_FIELDS", "LearningCurves", "read_curves", "plot_curves"]

#: The info entries the curves read (the native vector env copies only those asked for).
CURVE_INFO_KEYS = ("is_success", "spec_weak", "leader_input", "newly_overdue",
                   "lockout_violations")
CURVE_FIELDS = ("timesteps", "success", "spec", "dwell_violations", "effort_l1")
# the figure's panels: (column, title, evaluate's result key)
_PANELS = (("success", "success", "success_rate"),
           ("spec", "phi_p satisfied", "spec_satisfaction_rate"),
           ("dwell_violations", "dwell violations / episode", "dwell_violations_per_episode"),
           ("effort_l1", "L1 effort / episode", "effort_l1"))


class LearningCurves(BaseCallback):
    """Appends each training episode to ``path`` (CSV, :data:`CURVE_FIELDS`) at the step it
    ends. On a resumed run, the rows past the checkpoint's steps are dropped first (those
    steps are trained again), and a row cut by a crash is dropped."""

    def __init__(self, path: str | Path):
        super().__init__()
        self.path = Path(path)

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs  # type: ignore[union-attr]
        self._dwell, self._effort = np.zeros(n, dtype=np.int64), np.zeros(n)
        kept = [row for row in _rows(self.path) if float(row[0]) <= self.num_timesteps] \
            if self.path.exists() else []
        with self.path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(CURVE_FIELDS)
            writer.writerows(kept)

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        ended = []
        for e, info in enumerate(infos):
            late = np.sum(info["newly_overdue"]) + np.sum(info["lockout_violations"])
            self._dwell[e] += int(late)
            self._effort[e] += float(np.abs(info["leader_input"]).sum())
            if dones[e]:
                if info.get("leader_present", True):  # a team's empty leader slot: no episode
                    ended.append((self.num_timesteps, int(bool(info["is_success"])),
                                  int(bool(info["spec_weak"])), int(self._dwell[e]),
                                  round(float(self._effort[e]), 3)))
                self._dwell[e], self._effort[e] = 0, 0.0
        if ended:
            with self.path.open("a", newline="") as f:
                csv.writer(f).writerows(ended)
        return True


def read_curves(path: str | Path) -> np.ndarray:
    """The rows of a ``curves.csv`` ``(episodes, 5)`` (:data:`CURVE_FIELDS`' order)."""
    return np.array([[float(v) for v in row] for row in _rows(Path(path))]).reshape(-1, 5)


def _rows(path: Path) -> list[list[str]]:
    """The rows of a curves file, checked: five numbers each; a last row cut short (a
    crash while appending) is dropped."""
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows or tuple(rows[0]) != CURVE_FIELDS:
        raise ValueError(f"{path}: not a curves file (header {CURVE_FIELDS})")
    rows = rows[1:]
    if rows and len(rows[-1]) < len(CURVE_FIELDS):
        log.warning("%s: its last row is cut short (a crash while writing); dropped", path)
        rows = rows[:-1]
    for k, row in enumerate(rows, start=2):
        try:
            if len(row) != len(CURVE_FIELDS):
                raise ValueError(f"{len(row)} fields")
            [float(v) for v in row]
        except ValueError as err:
            raise ValueError(f"{path}, line {k}: not {len(CURVE_FIELDS)} numbers "
                             f"({err})") from None
    return rows


def plot_curves(run: str | Path, out: str | Path, reference: str | Path | None = None,
                bins: int = 25, policies: Sequence[str] | None = None) -> Path:
    """The figure of ``run``'s ``curves.csv`` into ``out`` (PNG): each quantity's mean over
    the episodes ending in each of ``bins`` (>= 1) equal spans of env-steps, and
    (``reference``: an ``evaluate`` ``results.json``) the level there of each of its
    ``policies`` (default: all) as a horizontal line. Early spans hold only the episodes
    that ended early (the short ones): a long episode counts where it ends."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    run = Path(run)
    data = read_curves(run / "curves.csv")
    if not len(data):
        raise ValueError(f"{run / 'curves.csv'}: no episode ended")
    edges = np.linspace(0.0, data[:, 0].max(), bins + 1)
    which = np.clip(np.searchsorted(edges, data[:, 0], side="left") - 1, 0, bins - 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    levels = _reference_levels(reference, policies) if reference else {}
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8), layout="constrained")
    for ax, (column, title, key) in zip(axes, _PANELS, strict=True):
        values = data[:, 1 + CURVE_FIELDS[1:].index(column)]
        mean = np.array([values[which == b].mean() if (which == b).any() else np.nan
                         for b in range(bins)])
        ax.plot(centres, mean, marker=".", label=f"{run.name} (training episodes)")
        for k, (policy, result) in enumerate(levels.items()):
            ax.axhline(result[key], color=f"C{k + 1}", linestyle="--", linewidth=1,
                       label=policy)
        ax.set_title(title)
        if column in ("success", "spec"):  # rates on their whole range, counts from zero
            ax.set_ylim(-0.02, 1.02)
        else:
            ax.set_ylim(bottom=0.0)
        ax.set_xlabel("env-steps")
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _reference_levels(path: str | Path, policies: Sequence[str] | None) -> dict[str, dict]:
    """The results of ``policies`` (default: every one) in an ``evaluate`` record."""
    path = Path(path)
    try:
        record = json.loads(path.read_text())
        results = {r["policy"]: r for r in record["results"]}
        for r in results.values():
            for _, _, key in _PANELS:
                float(r[key])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path}: not an evaluate results.json (missing or bad: "
                         f"{err})") from None
    missing = [p for p in policies or () if p not in results]
    if missing:
        raise ValueError(f"{path}: no results of {', '.join(missing)} (it has "
                         f"{', '.join(results)})")
    return {p: results[p] for p in policies} if policies else results
