# maskable-ppo-team.yaml's random teams with the duty masks (target_masks: duties): each
# leader's targets also skip the followers its duties rule out by an estimate (in the
# feedback region, flown to by a teammate, in their lockout at its arrival, or leaving no
# time to recharge; docs/design.md 3.35). A heuristic mask, not a shield.
#   intermittent-mas train --algo maskable-ppo --config training/configs/maskable-ppo-team-duties.yaml --env IntermittentMAS-RandomTeams-v0 --timesteps 1000000 --seed 0 --out runs/team-duties
IntermittentMAS-RandomTeams-v0:
  policy: MlpPolicy
  n_envs: 32
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_type: target, target_masks: duties}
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
