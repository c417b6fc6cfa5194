# best of search `tier1_calibration` (trial 71f3ab82, 12000 games, 940 s): calibration 1.17, values vision +11.7 / comm +6.7 / both +24.5 on 1000 held-out games
search_tier1_calibration:
  tier1:
    games: 12000
    torch_threads: 1
  eval:
    seed: 600000000
  ddpg:
    actor_lr: 0.0001
    critic_lr: 0.001
    gamma: 0.95
    tau: 0.01
    batch_size: 256
    critic_hiddens:
    - 512
    - 512
    - 256
    updates_per_step: 0.02
    exploration_noise_steps: 600000
