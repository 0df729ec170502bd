"""``intermittent-mas sweep``: Ray Tune over Stable-Baselines3 training runs.

Each trial is :func:`training.train.train` in its own Ray worker process, with its own run
folder ``OUT/runs/<trial>/`` (the layout ``train`` writes). Tune's experiment state lives in
``OUT/tune``; running the same command again after an interruption restores it
(``Tuner.restore``): finished trials are kept, unfinished and errored ones run again, and
each continues from its run folder's last checkpoint. The results (``results.csv``,
``results.md``) and ``learning_curves.png`` are written to ``OUT`` at the end.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml

from intermittent_env.utils import atomic_write

from .ray_support import LOCAL, connect, require_ray
from .sweep_config import SweepConfig, TrialSpec, load_sweep
from .sweep_report import write_report

log = logging.getLogger(__name__)

__all__ = ["sweep", "run_trial"]


def run_trial(params: dict[str, Any]) -> None:
    """The Tune trainable: one training run, resumed from its checkpoints if it has any."""
    from ray import tune

    from .train import train

    trial = TrialSpec(**params["trial"])
    run = Path(params["runs"]) / trial.name
    result = train(trial.train_config(), trial.timesteps, trial.seed, run,
                   resume=True, vec=trial.vec, progress_bar=False)
    tune.report(result)


def sweep(config_path: str | Path, out: Path, ray_address: str | None = None) -> list[dict]:
    """Run (or resume) the sweep of ``config_path`` into ``out``; returns the result rows."""
    require_ray("sweep")
    config = load_sweep(config_path)
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    _check_same_sweep(config, out)
    trials = config.trials()
    with connect(ray_address or LOCAL):
        from ray import tune

        storage = out / "tune"
        trainable = tune.with_resources(run_trial, {"cpu": 1})
        if tune.Tuner.can_restore(str(storage)):
            log.info("resuming the sweep in %s", storage)
            tuner = tune.Tuner.restore(str(storage), trainable, resume_unfinished=True,
                                       resume_errored=True)
        else:
            space = {"trial": tune.grid_search([asdict(t) for t in trials]),
                     "runs": str(out / "runs")}
            tuner = tune.Tuner(
                trainable, param_space=space,
                tune_config=tune.TuneConfig(
                    max_concurrent_trials=config.max_concurrent_trials,
                    trial_name_creator=_trial_name, trial_dirname_creator=_trial_name),
                run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=0))
        grid = tuner.fit()
        errors = {}
        for i in range(len(grid)):
            result = grid[i]
            if result.error is not None:
                name = result.config["trial"]["name"]
                errors[name] = f"{type(result.error).__name__}: {result.error}".splitlines()[0]
    rows = write_report(trials, out, errors)
    log.info("sweep: %d trials, %d failed", len(trials), len(errors))
    return rows


def _trial_name(trial: Any) -> str:
    return str(trial.config["trial"]["name"])


def _check_same_sweep(config: SweepConfig, out: Path) -> None:
    """Keep the sweep's settings in ``out/sweep.yaml``; a different sweep in the same folder
    is an error (resuming it would mix two sweeps)."""
    path = out / "sweep.yaml"
    data = json.loads(json.dumps(asdict(config)))
    if path.exists():
        if yaml.safe_load(path.read_text()) != data:
            raise ValueError(f"{out} holds a different sweep ({path}); use another --out")
        return
    atomic_write(path, yaml.safe_dump(data, sort_keys=False))
