"""Names shared by every stage: resource options, CSV columns and metric names, defined once.

Score convention: every table books *losses* (lower is better). ``regret`` is the sum over
steps and agents of the worker regret, ``cost`` the sum over steps of the unweighted resource
cost c(option), and ``score = regret + w * cost``; the manager's reward is ``-score`` per step.
"""

OPTIONS = ("none", "vision", "comm", "both")  # index = manager action

# results/<run>/games.csv: one row per (manager, game)
GAME_COLUMNS = ("manager", "game", "seed", "regret", "cost", "score")
# results/<run>/steps.csv: one row per (manager, game, step)
STEP_COLUMNS = ("manager", "game", "t", "option", "regret", "cost")
# ... with several managers (tier2.groups): one row per (manager, game, step, unit); unit is the
# manager's index, group its workers ("0+1"), regret its group's, cost its share of the step's
TEAM_STEP_COLUMNS = (*STEP_COLUMNS, "unit", "group")
# results/<profile>/summary.csv: one row per (sweep trial, manager). score_ci_low/high: the 95%
# bootstrap CI of the mean score over the trial's games; diff_random*: the paired per-game
# score difference to the random manager on the same seeds (mean, 95% bootstrap CI), empty on
# the random manager's own row (rayso.common.stats).
SUMMARY_COLUMNS = (
    "grid",
    "trial",
    "w",
    "vision_cost",
    "comm_cost",
    "seed",
    "manager",
    "score",
    "score_sd",
    "score_ci_low",
    "score_ci_high",
    "diff_random",
    "diff_random_ci_low",
    "diff_random_ci_high",
    "regret",
    "cost",
    "share_none",
    "share_vision",
    "share_comm",
    "share_both",
    "iterations",
)

# results/<profile>/units.csv, with several managers (tier2.groups): summary.csv's rows per unit
# (its group's regret, its share of the cost, its options), keyed by the unit and its group.
UNIT_COLUMNS = (*SUMMARY_COLUMNS, "unit", "group")

# Managers the evaluator knows by name; "learned" is the trained DQN, "tree" the distilled rules.
STATIC_MANAGERS = {f"always_{name}": i for i, name in enumerate(OPTIONS)}
MANAGERS = ("learned", *STATIC_MANAGERS, "random", "tree")

# Tune / report metric names.
EVAL_SCORE = "eval/score"
EVAL_REGRET = "eval/regret"
EVAL_COST = "eval/cost"
EVAL_SHARE = "eval/share_{}"  # .format(option)
RANDOM_SCORE = "eval/random_score"

# The two sweep grids (tune_configs/<grid>.yaml) and the columns that name a setting.
WEIGHT_GRID = "weight_ratio"


COSTS_GRID = "costs"


SETTING_KEYS = ("w", "vision_cost", "comm_cost")


SHARE_COLUMNS = tuple(f"share_{o}" for o in OPTIONS)


RESOURCE_OPTIONS = tuple(o for o in OPTIONS if o != "none")

# File names that one stage writes and later stages read, spelled once for all of them.
WORKERS_MANIFEST = "workers.json"  # in a Tier I checkpoint or published workers/: what the workers are
TRIALS_FILE = "trials.json"  # results/<profile>/: every planned trial, finished or errored
TIMINGS_FILE = "timings.json"  # results/<profile>/: wall seconds of each stage, over the runs that built it
MANIFEST_FILE = "manifest.json"  # beside games.csv: the evaluation's record (commit, packages, env, workers)
DECISIONS_FILE = "decisions.npz"  # beside games.csv: the learned manager's observed states and options
TREE_FILE = "tree_manager.pkl"  # beside decisions.npz: the rule tree distilled from them, as a manager
TREE_FIT_FILE = "tree.json"  # beside it: how the tree was fitted (depths, fidelity, rules)
TIER1_DRAWS_FILE = "tier1_draws.csv"  # results/<profile>_draws<K>/: each draw's Tier I regret and value per option
