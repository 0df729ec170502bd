"""
Train a shielded leader for a minute
====================================

MaskablePPO (sb3-contrib) on the spec shield's masks, with the shipped config of
``intermittent-mas train --algo maskable-ppo`` (16 native envs of the paper's scenario 1,
``target`` actions, ``shield: true``), for 16,384 steps (about half a minute here). The
command line does the same with ``intermittent-mas train --algo maskable-ppo --timesteps
16384 --out runs/m``.
"""

import json
import tempfile
from pathlib import Path

from training.cli import default_config
from training.train import load_config, train

config = load_config(default_config("maskable-ppo"), "maskable-ppo", "IntermittentMAS-v0")
print("algorithm", config.algo, "envs", config.n_envs, "env kwargs", config.env_kwargs)

out = Path(tempfile.mkdtemp()) / "maskable"
evaluation = train(config, timesteps=16_384, seed=0, out=out, progress_bar=False)
print(json.dumps(evaluation, indent=1))
print(sorted(p.name for p in out.iterdir()))
