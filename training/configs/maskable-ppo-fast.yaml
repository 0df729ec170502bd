# MaskablePPO on 256 native envs and the compiled spec shield at its default depth 2
# (docs/design.md 3.25): one policy for random scenarios with starts shifted by up to 15 m,
# 1M env-steps in about 11 minutes alone on 2 cores. shield_depth: 1 (the pair's own leg
# and the tour estimate only) trains about twice as fast on a weaker look-ahead. Deploy
# under the look-ahead or the certified filter (evaluate --certified).
#   intermittent-mas train --algo maskable-ppo --config training/configs/maskable-ppo-fast.yaml --env IntermittentMAS-Random-v0 --timesteps 1000000 --seed 0 --out runs/maskable-fast
IntermittentMAS-Random-v0:
  policy: MlpPolicy
  n_envs: 256
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target, shield: true, shield_depth: 2, start_shift: 15.0}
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
