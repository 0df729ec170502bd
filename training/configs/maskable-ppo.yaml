# MaskablePPO (sb3-contrib) on the spec shield's masks: `target` actions with shield: true
# (docs/design.md 3.13). The env flies a safe pair in place of an unsafe one, and the
# policy samples only among the pairs the shield allows. Keys as in ppo.yaml.
IntermittentMAS-v0:
  policy: MlpPolicy
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target, shield: true}
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.01
  clip_range: 0.2
  policy_kwargs: {net_arch: [128, 128]}
  eval_freq: 10000
  eval_episodes: 10
  checkpoint_freq: 10000
IntermittentMAS-Scenario2-v0:
  policy: MlpPolicy
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target, shield: true}
  n_steps: 128
  batch_size: 256
  ent_coef: 0.01
  policy_kwargs: {net_arch: [128, 128]}
  eval_freq: 10000
  eval_episodes: 10
  checkpoint_freq: 10000
# One leader for every setting: random scenarios (1-6 followers, own regions and spec) with
# starts shifted by up to 15 m, each env of the native vector env its own scenario.
IntermittentMAS-Random-v0:
  policy: MlpPolicy
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target, shield: true, start_shift: 15.0}
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.01
  clip_range: 0.2
  policy_kwargs: {net_arch: [256, 256]}
  eval_freq: 20000
  eval_episodes: 10
  checkpoint_freq: 20000
