"""
Evaluate learned leaders against the expert
===========================================

``intermittent-mas evaluate`` as a function: the MILP expert, earliest deadline first with
the spec shield, and the shipped shielded MaskablePPO (``docs/models/``) on the same
held-out seeds of the paper's scenario 1. The table is the ``results.md`` it writes.
"""

import tempfile
from pathlib import Path

import matplotlib.image as mpimg
import matplotlib.pyplot as plt

import intermittent_env
from training.evaluate import evaluate

# the shipped models live in the source tree, beside the package
source_tree = Path(intermittent_env.__file__).resolve().parents[1]
model = source_tree / "docs/models/maskable-ppo-random/model.zip"
out = Path(tempfile.mkdtemp()) / "evaluate"
rows = evaluate(["milp", "heuristic+shield", f"maskable-ppo:{model}"],
                env_id="IntermittentMAS-v0", scenario="paper-1", episodes=2, seed=1000,
                out=out)
print((out / "results.md").read_text())

# %%
# The metrics figure ``evaluate`` writes beside the tables.
plt.imshow(mpimg.imread(out / "metrics.png"))
plt.axis("off")
plt.show()
