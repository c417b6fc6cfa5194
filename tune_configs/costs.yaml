# Fig 7-8: performance and resource usage vs the cost pair (c_v, c_c) (design.md §4).
# One Tune trial per (w, cost pair, seed); the trials are the product of the three lists below.
# Loaded by `rayso sweep` at the same profile as tune_configs/sweep.yaml.
defaults:
  # The weight ratio stays at its default along the cost axis.
  w: [1.0]
  # The paper's 11 pairs (vision cost c_v, communication cost c_c), from a 100x dearer vision
  # to a 100x dearer communication; every cost >= 0.
  cost_pairs:
    - [10.0, 0.1]
    - [0.5, 0.1]
    - [0.4, 0.1]
    - [0.3, 0.1]
    - [0.2, 0.1]
    - [0.1, 0.1]
    - [0.1, 0.2]
    - [0.1, 0.3]
    - [0.1, 0.4]
    - [0.1, 0.5]
    - [0.1, 10.0]
  # Every pair times this factor (a larger team pays for more workers, design.md §1.9); 1 = as
  # written.
  cost_scale: 1.0
  # Tier II training seeds: the paper's 3 training runs per pair (Fig 7's mean +- sd).
  seeds: [0, 1, 2]
  # Tier II overrides for this grid only, deep-merged over sweep.yaml's tier2.overrides.
  tier2: {}
  # Printed beside the trial count.
  note: "11 pairs x 3 seeds, as in the paper"

profiles:
  # The quick study uses ONE training seed per pair (11 trials instead of 33) so that
  # `make sweep` fits in 45 minutes on 2 cores; Fig 7's error bars are then the sd over the
  # 1,000 evaluation games, not over seeds (the figure's legend says which).
  quick:
    seeds: [0]             # one training run per pair (the paper: 3)
    note: "quick: 1 seed per pair instead of the paper's 3"   # printed with the trial count
  quick_maddpg: {extends: quick}   # the same grid over the quick_maddpg workers (sweep.yaml)
  quick_bf16: {extends: quick}     # the same grid, both tiers in bf16 (sweep.yaml)
  # The studies of several managers (sweep.yaml's managers_m1/m2/m3): the quick grid.
  managers_m1: {extends: quick}   # one manager
  managers_m2: {extends: quick}   # two managers
  managers_m3: {extends: quick}   # three managers
  quick_m3: {extends: quick}      # three managers over the quick study's draws
  managers_m3_all: {extends: quick}   # three managers that see the others' positions
  # The scaling studies (sweep.yaml's quick_n6, quick_n6_shared, quick_n12): the quick grid
  # with every pair at N / 3 times its price (design.md §1.9).
  quick_n6: {extends: quick, cost_scale: 2.0}          # six workers: twice the prices
  quick_n6_shared: {extends: quick, cost_scale: 2.0}   # the same, over shared workers
  quick_n12: {extends: quick, cost_scale: 4.0}         # twelve workers: four times the prices
  quick_n6_set: {extends: quick_n6}                    # the set design at N = 6 ...
  quick_n12_set: {extends: quick_n12}                  # ... at N = 12 ...
  quick_n24_set: {extends: quick, cost_scale: 8.0}     # ... and at N = 24: eight times the prices
  quick_n6_relational: {extends: quick_n6_set}         # the same over relational set workers
  quick_n12_relational: {extends: quick_n12_set}       # ... at N = 12 ...
  quick_n24_relational: {extends: quick_n24_set}       # ... and at N = 24
  quick_n6_coordinated: {extends: quick_n6_set}        # the same over the scripted coordinating workers
  quick_n6_coordinated_10k: {extends: quick_n6_set}    # ... with a manager of 10,000 games
  quick_n12_coordinated: {extends: quick_n12_set}      # ... at N = 12
  # The paper's study: 3 seeds per pair, 33 trials.
  paper: {}
  paper_maddpg: {extends: paper}   # the same grid over the paper_maddpg workers (sweep.yaml)
  paper_n6: {extends: paper, cost_scale: 2.0}   # the paper's grid at N = 6: twice the prices
