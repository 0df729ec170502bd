# maskable-ppo-team.yaml's random teams, warm-started by cloning the team's earliest-deadline
# heuristic (imitation:, training/team_imitation.py; docs/design.md 3.36): 3 rounds (the
# teacher flies, then twice the learner, DAgger), then MaskablePPO fine-tunes. The clone
# learned raw observations, so VecNormalize is off. The run folder keeps the clone
# (model_bc.zip, model_bc.safetensors) beside the fine-tuned model.
#   intermittent-mas train --algo maskable-ppo --config training/configs/maskable-ppo-team-imitation.yaml --env IntermittentMAS-RandomTeams-v0 --timesteps 1000000 --seed 0 --out runs/team-imitation
# The same warm start on the paper-1-two-leaders preset alone (its clone: model_bc.zip):
#   intermittent-mas train --algo maskable-ppo --config training/configs/maskable-ppo-team-imitation.yaml --env IntermittentMAS-TwoLeaders-v0 --timesteps 1 --seed 0 --out runs/team-imitation-paper-1
IntermittentMAS-RandomTeams-v0:
  policy: MlpPolicy
  n_envs: 32
  normalize: false
  env_kwargs: {action_type: target}
  imitation: {n_envs: 32, steps: 256, rounds: 3, epochs: 30}
  n_steps: 32
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0001
  ent_coef: 0.0
  clip_range: 0.1
  policy_kwargs: {net_arch: [256, 256]}
  eval_freq: 100000
  eval_episodes: 10
  checkpoint_freq: 200000
IntermittentMAS-TwoLeaders-v0:
  policy: MlpPolicy
  n_envs: 64
  normalize: false
  env_kwargs: {action_type: target}
  imitation: {n_envs: 32, steps: 256, rounds: 3, epochs: 30}
  n_steps: 32
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0001
  ent_coef: 0.0
  clip_range: 0.1
  policy_kwargs: {net_arch: [256, 256]}
  eval_freq: 100000
  eval_episodes: 10
  checkpoint_freq: 200000
