algo: maskable-ppo
env_id: IntermittentMAS-RandomTeams-v0
policy: MlpPolicy
n_envs: 32
normalize: {}
env_kwargs:
  action_type: target
eval_freq: 100000
eval_episodes: 10
checkpoint_freq: 200000
lagrangian: {}
hyperparams:
  n_steps: 32
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0001
  ent_coef: 0.0
  clip_range: 0.1
  policy_kwargs:
    net_arch:
    - 256
    - 256
imitation:
  n_envs: 32
  steps: 256
  rounds: 3
  epochs: 30
timesteps: 1000000
seed: 0
vec: native
observation_layout: 1
