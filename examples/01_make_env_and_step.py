"""
Make an environment and step it
===============================

The leader's Gymnasium view of the paper's scenario 1, flown by the earliest-deadline-first
baseline with ``target`` actions (fly through one follower or station, heading for the
next). The figure is the env's own ``rgb_array`` frame at the end of the episode.
"""

import gymnasium as gym
import matplotlib.pyplot as plt

import intermittent_env  # noqa: F401  (registers the ids)
from policies import EarliestDeadlineFirst

env = gym.make("IntermittentMAS-v0", action_type="target", render_mode="rgb_array")
print(env.action_space, env.observation_space.shape)

leader = EarliestDeadlineFirst()
obs, info = env.reset(seed=0)
total, steps, done = 0.0, 0, False
while not done:
    action, _ = leader.predict(obs)
    obs, reward, terminated, truncated, info = env.step(action)
    total, steps, done = total + reward, steps + 1, terminated or truncated

print(f"{steps} samples, success {info['is_success']}, return {total:.2f}")
print("reward terms of the last sample:", info["reward_terms"])

# %%
# The top view: D, the stations, the feedback region, every trail and estimate.
plt.imshow(env.render())
plt.axis("off")
plt.show()
env.close()
