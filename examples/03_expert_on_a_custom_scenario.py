"""
Run the MILP expert on a custom scenario
========================================

A scenario is a frozen dataclass: here the paper's scenario 1 with a fourth follower and a
tighter disturbance bound, saved to YAML (the format users edit) and loaded back. The
expert (the paper's Algorithm 1 at N = 20, solved by the schedule search) flies it in
closed loop; every plan it flies is verified by the MTL library first.
"""

import dataclasses
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from intermittent_env.scenarios import Follower, get_scenario, load_scenario, save_scenario
from policies.milp import MILPConfig
from policies.milp.closed_loop import run_expert

paper = get_scenario("paper-1")
custom = dataclasses.replace(
    paper, name="paper-1-four-followers",
    followers=paper.followers + (Follower(position=(-25.0, 15.0, 0.0), k=0.15, dbar=0.03),))
path = save_scenario(custom, Path(tempfile.mkdtemp()) / "four-followers.yaml")
scenario = load_scenario(path)
print(path.read_text()[:400], "...")
print("n_i (Theorem 1):", scenario.max_dwell, " m_i at the start (Theorem 2):",
      scenario.initial_min_dwell)

episode = run_expert(scenario, MILPConfig(), seed=0)
print(f"consensus {episode.consensus} after {episode.steps} samples; "
      f"max ||e1|| per follower {episode.max_e1.round(3)} (V_T = {scenario.V_T})")
print("every service gap within n_i:", episode.service_gaps_ok())
print("phi_p weakly satisfied:", episode.spec_satisfied_weak())
print("re-solve wall time (s):", episode.replan_wall())

# %%
# ``||e1||`` (the estimation error) of each follower against the bound ``V_T``: it resets
# to 0 at every service and stays below ``V_T`` (Theorem 1).
plt.plot(episode.t, episode.e1_pre)
plt.axhline(scenario.V_T, color="k", ls="--", label="V_T")
plt.xlabel("t (s)")
plt.ylabel("||e1|| (m)")
plt.legend()
plt.show()
