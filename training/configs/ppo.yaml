# PPO hyperparameters, rl-baselines3-zoo style: one entry per env id. Keys other than the
# listed training keys are passed to the SB3 algorithm. `env_kwargs` go to gym.make.
# A study (DESIGN 3.8) found PPO learns the task with `target` actions and not with raw
# inputs or velocity set-points. With the IntermittentMAS-v0 entry, 250k steps reach
# consensus in every evaluation episode from about 110k steps (README, "A real run").
IntermittentMAS-v0:
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target}
  n_steps: 1024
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
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target}
  n_steps: 1024
  batch_size: 256
  ent_coef: 0.01
  policy_kwargs: {net_arch: [128, 128]}
  eval_freq: 10000
  eval_episodes: 10
  checkpoint_freq: 10000
# Random scenarios with starts shifted by up to 15 m: the settings of maskable-ppo.yaml's
# entry without the shield (the comparison of the README's table).
IntermittentMAS-Random-v0:
  policy: MlpPolicy
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target, start_shift: 15.0}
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
