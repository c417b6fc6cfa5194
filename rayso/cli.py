"""The ``rayso`` command: one subcommand per pipeline stage.

Every stage refuses bad input with one line naming the culprit and a non-zero exit.
Each subcommand imports its stage when it runs: the stages import Ray and torch at their top,
and ``rayso --help`` should not wait for them.
"""

from __future__ import annotations

import argparse
import sys


# Each handler imports its stage when it runs: see the module docstring.
def _env_check(args: argparse.Namespace) -> None:
    from rayso.env.check import main as env_check

    env_check(args)


def _train_workers(args: argparse.Namespace) -> None:
    from rayso.tier1.train import main as train_workers

    train_workers(args)


def _train_manager(args: argparse.Namespace) -> None:
    from rayso.tier2.train import main as train_manager

    train_manager(args)


def _evaluate(args: argparse.Namespace) -> None:
    from analysis.figures import draw_figures
    from rayso.tier2.evaluate import main as evaluate

    for path in draw_figures(evaluate(args)):
        print(f"wrote {path}")


def _sweep(args: argparse.Namespace) -> None:
    from rayso.sweep.run import main as sweep

    sweep(args)


def _figures(args: argparse.Namespace) -> None:
    from analysis.figures import main as figures

    figures(args)


def _heuristics(args: argparse.Namespace) -> None:
    from analysis.report import main as heuristics

    heuristics(args)


def _results(args: argparse.Namespace) -> None:
    from rayso.sweep.publish import main as results

    results(args)


def _compare(args: argparse.Namespace) -> None:
    from analysis.compare import main as compare

    compare(args)


def _equivalence(args: argparse.Namespace) -> None:
    from analysis.equivalence import main as equivalence

    equivalence(args)


