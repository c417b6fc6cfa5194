# The Tier I search that chose the `quick` profile (rayso search --config
# tune_configs/search/tier1_calibration.yaml). Its question: which DTDE recipe, trained with both
# resources as the paper does, makes the resources worth their price (vision >= 10, both >= 15 on
# held-out games) within a quick budget of 12,000 games, about 8 minutes at two torch threads?
# The earlier search (tier1.yaml) optimised mean regret at 1,000 games and found no DTDE trial
# near the calibration; this one optimises the calibration itself at a budget that can reach it.
stage: tier1
profile: paper              # the paper's recipe is the base: DTDE, both resources, its networks
overrides:                  # dotted keys fixed for every trial
  tier1.games: 12000        # the quick budget searched (paper: 30,000)
  tier1.torch_threads: 1    # one CPU per trial (concurrency 2 on 2 cores)
  # Selection games are disjoint from the judging games: the Tier I report plays seeds 5e8..,
  # the sweeps' evaluation 1e9..; a search that picks on the games it is judged on overstates.
  eval.seed: 600000000
space:
  ddpg.actor_lr: {loguniform: [1.0e-4, 1.0e-3]}       # paper: 1e-4
  ddpg.critic_lr: {loguniform: [1.0e-3, 1.0e-2]}      # paper: 1e-3
  ddpg.gamma: {uniform: [0.9, 0.99]}                  # 0.95
  ddpg.tau: {loguniform: [0.005, 0.03]}               # 0.01
  ddpg.batch_size: {choice: [256, 512]}               # 256
  # The paper's critic at one update per game, or a lighter critic at two for about the same cost
  ddpg.critic_hiddens: {choice: [[512, 512, 256], [256, 256]]}
  ddpg.updates_per_step: {choice: [0.02, 0.04]}       # 1 / 2 updates per game (paper: 1)
  ddpg.exploration_noise_steps: {choice: [200000, 400000, 600000]}  # noise decay over 4k / 8k / 12k games
metric: calibration         # min(value_vision / 10, value_both / 15): >= 1 is the paper's calibration
mode: max
num_samples: 12
concurrency: 2              # trials at once (one CPU each) on 2 cores
report_every: 2000          # games between two held-out reports (ASHA's time unit)
eval_games: 1000            # held-out games per option at each report
scheduler:
  type: asha
  grace_period: 3           # reports before a trial may be stopped: 6,000 games
  reduction_factor: 2       # keep the better half at 6,000 games
search_alg: optuna
points_to_evaluate:         # tried first: the paper's recipe at this budget, then faster learning
  - {ddpg.actor_lr: 1.0e-4, ddpg.critic_lr: 1.0e-3, ddpg.gamma: 0.95, ddpg.tau: 0.01, ddpg.batch_size: 256,
     ddpg.critic_hiddens: [512, 512, 256], ddpg.updates_per_step: 0.02, ddpg.exploration_noise_steps: 600000}
  - {ddpg.actor_lr: 3.0e-4, ddpg.critic_lr: 3.0e-3, ddpg.gamma: 0.95, ddpg.tau: 0.01, ddpg.batch_size: 256,
     ddpg.critic_hiddens: [512, 512, 256], ddpg.updates_per_step: 0.02, ddpg.exploration_noise_steps: 400000}
  - {ddpg.actor_lr: 3.0e-4, ddpg.critic_lr: 3.0e-3, ddpg.gamma: 0.95, ddpg.tau: 0.01, ddpg.batch_size: 256,
     ddpg.critic_hiddens: [256, 256], ddpg.updates_per_step: 0.04, ddpg.exploration_noise_steps: 400000}
seed: 0
time_budget_s: 0
storage_path: checkpoints/search
results: results/search
