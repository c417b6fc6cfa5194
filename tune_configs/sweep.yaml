# `rayso sweep` / `make sweep`: the whole study (design.md §4).
#   Tier I (once, if its checkpoint is missing) -> one Tune experiment per grid (one trial per
#   setting and seed: Tier II training + held-out evaluation) -> the Fig 3-4 evaluation of all
#   six managers at the default setting -> results/<profile>/{summary,option_by_step,games,steps}.csv
#   -> figures (Figs 3-8) -> heuristics report.
# The grids live in tune_configs/<grid>.yaml and are loaded at the same profile as this file.
defaults:
  # Grids to run, in order: tune_configs/<name>.yaml. `--grids` picks a subset.
  grids: [weight_ratio, costs]
  # Aggregated CSVs, figures and the report go to <results>/<profile>/.
  results: results
  # Tier I checkpoints and Tune's experiments go under <checkpoints>/<profile>/.
  checkpoints: checkpoints

  tier1:                 # the workers, shared by every trial
    # Profile of tune_configs/tier1.yaml trained when the Tier I checkpoint is missing.
    profile: quick
    # Tier I checkpoint folder (holding workers.json); null = <checkpoints>/<profile>/tier1.
    # Every trial of every grid uses this one checkpoint: Tier I is trained once, not per trial.
    workers: null
    # Deep-merged over that profile (same keys as tier1.yaml), e.g. a smaller budget for a test.
    # Part of what a checkpoint in the default folder is checked against.
    overrides: {}
    # Training draws of the study (`--draws` overrides; design.md §8.2). A draw is one Tier I
    # training seed with its own Tier II seeds; every draw plays the same held-out games. 1 = the
    # study itself (draw 0: the Tier I profile's seed). K > 1 also runs draws 1..K-1, each as
    # `<profile>_draw<k>` (workers at the profile's seed + k, Tier II seeds derived from k), trains
    # their missing workers at once, and writes the study of all draws, judged across them, to
    # <results>/<profile>_draws<K>/.
    draws: 1
    # Another profile of this file whose workers the study plays over, draw by draw (its
    # <checkpoints>/<profile>[_draw<k>]/tier1, trained there when missing); null = its own.
    # That profile must train the same workers (tier1.profile and overrides). For a study of
    # other managers over the same training draws, paired with that profile's by `rayso compare`.
    workers_of: null

  tier2:                 # the manager each trial trains
    # Profile of tune_configs/tier2.yaml that every trial trains with; the trial's w, costs and
    # seed are set on top of it.
    profile: quick
    # Deep-merged over that profile (same keys as tier2.yaml), e.g. smaller budgets for a test.
    overrides: {}

  eval:                  # held-out evaluation (trials and Figs 3-4)
    # Held-out games per manager, in every trial and in the Fig 3-4 evaluation (design.md §4: 1,000).
    games: 1000
    # First held-out game seed, >= 10**9 (training worlds draw seeds below it); null = the
    # held-out seed of the Tier II config.
    seed: null
    # Managers of the Fig 3-4 evaluation at the default setting (the trials evaluate learned and
    # random only).
    managers: [learned, always_none, always_vision, always_comm, always_both, random]
    # Figs 3-4 reuse the learned manager of this grid's trial at the default setting (w and
    # costs of the Tier II config, first seed); without such a trial a dedicated manager is
    # trained for them.
    default_grid: weight_ratio

  ray:                   # the local Ray the sweep starts, or the cluster it joins
    # CPUs of the local Ray the sweep starts (ignored on an existing cluster): 2, a small machine.
    num_cpus: 2
    # The dashboard listens on loopback only; its URL is printed first thing.
    dashboard_host: 127.0.0.1
    dashboard_port: 8265   # taken already (another Ray)? the OS picks a free one; the URL says which
    # Seconds to wait for an existing cluster (RAY_ADDRESS / --address) before giving up.
    connect_timeout_s: 5.0

  tune:                  # Tune's experiment per grid: storage, resources, retries
    # Where Tune keeps its experiments (a shared filesystem or a URI such as s3://bucket/path on
    # a cluster); null = <checkpoints>/<profile>/sweep. `--storage-path` overrides it.
    storage_path: null
    # Experiment name prefix; null = the profile. The full name adds the grid and a hash of what
    # the trials compute, so a rerun of the same config resumes and a changed one starts afresh.
    name: null
    # CPUs requested by each trial (its Tier II training runs inside the trial). With 1, trials
    # fit a 2-CPU machine and spread one per CPU over a cluster.
    cpus_per_trial: 1
    # Trials (bundles) run at the same time: 2, one per core of a 2-core machine (two at once
    # finish in about half the time of one after the other). null = as many as the cluster's
    # CPUs allow.
    max_concurrent_trials: 2
    # Tune retries a failed trial this many times (FailureConfig.max_failures) before it is
    # marked errored; the sweep still aggregates every other trial.
    max_failures: 2
    # Tune's own console output: 0 none (rayso prints one progress line per finished trial with
    # an ETA), 1 its status table and each trial's config, 2 every result. `--verbose` raises it
    # to at least 1 (and shows RLlib's config of the Tier I run).
    verbose: 0
    # Grid settings trained together in one Tune trial, as one stacked population (design.md
    # §3.1): their Q-networks update in one batched step and their worlds share one worker
    # forward. 1 = one setting per trial (the same engine at K = 1). A grid is cut into the fewest bundles of
    # at most this many settings, as even as they come. 6: `make bench` puts a paper trial's
    # cost per setting at 0.59-0.61 of a one-setting trial for any K from 4 to 11, and 6 cuts
    # the grids of 11 and 33 settings into 2 and 6 bundles, which 2 at a time finish together.
    bundle_size: 6
    # While a trial trains, it saves its run's whole state (replays, networks, Adam, exploration
    # streams, worlds) in a Tune checkpoint at the first iteration this many seconds after it
    # began or last saved; a trial stopped (a session's end, a lost node) and resumed continues
    # from there, bit for bit the run never stopped. null = never: a trial cut short starts again
    # from its first game. 900: a save or two in a paper-budget or N = 24 trial, at most one in a
    # quick one; a save writes the replays (N = 6: 0.03 GB a setting, N = 24: 0.48 GB).
    checkpoint_every_s: 900
    # Fault injection for tests: {trial id: n} makes the first n attempts of that trial raise.
    fail_attempts: {}
    # Fault injection for tests: {trial or bundle id: n} makes the first n attempts of it SIGKILL
    # their own process right after saving the trained managers.
    kill_attempts: {}
    # Fault injection for tests: {trial or bundle id: n} makes the first n attempts of it SIGKILL
    # their own process right after their first checkpoint of a run's state (checkpoint_every_s).
    kill_in_training: {}

