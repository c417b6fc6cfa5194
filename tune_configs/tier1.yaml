# Tier I: independent DDPG workers (design.md §2), trained with RLlib's multi-agent API and then frozen.
# `defaults` is the full config; each profile below is deep-merged over it.
# Run: `rayso train-workers --profile quick` (or `paper`); output: checkpoints/<profile>/tier1/.
defaults:
  env:                      # the SoS cooperative-navigation world (design.md §1; rayso/env/config.py)
    num_agents: 3           # workers N
    num_landmarks: 3        # landmarks L
    arena: 1.0              # half-width of the square agents and landmarks start in (MPE: 1)
    max_steps: 50           # steps per game, no early termination
    base_vision: 0.8        # vision range without the vision resource
    boosted_vision: 1.2     # vision range while the vision resource is granted
    vision_cost: 0.2        # c_v per step (only the manager pays it; Tier I resources are free)
    comm_cost: 0.1          # c_c per step
    weight: 1.0             # w in regret + w * cost (unused in Tier I)
    reward: nearest         # worker regret: `nearest` (paper) or `coverage` (MPE's form)
    resource: both          # overridden by tier1.resources while training
  tier1:
    mode: two_tier          # `two_tier` (paper): workers alone, then a manager over them frozen;
                            # `joint`: workers and a learning manager in one run (design.md §3.4);
                            # `coordinated` / `greedy`: nothing trains, the workers are that
                            # scripted policy (design.md §7), for studies of the manager alone
    resources: both         # resources while training: `both` (paper, free) or `random` per step
                            # (unused with mode joint: the learning manager grants them)
    shared: false           # true: all agents share one DDPG module (for large N); false: DTDE
    games: 30000            # training games of max_steps steps each (paper: 30,000 epochs)
    num_envs: 8             # envs per env runner, stepped in lockstep
    num_env_runners: 0      # 0: sample in the learner's process (best on 2 cores)
    torch_threads: 0        # torch threads (and CPUs reserved) of the learner's process; 0: auto,
                            # the cores left idle at the start (2 when Tier I runs alone here)
    checkpoint_games: 2000  # a Tune checkpoint every this many games; a rerun resumes from the latest
    seed: 0                 # training seed (evaluation seeds are disjoint, see eval.seed)
  ddpg:                     # rayso/algorithms/ddpg/ddpg.py documents each
    actor_hiddens: [256, 128]          # paper
    critic_hiddens: [512, 512, 256]    # paper
    encoder: mlp                       # `mlp`: the networks read the observation as one vector
                                       # (paper); `set`: the agent's own state beside the landmarks
                                       # and agents in view as two sets, invariant to their order
                                       # (design.md §2.7); decentralised critics only
    entity_hiddens: [64]               # `set`: the layers each entity passes before the means
    entity_pool: mean                  # `set`: each set pooled by its `mean` over the entities in
                                       # view, or `mean_max`: the mean beside the per-feature max
    entity_features: position          # `set`: each entity's relative `position` (and its kind), or
                                       # `relational`: also its distance to the agent and to the
                                       # nearest entity in view of the other kind (design.md §2.7)
    actor_lr: 1.0e-4                   # paper
    critic_lr: 1.0e-3                  # paper
    gamma: 0.95                        # MADDPG's MPE value
    tau: 0.01                          # Polyak rate of the target networks
    batch_size: 256                    # transitions per module per update
    buffer_size: 1000000               # replay capacity (env steps)
    updates_per_step: 0.02             # gradient updates per sampled env step (1/50: one update per
                                       # 50-step game, i.e. "30,000 epochs of one game")
    learning_starts: 2500              # env steps before the first update
    initial_random_steps: 2500         # env steps of uniform random actions first
    noise_type: gaussian               # `gaussian` or `ou` (Ornstein-Uhlenbeck)
    exploration_noise: 0.3             # initial noise std (action units, actions in [-1, 1])
    final_exploration_noise: 0.05      # noise std after exploration_noise_steps
    exploration_noise_steps: 1000000   # env steps of linear noise decay
    fast_path: true                    # flat transition replay + all workers in one stacked
                                       # update (same maths); false: RLlib's episode replay,
                                       # connectors and one update per worker
    centralised_critic: false          # true: MADDPG's critic (all workers' observations and
                                       # actions) while training; the actors, and so execution,
                                       # stay decentralised. false: the paper's DTDE
    precision: fp32                    # the stacked update's hidden matmuls: fp32, bf16 (targets,
                                       # losses, output layers, target updates and Adam stay fp32),
                                       # or auto (bf16 only with native bf16 matmul and
                                       # bf16_validated); fp32 until bf16 meets design.md §2.6
    bf16_validated: false              # true once >= 5 draws at each precision meet design.md
                                       # §2.6's margins for this recipe (read by `auto` only)
  eval:
    games: 1000             # held-out greedy games for the Tier I report and its resource-value table
    seed: 500000000         # first held-out seed (>= 500,000,000: never a training seed)
