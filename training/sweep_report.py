"""A sweep's results: one row per trial from its run folder (``evaluation.json``), as CSV
and Markdown, and the learning curves of every trial (``eval/evaluations.npz``) in a PNG."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from intermittent_env.utils import atomic_open, atomic_write

from .sweep_config import TrialSpec

__all__ = ["write_report", "COLUMNS"]

COLUMNS = ("trial", "algo", "seed", "changes", "status", "timesteps", "mean_reward",
           "std_reward", "success_rate", "mean_length")


def _row(trial: TrialSpec, out: Path, errors: dict[str, str]) -> dict:
    row: dict = {"trial": trial.name, "algo": trial.algo, "seed": trial.seed,
                 "changes": json.dumps(trial.changes, sort_keys=True)}
    path = out / "runs" / trial.name / "evaluation.json"
    evaluation = json.loads(path.read_text()) if path.exists() else {}
    row["status"] = ("error: " + errors[trial.name] if trial.name in errors
                     else "done" if evaluation else "not run")
    for key in COLUMNS[5:]:
        row[key] = evaluation.get(key)
    return row


def write_report(trials: list[TrialSpec], out: Path, errors: dict[str, str]) -> list[dict]:
    """Write ``results.csv``, ``results.md`` and ``learning_curves.png``; returns the rows."""
    rows = [_row(t, out, errors) for t in trials]
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(out / "results.csv", text.getvalue())
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        cells = [f"{v:.4g}" if isinstance(v, float) else ("-" if v is None else str(v))
                 for v in (r[c] for c in COLUMNS)]
        lines.append("| " + " | ".join(cells) + " |")
    atomic_write(out / "results.md", f"Sweep of {len(rows)} trials\n\n" + "\n".join(lines)
                 + "\n")
    _curves(trials, out)
    return rows


def _curves(trials: list[TrialSpec], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for trial in trials:
        path = out / "runs" / trial.name / "eval" / "evaluations.npz"
        if not path.exists():
            continue
        with np.load(path) as data:
            steps, returns = data["timesteps"], data["results"]
        ax.plot(steps, returns.mean(axis=1), marker="o", ms=3, label=trial.name)
    ax.set(xlabel="timesteps", ylabel="mean evaluation return",
           title="learning curves (EvalCallback)")
    if ax.lines:
        ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_open(out / "learning_curves.png") as fh:
        fig.savefig(fh, format="png", dpi=100)
    plt.close(fig)
