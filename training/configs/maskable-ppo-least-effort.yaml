# maskable-ppo-fast.yaml with least-effort legs (target_legs, docs/design.md 3.26): the
# target loop flies, of the arrivals whose pair breaks no more than the shield's least,
# the one of least L1 effort. The same policy, env-steps and seed; only the legs differ.
# Measured (docs/environments/shield.md): 14 min alone; against maskable-ppo-fast it pays
# 20% less effort on paper-1 but breaks 2 deadlines an episode there, and does worse on
# perturbed starts and random scenarios. Not shipped; the default legs stay the earliest.
#   intermittent-mas train --algo maskable-ppo --config training/configs/maskable-ppo-least-effort.yaml --env IntermittentMAS-Random-v0 --timesteps 1000000 --seed 0 --out runs/maskable-least-effort
IntermittentMAS-Random-v0:
  policy: MlpPolicy
  n_envs: 256
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target, shield: true, shield_depth: 2, start_shift: 15.0,
               target_legs: least-effort}
  n_steps: 32
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.01
  clip_range: 0.2
  policy_kwargs: {net_arch: [256, 256]}
  eval_freq: 100000
  eval_episodes: 10
  checkpoint_freq: 200000
