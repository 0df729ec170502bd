algo: maskable-ppo
env_id: IntermittentMAS-RandomTeams-v0
policy: MlpPolicy
n_envs: 32
normalize:
  norm_obs: true
  norm_reward: false
env_kwargs:
  action_type: target
  target_masks: duties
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
  learning_rate: 0.0003
  ent_coef: 0.01
  clip_range: 0.2
  policy_kwargs:
    net_arch:
    - 256
    - 256
timesteps: 1000000
seed: 0
vec: native
observation_layout: 1
