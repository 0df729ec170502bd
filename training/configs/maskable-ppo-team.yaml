# MaskablePPO with one policy shared by a team's leaders (parameter sharing): every leader a
# row of the team's native vector env (training/team_vec.py), its own observation and reward
# (its own terms and the team's), target actions masked to the targets that exist (a team
# has no spec shield). 64 missions of 2 leaders are 128 rows; random teams have 4 leader
# slots a mission (empty slots: zero observation, zero reward).
#   intermittent-mas train --algo maskable-ppo --config training/configs/maskable-ppo-team.yaml --env IntermittentMAS-RandomTeams-v0 --timesteps 1000000 --seed 0 --out runs/team-random
IntermittentMAS-RandomTeams-v0:
  policy: MlpPolicy
  n_envs: 32
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target}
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
IntermittentMAS-TwoLeaders-v0:
  policy: MlpPolicy
  n_envs: 64
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target}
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
IntermittentMAS-FourLeaders-v0:
  policy: MlpPolicy
  n_envs: 32
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target}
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
