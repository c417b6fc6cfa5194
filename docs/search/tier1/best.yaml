# best of search `tier1` (trial 5ad41ce3, 1040 games, 110 s): mean_regret 64.96, values vision +4.8 / comm +4.5 / both +6.8 on 1000 held-out games
search_tier1:
  tier1:
    torch_threads: 1
    resources: both
    shared: true
  ddpg:
    actor_lr: 0.00155
    critic_lr: 0.00354
    gamma: 0.864
    tau: 0.0399
    updates_per_step: 0.2
    batch_size: 128
    exploration_noise: 0.15
    critic_hiddens:
    - 256
    - 256
    actor_hiddens:
    - 128
    - 128