def _search(args: argparse.Namespace) -> None:
    from rayso.search.run import main as search

    search(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rayso",
        description="Two-tier RL for dynamic resource allocation in systems-of-systems.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("env-check", help="run the SoS environment once and print a summary")
    p.add_argument("--num-agents", type=int, default=3)
    p.add_argument("--num-landmarks", type=int, default=3)
    p.add_argument("--resource", default="both")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_env_check)

    p = sub.add_parser("train-workers", help="Tier I: train independent DDPG workers")
    p.add_argument("--profile", default="quick", help="profile in tune_configs/tier1.yaml")
    p.add_argument("--config", default=None, help="alternative tier1 YAML")
    p.add_argument("--out", default=None, help="checkpoint folder (default checkpoints/<profile>/tier1)")
    p.add_argument("--verbose", action="store_true", help="also print Tune's status table and RLlib's config")
    p.set_defaults(func=_train_workers)

    p = sub.add_parser("train-manager", help="Tier II: train the DQN resource manager")
    p.add_argument("--profile", default="quick", help="profile in tune_configs/tier2.yaml")
    p.add_argument("--config", default=None, help="alternative tier2 YAML")
    p.add_argument("--workers", default=None, help="Tier I checkpoint (default checkpoints/<profile>/tier1)")
    p.add_argument("--out", default=None, help="checkpoint folder (default checkpoints/<profile>/tier2)")
    p.set_defaults(func=_train_manager)

    p = sub.add_parser("evaluate", help="play held-out games with each manager, write tidy CSVs")
    p.add_argument("--profile", default="quick")
    p.add_argument("--config", default=None, help="alternative tier2 YAML")
    p.add_argument("--workers", default=None, help="Tier I checkpoint")
    p.add_argument("--manager", default=None, help="Tier II checkpoint (for the learned manager)")
    p.add_argument("--managers", default=None, help="comma-separated manager names")
    p.add_argument("--games", type=int, default=None, help="number of games (default from config)")
    p.add_argument("--run", default=None, help="results/<run>/ folder name")
    p.set_defaults(func=_evaluate)

    p = sub.add_parser("sweep", help="the whole study: Tier I, Tune grids, evaluation, figures")
    p.add_argument("--profile", default="quick")
    p.add_argument("--address", default=None, help="existing Ray cluster (default: $RAY_ADDRESS or local)")
    p.add_argument("--storage-path", default=None, help="Tune storage path (shared FS or URI)")
    p.add_argument("--grids", default=None, help="comma-separated subset of grids")
    p.add_argument(
        "--config",
        default=None,
        help="alternative sweep YAML (default tune_configs/sweep.yaml); grid YAMLs are read beside it",
    )
    p.add_argument(
        "--workers",
        default=None,
        help="Tier I checkpoint to use as it is, over tier1.workers (default <checkpoints>/<profile>/tier1, "
        "which must have been trained by the configured Tier I profile)",
    )
    p.add_argument(
        "--verbose",
        action="store_true",
        help="also print Tune's status tables and each trial's config (RLlib's for Tier I)",
    )
    p.add_argument(
        "--max-concurrent-trials",
        type=int,
        default=None,
        metavar="N",
        help="trials at once, over tune.max_concurrent_trials (0: as many as the cluster's CPUs allow)",
    )
    p.add_argument(
        "--bundle-size",
        type=int,
        default=None,
        metavar="K",
        help="grid settings trained together per trial, over tune.bundle_size (1: one setting per trial, "
        "fastest on a cluster with a CPU per setting)",
    )
    p.add_argument(
        "--draws",
        "--seeds",
        dest="draws",
        type=int,
        default=None,
        metavar="K",
        help="run the study at K training draws (a Tier I seed with its own Tier II seeds; draw 0 is the "
        "profile's own study), over tier1.draws, and judge the claims across them in "
        "<results>/<profile>_draws<K>/ (--seeds is an alias)",
    )
    p.add_argument(
        "--draw",
        type=int,
        default=None,
        metavar="K",
        help="run training draw K's study alone (<profile>_draw<K>; 0: the profile's own), without the study "
        "across draws: one session's or node's share of a study of several draws",
    )
    p.add_argument(
        "--published",
        default=None,
        metavar="DIR",
        help="take each draw that has not finished here from where `rayso results` published it, "
        "DIR/<draw's study>/ (e.g. docs/results): its study as it is, or its workers alone (--workers-only), "
        "over which its study then runs",
    )
    p.set_defaults(func=_sweep)

    p = sub.add_parser("figures", help="draw the paper's figures from the CSVs")
    p.add_argument("--results", required=True, help="results folder holding the CSVs")
    p.set_defaults(func=_figures)

    p = sub.add_parser("heuristics", help="static/dynamic heuristics, rule manager, report")
    p.add_argument("--profile", default="quick")
    p.add_argument("--results", default=None)
    p.set_defaults(func=_heuristics)

    p = sub.add_parser("results", help="publish a finished sweep's results under docs/results/<profile>/")
    p.add_argument("--profile", default="quick")
    p.add_argument("--draws", type=int, default=None, help="the study at K draws (default: the profile's tier1.draws)")
    p.add_argument("--config", default=None, help="the sweep YAML of the profile (default tune_configs/sweep.yaml)")
    p.add_argument("--results", default=None, help="the sweep's results folder (default results/<profile>[_draws<K>])")
    p.add_argument("--out", default=None, help="published folder (default docs/results/<profile>[_draws<K>])")
    p.add_argument(
        "--draw", type=int, default=None, metavar="K", help="publish training draw K's study alone (<profile>_draw<K>)"
    )
    p.add_argument(
        "--workers-only",
        action="store_true",
        help="publish the profile's (or --draw's) Tier I workers alone, inference only, with their tier1_eval.json, "
        "before its study has run (`rayso sweep --published` then runs the study over them)",
    )
    p.set_defaults(func=_results)

    p = sub.add_parser("search", help="a hyperparameter search on Ray Tune (ASHA, Optuna/random/grid)")
    p.add_argument("--config", required=True, help="search YAML, e.g. tune_configs/search/tier1.yaml")
    p.add_argument("--address", default=None, help="existing Ray cluster (default: $RAY_ADDRESS or local)")
    p.add_argument("--report-only", action="store_true", help="write the report of the experiment as it stands")
    p.add_argument("--time-budget-s", type=float, default=None, help="override the YAML's time_budget_s")
    p.set_defaults(func=_search)

    p = sub.add_parser("compare", help="two finished studies on the same held-out games, paired per setting")
    p.add_argument("a", help="results folder of study A (results/<profile> or docs/results/<profile>)")
    p.add_argument("b", help="results folder of study B")
    p.add_argument("--out", default=None, help="output folder (default results/compare_<A>_<B>)")
    p.add_argument(
        "--draw", type=int, default=None, help="compare draw K of each study alone (a one-draw study is its draw 0)"
    )
    p.set_defaults(func=_compare)

    p = sub.add_parser(
        "equivalence", help="two studies of the same draws: B - A per draw, judged against design.md's margins"
    )
    p.add_argument("a", help="study of several draws (results/<profile>_draws<K>), e.g. trained in fp32")
    p.add_argument("b", help="the same draws under the change, e.g. trained in bf16")
    p.add_argument("--out", default=None, help="output folder (default results/equivalence_<A>_<B>)")
    p.set_defaults(func=_equivalence)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (ValueError, FileNotFoundError) as err:
        # One line naming the culprit; earlier artifacts are untouched because every
        # stage validates before it writes and writes atomically.
        print(f"rayso {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
