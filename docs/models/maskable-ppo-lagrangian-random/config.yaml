algo: maskable-ppo
env_id: IntermittentMAS-Random-v0
policy: MlpPolicy
n_envs: 16
normalize:
  norm_obs: true
  norm_reward: false
env_kwargs:
  action_type: target
  shield: true
  start_shift: 15.0
eval_freq: 20000
eval_episodes: 10
checkpoint_freq: 20000
lagrangian:
  cost_limit: 0.0
  multiplier_lr: 0.05
  initial_multiplier: 0.0
  max_multiplier: 20.0
hyperparams:
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.01
  clip_range: 0.2
  policy_kwargs:
    net_arch:
    - 256
    - 256
timesteps: 100000
seed: 0
vec: native