profiles:
  quick:                    # the paper's recipe (DTDE, both resources, its networks, learning rates
                            # and one update per game) at 12,000 of its 30,000 games, with the
                            # noise decayed over those 12,000: the best of the Tier I calibration
                            # search (docs/search/tier1_calibration/), vision +11.7, both +24.5 on
                            # its selection games. About 8 minutes at two torch threads
    tier1:
      games: 12000          # 40% of the paper's budget; at 10,000 the search's trial valued vision 9.5
      checkpoint_games: 2000
    ddpg:
      exploration_noise_steps: 600000  # noise 0.3 -> 0.05 over the 12,000 games (paper: 1e6 steps)
  quick_bf16:               # the quick recipe with the stacked update's hidden matmuls in bf16
    extends: quick          # (ddpg.precision; design.md §2.6): the precision validation's other arm
    ddpg: {precision: bf16}  # the stacked update's hidden matmuls in bf16
  quick_n6:                 # N = L = 6: the quick recipe in a world of six workers and six
    extends: quick          # landmarks (the paper's three, doubled), for the scaling studies
    env:                    # (design.md §1.9). At MPE's square (arena 1) these workers valued
      num_agents: 6         # vision at -10.8 [-12.2, -9.5]: six agents crowd a square made for
      num_landmarks: 6      # three. The arena keeps the paper's density instead:
      arena: 1.41421356     # sqrt(N / 3) = sqrt(2)
  quick_n6_shared:          # quick_n6 with one DDPG module shared by the six workers (each
    extends: quick_n6       # worker's own observation in, its own action out; DTDE still)
    tier1: {shared: true}   # one module, each worker's own observation in
  quick_n12:                # N = L = 12 at the paper's density (arena sqrt(12 / 3) = 2), the
    extends: quick          # quick recipe with one shared module: twelve independent DDPG
    env:                    # workers would cost twelve updates per game on two cores
      num_agents: 12        # twelve workers ...
      num_landmarks: 12     # ... and twelve landmarks
      arena: 2.0            # sqrt(N / 3) = 2
    tier1: {shared: true}   # one module for all twelve
  # The scaling design (design.md §2.7): one shared module that reads the landmarks and agents
  # in view as sets, at the paper's density (arena sqrt(N / 3)).
  quick_n6_set:             # N = L = 6
    extends: quick_n6_shared   # six workers sharing one module ...
    ddpg: {encoder: set}    # ... that reads what it sees as sets
  quick_n12_set:            # N = L = 12
    extends: quick_n12      # twelve workers sharing one module ...
    ddpg: {encoder: set}    # ... that reads what it sees as sets
  quick_n24_set:            # N = L = 24
    extends: quick_n12_set  # the same module ...
    env:                    # ... in a world of
      num_agents: 24        # twenty-four workers ...
      num_landmarks: 24     # ... and twenty-four landmarks
      arena: 2.82842712     # sqrt(24 / 3)
  # The same shared set module with each entity's relations to the others in view
  # (ddpg.entity_features, design.md §2.7). Measured at N = 6 (means over three draws, 1,000
  # held-out games; docs/results/quick_n6_relational_draws3/): regret none / vision / comm / both
  # 86.4 / 79.2 / 85.3 / 83.3, against 109.9 / 110.9 / 103.6 / 109.6 for the positions alone
  # (quick_n6_set_draws3) and 114.7 / 81.0 / 112.9 / 68.7 for the scripted coordinating worker.
  quick_n6_relational:      # N = L = 6
    extends: quick_n6_set   # the N = 6 set module ...
    ddpg: {entity_features: relational}   # ... whose entities carry their relations
  quick_n12_relational:     # N = L = 12
    extends: quick_n12_set  # the N = 12 set module ...
    ddpg: {entity_features: relational}   # ... whose entities carry their relations
  quick_n24_relational:     # N = L = 24
    extends: quick_n24_set  # the N = 24 set module ...
    ddpg: {entity_features: relational}   # ... whose entities carry their relations
  # The scripted coordinating worker (design.md §7) in the N = 6 and 12 worlds: to it every
  # resource but communication is worth its N/3-scaled price. Studies over it measure the
  # manager alone, over workers that turn a grant into lower regret.
  quick_n6_coordinated:     # N = L = 6
    extends: quick_n6_relational   # the N = 6 world ...
    tier1: {mode: coordinated}     # ... and its scripted coordinating workers, untrained
  quick_n12_coordinated:    # N = L = 12
    extends: quick_n12_relational  # the N = 12 world ...
    tier1: {mode: coordinated}     # ... and its scripted coordinating workers, untrained
  quick_maddpg:             # the earlier quick recipe with MADDPG's centralised critic
                            # (ddpg.centralised_critic): training reads all workers' (o, a);
                            # execution stays decentralised. Measured (1,000 held-out games, one
                            # run): 70.3 / 59.3 / 61.4 / 46.1, vision +11.0, comm +8.9, both +24.1
                            # (docs/results/quick_maddpg/; the same recipe's DTDE workers got
                            # +6.3 / +4.3 / +14.7)
    tier1:
      games: 3000
      checkpoint_games: 500
      torch_threads: 1      # the small nets below run faster on one thread
    ddpg:
      centralised_critic: true
      actor_hiddens: [64, 64]          # small nets (paper: [256, 128] / [512, 512, 256]) and
      critic_hiddens: [64, 64]         # fast learning rates (MADDPG's MPE recipe scaled down;
      actor_lr: 3.0e-3                 # docs/search/tier1/, a6aec199)
      critic_lr: 1.0e-2
      batch_size: 512
      updates_per_step: 0.2            # 10 updates per game
      exploration_noise_steps: 120000  # decay over the first 2,400 of the 3,000 games
  paper:                    # paper scale: 30,000 games, the paper's networks and learning rates.
                            # Unchanged: the search (docs/search/tier1/) covered the quick budget
                            # only. Measured (1,000 held-out games): 66.2 / 56.1 / 59.3 /
                            # 42.8, i.e. vision +10.1, both +23.4: the paper's calibration
    tier1: {games: 30000}
  paper_maddpg:             # `paper` with MADDPG's centralised critic (target:
    extends: paper          # regret(both) <= 35, which the paper's DTDE misses at 46.8 on the
    ddpg:                   # published run): training reads all workers' (o, a); execution stays
      centralised_critic: true  # decentralised.
      updates_per_step: 0.04    # 2 updates per game (paper: 1). Measured, one run each, 1,000 held-out
                            # games, 95% CI over games: at 1 update per game 61.1 / 49.5 / 51.2 /
                            # 35.6 [34.5, 36.7] (not decidable against 35); at 2, 62.2 / 45.5 / 52.4 /
                            # 31.9 [30.9, 33.0], vision +16.7 [15.6, 17.9], both +30.3 [28.9, 31.7];
                            # 4,984 s of training at 2 torch threads alone on 2 cores (docs/search/tier1/)
  paper_n6:                 # the paper's "current form" at N = L = 6: six independent DDPG
    extends: paper          # workers, the paper's networks and 30,000 games, at the paper's
    env:                    # density (the control of the scaling design, design.md §1.9)
      num_agents: 6         # six workers ...
      num_landmarks: 6      # ... and six landmarks
      arena: 1.41421356     # sqrt(6 / 3)
  joint_quick:              # the quick recipe learning jointly with its manager (design.md §3.4):
    extends: quick          # the workers and the quick manager (tier2.yaml) in one run of the quick
    tier1: {mode: joint}    # study's 12,000 + 3,000 games, each learner at its own update count
