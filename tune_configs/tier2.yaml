# Tier II: the DQN resource manager over the frozen Tier I workers (design.md §1, §3, §4).
# `defaults` is the full config; each profile deep-merges over it. Loaded by
# rayso.tier2.Tier2Config.load(profile, path, overrides); unknown keys are errors.
defaults:
  env:
    num_agents: 3          # workers N (must match the Tier I checkpoint)
    num_landmarks: 3       # landmarks L (must match the Tier I checkpoint)
    arena: 1.0             # start square half-width (must match the Tier I checkpoint)
    max_steps: 50          # steps per game, no early termination
    base_vision: 0.8       # vision range without the vision resource
    boosted_vision: 1.2    # vision range while vision is granted
    vision_cost: 0.2       # c_v: cost per step of granting vision
    comm_cost: 0.1         # c_c: cost per step of granting communication
    weight: 1.0            # w: manager reward = -(sum regret + w * cost)
    reward: nearest        # worker regret: nearest landmark distance + collisions (paper)
    resource: none         # unused in Tier II: the manager sets every step's option
  tier2:
    games: 30000           # training budget in 50-step games (the paper's 30,000 epochs)
    num_envs: 64           # worlds stepped together by the vector env (one batched worker forward)
    seed: 0                # the manager's seed: initial weights, exploration, replay, worlds (below 10**9)
    workers_seed: 0        # only for workers = random_init (tests, smoke runs)
    groups: null           # several managers (design.md §3.2): a partition of the workers, one
                           # manager per group, e.g. [[0, 1], [2]]; null = one of all workers (paper)
    observe: group         # what a manager sees: its group only, or `all` (and the others' positions)
    manager_reward: team   # each manager's reward: the team's, or its `group`'s regret and cost
    manager_sharing: independent  # one Q-network per manager, or one `shared` (index in its input)
  dqn:
    hiddens: [256, 128]    # Q network (paper), ReLU, linear output per option
    encoder: mlp           # the Q network's input: `mlp`, one MLP over the workers' concatenated
                           # views (paper), or `set`, the hiddens over each worker's view averaged
                           # over the workers (the same Q for every order of the workers)
    pool: mean             # with `set`: how the workers' embeddings are pooled, `mean`, or
                           # `mean_max`, the mean beside the per-feature max (the head reads twice
                           # the width): a max keeps the one worker a mean over many dilutes
    head_hiddens: []       # hidden layers between the encoder (the average, with `set`) and the output
    reward_scale: team     # what the learner is paid: the team's reward (paper), or `per_worker`,
                           # divided by N (its scale does not grow with N); scores are unchanged
    lr: 1.0e-4             # Adam learning rate (paper)
    gamma: 0.95            # discount; a 50-step game, ~20-step horizon
    epsilon_start: 1.0     # epsilon-greedy start (paper)
    epsilon_floor: 0.02    # epsilon floor after the decay
    epsilon_games: 10000   # games over which epsilon decays linearly to the floor
    target_update_steps: 2000  # sampled env steps between target-network updates, checked at every
                               # gradient update (a round's updates are stamped evenly over its steps)
    tau: 1.0               # 1.0 = hard target copy
    buffer_size: 100000    # replay capacity in transitions
    batch_size: 256        # transitions per gradient step
    learning_starts: 3200  # transitions sampled before the first update
    training_intensity: 8.0  # transitions replayed per transition sampled
    double_q: true         # double DQN target
    dueling: false         # dueling heads
    n_step: 1              # n-step returns
    grad_clip: 10.0        # gradient-norm clip
    precision: fp32        # the stacked update's hidden matmuls: fp32, bf16 (Q outputs, targets,
                           # losses, target copies and Adam stay fp32) or auto (bf16 only with
                           # native bf16 matmul and bf16_validated); fp32 until design.md §2.6 holds
    bf16_validated: false  # true once >= 5 draws at each precision meet design.md §2.6's margins
  eval:
    games: 1000            # held-out games per manager (design.md §4)
    seed: 1000000000       # first evaluation world seed; games use seed .. seed + games - 1
