algo: ppo
env_id: IntermittentMAS-v0
env_kwargs:
  scenario: paper-1
  action_type: velocity
imitation:
  samples: 20888
  bc_loss_first: 2.8998577350225205
  bc_loss_last: 2.3094626641341423
  dagger_rounds: 3
  dagger_beta: 0.5
  finetune_timesteps: 100000
  failed: []
