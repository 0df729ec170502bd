algo: maskable-ppo
env_id: IntermittentMAS-v0
env_kwargs:
  scenario: paper-1
  action_type: target
  shield: true
observation_layout: 1
imitation:
  samples: 1688
  bc_loss_first: 3.2819064458211265
  bc_loss_last: 0.22588108542939306
  dagger_rounds: 3
  dagger_beta: 0.5
  finetune_timesteps: 100000
  failed: []
