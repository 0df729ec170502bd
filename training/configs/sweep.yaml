# intermittent-mas sweep: one Ray Tune trial per (algorithm, seed, hyperparameter
# combination), each an `intermittent-mas train` run in its own process and run folder.
env: IntermittentMAS-v0          # a registered id with an entry in each algorithm's config
timesteps: 20000                 # per trial
seeds: [0, 1]
max_concurrent_trials: 2         # trials at once (each takes 1 CPU)
vec: null                        # train's --vec (null: its default for the algorithm)
algos:
  ppo:
    config: training/configs/ppo.yaml   # the base entry (default: training/configs/<algo>.yaml)
    set:                                # base settings replaced (training keys or SB3 ones)
      eval_freq: 5000
      eval_episodes: 2
      checkpoint_freq: 5000
    grid:                               # every combination of these lists is a trial
      learning_rate: [0.0003, 0.001]