profiles:
  quick:                   # ~1 minute on 2 cores; what the sweeps run per trial
    tier2:
      games: 3000          # a tenth of the paper's budget
    dqn:
      lr: 5.0e-4           # faster than the paper's 1e-4 for the short budget
      epsilon_games: 1500  # explore over the first half
      target_update_steps: 1000  # more frequent target copies for the short budget
      buffer_size: 50000   # ~1000 games of replay
  quick_bf16:              # the quick manager with the stacked update's hidden matmuls in bf16
    extends: quick         # (dqn.precision; design.md §2.6): the precision validation's other arm
    dqn: {precision: bf16} # the stacked update's hidden matmuls in bf16
  quick_n6:                # the quick manager over tier1.yaml's quick_n6 workers (N = L = 6), at
    extends: quick         # twice the paper's prices: a grant reaches twice the workers
    env:                   # (design.md §1.9)
      num_agents: 6        # the workers' world (must match their checkpoint)
      num_landmarks: 6     # (must match their checkpoint)
      arena: 1.41421356    # sqrt(6 / 3): the paper's density (must match their checkpoint)
      vision_cost: 0.4     # 2 x the paper's 0.2
      comm_cost: 0.2       # 2 x the paper's 0.1
  quick_n12:               # the quick manager over tier1.yaml's quick_n12 workers (N = L = 12)
    extends: quick         # at four times the paper's prices (design.md §1.9)
    env:                   # the workers' world and its prices
      num_agents: 12       # the workers' world (must match their checkpoint)
      num_landmarks: 12    # (must match their checkpoint)
      arena: 2.0           # sqrt(12 / 3): the paper's density (must match their checkpoint)
      vision_cost: 0.8     # 4 x the paper's 0.2
      comm_cost: 0.4       # 4 x the paper's 0.1
  # The scaling design (design.md §3.3): a manager that reads its workers as a set, paid per
  # worker, over tier1.yaml's quick_n*_set workers, at N / 3 times the paper's prices.
  quick_n6_set:            # N = 6
    extends: quick_n6      # the quick_n6 world and prices ...
    dqn: {encoder: set, head_hiddens: [128], reward_scale: per_worker}   # ... and the set manager
  quick_n12_set:           # N = 12
    extends: quick_n12     # the quick_n12 world and prices ...
    dqn: {encoder: set, head_hiddens: [128], reward_scale: per_worker}   # ... and the set manager
  quick_n6_set_10k:        # the N = 6 set manager at 10,000 games, a third of the paper's budget:
    extends: quick_n6_set  # over the scripted coordinating workers (w = 1, one seed each) 3,000
    tier2: {games: 10000}  # games leave it behind always-both by 4.4 [2.3, 6.4], 10,000 put it
    dqn: {epsilon_games: 5000}   # ahead by 5.1 and 6.5 (two seeds), 30,000 by 9.1 (docs/scaling.md)
  quick_n12_set_10k:       # the same at N = 12
    extends: quick_n12_set # the N = 12 set manager ...
    tier2: {games: 10000}  # ... at 10,000 games
    dqn: {epsilon_games: 5000}   # ... exploring over the first half
  quick_n12_set_10k_n3:    # the N = 12 set manager at 10,000 games with 3-step returns; over the
    extends: quick_n12_set_10k   # coordinating worker (w = 1, one seed each) learned - always-both
    dqn: {n_step: 3}       # is +2.86 at n = 3, +6.21 at 1, +10.62 at 5 (docs/scaling.md)
  quick_n12_set_10k_max:   # the N = 12 set manager at 10,000 games pooling [mean, max] over its
    extends: quick_n12_set_10k   # workers; learned - always-both +2.79 at seed 0, +19.86 at seed 1
    dqn: {pool: mean_max}  # (docs/scaling.md): one worker short of sight is not averaged away
  quick_n12_set_10k_n5:    # the same with 5-step returns
    extends: quick_n12_set_10k   # the N = 12 set manager at 10,000 games ...
    dqn: {n_step: 5}       # ... whose targets look five steps ahead
  quick_n24_set:           # N = 24
    extends: quick_n12_set # the set manager ...
    env:                   # ... in the quick_n24_set workers' world
      num_agents: 24       # (must match their checkpoint)
      num_landmarks: 24    # (must match their checkpoint)
      arena: 2.82842712    # sqrt(24 / 3): the paper's density
      vision_cost: 1.6     # 8 x the paper's 0.2
      comm_cost: 0.8       # 8 x the paper's 0.1
  quick_m2:                # two managers (design.md §3.2): one for workers 0 and 1, one for
    extends: quick         # worker 2, each seeing its group only and paid the team's reward
    tier2: {groups: [[0, 1], [2]]}   # the partition: a list of worker-index lists
  quick_m3:                # three managers, one per worker, each seeing its own worker only
    extends: quick         # and paid the team's reward
    tier2: {groups: [[0], [1], [2]]}   # the partition: a list of worker-index lists
  quick_m3_all:            # three managers, each also seeing where the other workers are
    extends: quick_m3      # (its own worker's view plus the others' positions)
    tier2: {observe: all}  # its group's view and every other worker's position
  paper:                   # the paper's scale
    tier2:
      games: 30000         # the paper's 30,000 one-game epochs
  paper_n6:                # the paper's MLP manager at 30,000 games over tier1.yaml's paper_n6
    extends: paper         # workers, at twice the paper's prices (design.md §1.9)
    env:                   # the workers' world and its prices
      num_agents: 6        # (must match their checkpoint)
      num_landmarks: 6     # (must match their checkpoint)
      arena: 1.41421356    # sqrt(6 / 3) (must match their checkpoint)
      vision_cost: 0.4     # 2 x the paper's 0.2
      comm_cost: 0.2       # 2 x the paper's 0.1
  paper_n6_set:            # the scaling design's set manager at the paper's budget and recipe
    extends: paper_n6      # (30,000 games, its learning rate and exploration) in the N = 6 world
    dqn: {encoder: set, head_hiddens: [128], reward_scale: per_worker}   # ... the set manager
  paper_n12_set:           # the same at N = 12
    extends: paper_n6_set  # the set manager at the paper's budget and recipe ...
    env:                   # ... in the N = 12 world and its prices
      num_agents: 12       # (must match their checkpoint)
      num_landmarks: 12    # (must match their checkpoint)
      arena: 2.0           # sqrt(12 / 3) (must match their checkpoint)
      vision_cost: 0.8     # 4 x the paper's 0.2
      comm_cost: 0.4       # 4 x the paper's 0.1