profiles:
  # `make sweep`: the `quick` profiles of tier1.yaml and tier2.yaml (Tier II: 3,000 training games
  # per trial instead of the paper's 30,000) and one seed per cost pair (costs.yaml); 22 trials,
  # 1,000 held-out games each, as in the paper; at 5 training draws, judged across them
  # (results/quick_draws5/; `--draws 1` is one draw, results/quick/).
  quick:
    tier1: {draws: 5}                # five training draws, judged across them
  # The quick study over workers trained with MADDPG's centralised critic (tier1.yaml's
  # quick_maddpg): the same 22 trials; results/quick_maddpg/, checkpoints/quick_maddpg/.
  quick_maddpg:
    extends: quick                   # everything of `quick` (a profile may extend another) ...
    tier1: {profile: quick_maddpg}   # ... but the workers of tier1.yaml's quick_maddpg
  # The paper: paper-scale Tier I and Tier II, 3 seeds per cost pair.
  paper:
    tier1: {profile: paper}          # paper-scale workers (30,000 games)
    tier2: {profile: paper}          # paper-scale managers (30,000 games per trial)
    ray: {num_cpus: null}            # every CPU of the machine
  # The quick study with both tiers' stacked updates in bf16 (design.md §2.6): with `quick` at the
  # same draws, the precision validation (`--draws 5` each; docs/performance.md).
  quick_bf16:
    extends: quick                   # the quick study (five draws) ...
    tier1: {profile: quick_bf16}     # ... over tier1.yaml's bf16 workers
    tier2: {profile: quick_bf16}     # ... with tier2.yaml's bf16 manager
  # Several managers (design.md §3.2) over the published quick workers: the quick study with
  # one manager (M = 1), two (workers 0 and 1, and worker 2) and three (one per worker), each
  # seeing its own group and paid the team's reward, all on the same held-out games, so that
  # `rayso compare` pairs them game by game (docs/studies.md).
  managers_m1:                       # one manager: the paper's
    extends: quick                   # the quick study ...
    tier1: {workers: docs/results/quick/workers, draws: 1}   # ... over the published quick workers
  managers_m2:                       # two managers
    extends: managers_m1             # the same, with ...
    tier2: {profile: quick_m2}       # ... tier2.yaml's two managers
  managers_m3:                       # three managers
    extends: managers_m1             # the same, with ...
    tier2: {profile: quick_m3}       # ... tier2.yaml's three managers
  managers_m3_all:                   # three managers that also see where the others are
    extends: managers_m1             # the same, with ...
    tier2: {profile: quick_m3_all}   # ... tier2.yaml's three managers seeing every position
  # Three managers over the quick study's own draws: paired with `quick` draw by draw, at the
  # same five draws (`rayso compare results/quick_draws5 results/quick_m3_draws5`).
  quick_m3:
    extends: quick                   # the quick study (five draws) ...
    tier1: {workers_of: quick}       # ... over the quick study's workers, draw by draw
    tier2: {profile: quick_m3}       # ... with tier2.yaml's three managers
  # Tens of agents (design.md §1.9, docs/scaling.md): the quick study at N = L = 6 and 12, each
  # world at the paper's density (arena sqrt(N / 3)) and each price at N / 3 times the paper's.
  quick_n6:                          # six independent DDPG workers
    extends: quick                   # the quick study ...
    tier1: {profile: quick_n6, draws: 1}       # ... over tier1.yaml's quick_n6 workers
    tier2: {profile: quick_n6}       # ... and tier2.yaml's manager of their world
  quick_n6_shared:                   # six workers sharing one DDPG module
    extends: quick_n6                # the same, but ...
    tier1: {profile: quick_n6_shared}   # ... over tier1.yaml's shared workers
  quick_n12:                         # twelve workers sharing one DDPG module
    extends: quick                   # the quick study ...
    tier1: {profile: quick_n12, draws: 1}      # ... over tier1.yaml's quick_n12 workers
    tier2: {profile: quick_n12}      # ... and tier2.yaml's manager of their world
  # The scaling design (design.md §2.7, §3.3): shared workers and a manager that read what they
  # see as sets, at three training draws, for `rayso compare` with quick_n6_shared and quick_n12.
  quick_n6_set:                      # six workers
    extends: quick_n6                # the N = 6 study ...
    tier1: {profile: quick_n6_set, draws: 3}   # ... over set workers, three draws
    tier2: {profile: quick_n6_set}   # ... with the set manager
  quick_n12_set:                     # twelve workers
    extends: quick_n12               # the N = 12 study ...
    tier1: {profile: quick_n12_set, draws: 3}  # ... over set workers, three draws
    tier2: {profile: quick_n12_set}  # ... with the set manager
  quick_n24_set:                     # twenty-four workers
    extends: quick_n12_set           # the same design ...
    tier1: {profile: quick_n24_set}  # ... at N = L = 24
    tier2: {profile: quick_n24_set}  # ... at eight times the paper's prices
    # One setting a trial: at N = 24 a bundle of six pays more per member than a setting alone,
    # 61 ms against 48.5 ms an update (`python bench/precision.py --tier2-profile quick_n24_set
    # --members 1 6`) and 29 against 26 ms of sampling a game (docs/scaling.md).
    tune: {bundle_size: 1}           # ... one setting a trial
  # The same studies over set workers whose entities carry their relations (tier1.yaml's
  # quick_n6_relational: design.md §2.7), with the same set manager.
  quick_n6_relational:               # six workers
    extends: quick_n6_set            # the N = 6 set study ...
    tier1: {profile: quick_n6_relational}    # ... over relational set workers
  quick_n12_relational:              # twelve workers
    extends: quick_n12_set           # the N = 12 set study ...
    tier1: {profile: quick_n12_relational}   # ... over relational set workers
  quick_n24_relational:              # twenty-four workers
    extends: quick_n24_set           # the N = 24 set study ...
    tier1: {profile: quick_n24_relational}   # ... over relational set workers
  # The same set manager over the scripted coordinating worker (tier1.yaml's quick_n*_coordinated):
  # the manager alone, over workers to which vision and both are worth more than their price.
  # Its draws are Tier II's (the script is the same at every draw).
  quick_n6_coordinated:              # six workers
    extends: quick_n6_set            # the N = 6 set study ...
    tier1: {profile: quick_n6_coordinated}   # ... over the scripted coordinating workers
    # One setting a trial: a bundle of six over these workers paid 49 ms a Tier II game per
    # setting, two bundles on 2 cores, against 21 ms for a setting alone.
    tune: {bundle_size: 1}           # ... one setting a trial
  quick_n6_coordinated_10k:          # the same at N = 6 ...
    extends: quick_n6_coordinated    # ... with the manager trained for 10,000 games, where the
    tier2: {profile: quick_n6_set_10k}   # quick 3,000 leave it behind always-both
  quick_n12_coordinated:             # twelve workers
    extends: quick_n12_set           # the N = 12 set study ...
    tier1: {profile: quick_n12_coordinated}  # ... over the scripted coordinating workers
  # Joint learning, the paper's counterpart (design.md §3.4): the quick workers and manager
  # trained together in one run per draw, at the quick study's budget, evaluated as the quick
  # study is at the one setting its manager learns (w = 1, the paper's costs); paired with
  # `quick` draw by draw (`rayso compare results/quick_draws5 results/joint_quick_draws5`).
  joint_quick:
    extends: quick                   # the quick study (five draws, its Tier II recipe) ...
    grids: [weight_ratio]            # ... at one grid ...
    tier1: {profile: joint_quick}    # ... whose workers learn with their manager
  # The paper's "current form" at N = 6 (the scaling design's control): six independent DDPG
  # workers and the paper's MLP manager, each at the paper's budget, the paper's grids at twice
  # the prices.
  paper_n6:                          # six workers at the paper's budget
    extends: paper                   # the paper study ...
    tier1: {profile: paper_n6}       # ... over tier1.yaml's paper_n6 workers
    tier2: {profile: paper_n6}       # ... and tier2.yaml's manager of their world
  # The paper study over workers trained with MADDPG's centralised critic and 2 updates per game
  # (tier1.yaml's paper_maddpg: regret(both) 31.9 against the DTDE workers' 46.8). Published:
  # docs/results/paper_maddpg/ (all seven claims pass; regret(both) 35.4 on that run).
  paper_maddpg:
    extends: paper                   # everything of `paper` ...
    tier1: {profile: paper_maddpg}   # ... but the workers of tier1.yaml's paper_maddpg
