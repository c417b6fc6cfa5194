# Tier I hyperparameter search (rayso search --config tune_configs/search/tier1.yaml; make search).
# Every trial trains the `quick` Tier I profile at 1,000 games with the sampled values and reports,
# every `report_every` games, the learned workers' mean regret on `eval_games` held-out games under
# each static option. The objective is that regret averaged over the four options (a worker the
# manager switches must be good under every option); the resource values (value_<o> =
# regret_none - regret_<o>) ride along in trials.csv. ASHA stops the weak trials at 400 games.
stage: tier1                # tier1 (workers) or tier2 (manager)
profile: quick              # base profile in tune_configs/tier1.yaml
overrides:                  # dotted keys fixed for every trial
  tier1.torch_threads: 1    # one CPU per trial (concurrency 2 on 2 cores)
  # The quick profile's budget and noise schedule as this search ran them (the searched keys
  # below set the rest); tier1.yaml's quick has since become the calibration search's recipe.
  tier1.games: 1000
  tier1.checkpoint_games: 250
  ddpg.exploration_noise_steps: 40000
space:                      # dotted key -> {grid|choice: [values]} or {uniform|loguniform: [lo, hi]}
  tier1.resources: {choice: [both, random]}          # free resources while training
  # One module for all agents (3x the data per update, 1/3 of the update cost); DTDE stays the
  # default, this measures what parameter sharing buys at the quick budget.
  tier1.shared: {choice: [false, true]}
  ddpg.actor_lr: {loguniform: [1.0e-4, 3.0e-3]}
  ddpg.critic_lr: {loguniform: [3.0e-4, 1.0e-2]}
  ddpg.gamma: {uniform: [0.85, 0.99]}
  ddpg.tau: {loguniform: [0.003, 0.05]}
  ddpg.updates_per_step: {choice: [0.1, 0.2, 0.4]}   # 5 / 10 / 20 updates per game (quick: 2.5)
  ddpg.batch_size: {choice: [128, 256, 512]}
  ddpg.exploration_noise: {uniform: [0.1, 0.5]}
  # Smaller networks make an update cheaper, so a quick budget can afford more of them; the
  # paper's [512, 512, 256] critic at 10+ updates per game cannot fit 10 minutes on 2 cores.
  ddpg.critic_hiddens: {choice: [[256, 256], [128, 128], [64, 64]]}
  ddpg.actor_hiddens: {choice: [[128, 128], [64, 64]]}
metric: mean_regret         # a trial's metrics: mean_regret, regret_<option>, value_<option>
mode: min
num_samples: 40             # trials (Optuna proposes each from those before it)
concurrency: 2              # trials at once (one CPU each); the machine has 2 cores
report_every: 200           # games between two held-out reports (ASHA's time unit)
eval_games: 1000            # held-out games per option at each report (seeds from eval.seed)
scheduler:
  type: asha                # asha or none
  grace_period: 2           # reports before a trial may be stopped: 400 games
  reduction_factor: 2       # keep the better half at each rung (400, 800 games)
search_alg: optuna          # optuna (TPE) or random (Tune's random/grid)
points_to_evaluate:         # tried first (every searched key): anchors for the sampler
  # 1. today's quick profile, on the nearest grid points (2.5 -> 5 updates per game, smaller nets)
  - {tier1.resources: both, tier1.shared: false, ddpg.actor_lr: 3.0e-4, ddpg.critic_lr: 1.0e-3,
     ddpg.gamma: 0.95, ddpg.tau: 0.01, ddpg.updates_per_step: 0.1, ddpg.batch_size: 256,
     ddpg.exploration_noise: 0.3, ddpg.critic_hiddens: [256, 256], ddpg.actor_hiddens: [128, 128]}
  # 2. MADDPG's MPE recipe scaled to the range (fast lrs, small nets, big batches), random resources
  - {tier1.resources: random, tier1.shared: false, ddpg.actor_lr: 3.0e-3, ddpg.critic_lr: 1.0e-2,
     ddpg.gamma: 0.95, ddpg.tau: 0.01, ddpg.updates_per_step: 0.2, ddpg.batch_size: 512,
     ddpg.exploration_noise: 0.3, ddpg.critic_hiddens: [64, 64], ddpg.actor_hiddens: [64, 64]}
  # 3. the same with one shared module and free resources
  - {tier1.resources: both, tier1.shared: true, ddpg.actor_lr: 3.0e-3, ddpg.critic_lr: 1.0e-2,
     ddpg.gamma: 0.95, ddpg.tau: 0.01, ddpg.updates_per_step: 0.2, ddpg.batch_size: 512,
     ddpg.exploration_noise: 0.3, ddpg.critic_hiddens: [64, 64], ddpg.actor_hiddens: [64, 64]}
seed: 0                     # the search algorithm's seed
time_budget_s: 0            # > 0: end the search after this many seconds (running trials stop)
storage_path: checkpoints/search   # Tune experiments: checkpoints/search/search_<name>/
results: results/search            # trials.csv, metric_by_key.png, best.yaml: results/search/<name>/
