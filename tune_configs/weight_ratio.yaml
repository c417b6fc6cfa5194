# Fig 5-6: performance and option usage vs the weight ratio w (design.md §4).
# One Tune trial per (w, cost pair, seed): a Tier II manager trained over the shared Tier I
# checkpoint, then the learned and the random manager evaluated on held-out games.
# Loaded by `rayso sweep` at the same profile as tune_configs/sweep.yaml.
defaults:
  # Weight ratios w in the manager's loss regret + w * cost: 11 values log-spaced from 0.01 to
  # 100, both ends included (the paper's exact values are not recoverable from its text).
  # 10**0 = 1 is the 6th value, the default setting that Figs 3-4 reuse.
  # Give either `w_logspace: [start, stop, num]` or an explicit list `w: [...]`; every w > 0.
  w_logspace: [0.01, 100.0, 11]
  # Resource cost pairs (c_v, c_c); along the w axis they stay at the design.md §1 defaults.
  cost_pairs:
    - [0.2, 0.1]
  # Every pair times this factor (a larger team pays for more workers, design.md §1.9); 1 = as
  # written.
  cost_scale: 1.0
  # Tier II training seeds; each one is a separate trial. One run per w, as in the paper's Fig 5.
  seeds: [0]
  # Tier II overrides for this grid only, deep-merged over sweep.yaml's tier2.overrides.
  tier2: {}
  # Printed beside the trial count.
  note: "11 w x 1 seed"

profiles:
  # The quick study: the same 11 trials, with the quick Tier II budget set in sweep.yaml.
  quick: {}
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
  # Joint learning (sweep.yaml's joint_quick): its manager's one setting, w = 1.
  joint_quick: {extends: quick, w_logspace: null, w: [1.0], note: "w = 1, the joint manager's setting"}
  # The paper's study.
  paper: {}
  paper_maddpg: {extends: paper}   # the same grid over the paper_maddpg workers (sweep.yaml)
  paper_n6: {extends: paper, cost_scale: 2.0}   # the paper's grid at N = 6: twice the prices
