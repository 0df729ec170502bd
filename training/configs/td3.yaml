# TD3 with velocity set-points (continuous actions).
IntermittentMAS-v0:
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: velocity}
  learning_rate: 0.001
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  policy_kwargs: {net_arch: [256, 256]}
  eval_freq: 10000
  eval_episodes: 10
  checkpoint_freq: 10000
