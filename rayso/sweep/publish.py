"""``rayso results``: publish a finished sweep's results folder under docs/results/<profile>/.

Copies what a reader needs to check the study without rerunning it: report.md, the figures as
PNG, summary.csv, games.csv, option_by_step.csv, trial_games.csv and curves.csv (when the sweep wrote them),
heuristics.json, trials.json, manifest.json
(git commit and package versions), the Tier I ``tier1_eval.json`` and the workers themselves,
inference only (``workers/``: each actor checksummed, ``rayso.tier1.actors``), both found through
manifest.json's ``workers_checkpoint``, and ``timings.json`` (the wall seconds of each stage; ``tier1_train_s``
is the Tier I checkpoint's training time, also when the sweep reused it). steps.csv, the
decisions and the checkpoints stay out; absolute paths in the JSON records are made relative
(``rayso.common.io.portable_path``). The study of several draws (``rayso sweep --draws``,
``<profile>_draws<K>``) is published as any study, with draw 0's workers, its
``tier1_draws.csv`` and its per-game CSVs compressed (``PER_GAME``, as ``.csv.xz``; so are one
draw's when plain they would not fit); each draw's own study is
published on its own. Everything is read and checked before anything is written; a missing or
incomplete folder, or an output over ``MAX_BYTES``, is refused.
"""

from __future__ import annotations

import argparse
import json
import lzma
import os
import re
import tempfile
from pathlib import Path
from typing import Any

from analysis.report import JSON_FILE, REPORT_FILE
from analysis.tables import FOLDER as TABLES_DIR  # the report's paper-ready tables, CSV and LaTeX
from rayso.common.config import config_path
from rayso.common.io import COMPRESSED, atomic_write, json_text, portable_paths, read_json, recorded_folder
from rayso.common.schema import MANIFEST_FILE, TIER1_DRAWS_FILE, TIMINGS_FILE, TRIALS_FILE, WORKERS_MANIFEST
from rayso.sweep.config import draw_label, load_profile, plan
from rayso.sweep.draws import study_name
from rayso.tier1.resource_value import TIER1_EVAL, WORKERS_DIR, evaluation_file
from rayso.tier1.workers import export_inference

MAX_BYTES = 5 * 1024 * 1024
COPIED = (
    REPORT_FILE,
    "summary.csv",
    "games.csv",
    "option_by_step.csv",
    JSON_FILE,
    MANIFEST_FILE,
    TRIALS_FILE,
)
# Copied when present: a sweep from before it was written has none (``rayso compare`` needs
# trial_games.csv, and draws its learning curves from curves.csv; a study of several draws has
# tier1_draws.csv, each draw's Tier I table).
OPTIONAL = ("trial_games.csv", "units.csv", "curves.csv", TIER1_DRAWS_FILE)
# A study of several draws publishes its per-game CSVs compressed, as <name>.csv.xz (pandas,
# `rayso compare` and the figures read them as they are): at the quick grids they hold ~3.4 MB a
# draw, ~0.35 MB compressed. So does one draw whose plain tables would not fit ``MAX_BYTES``.
PER_GAME = ("games.csv", "option_by_step.csv", "trial_games.csv")
IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)]+)\)")


def _portable_json(data: dict) -> bytes:
    """``data`` as ``write_json`` writes it, its absolute paths made portable."""
    return json_text(portable_paths(data)).encode()


def _workers_dir(manifest: dict, results: Path) -> tuple[Path, Path]:
    """The Tier I checkpoint of manifest.json (``rayso.common.io.recorded_folder``) and its
    workers' tier1_eval.json (``rayso.tier1.resource_value.evaluation_file``)."""
    raw = manifest.get("workers_checkpoint")
    if not raw:
        raise ValueError(f"`{results / MANIFEST_FILE}` has no `workers_checkpoint`")
    folder = recorded_folder(raw, results, WORKERS_MANIFEST)
    evaluation = evaluation_file(folder) if folder is not None else None
    if evaluation is None:
        raise ValueError(f"`{raw}` (manifest.json's workers_checkpoint) holds no {TIER1_EVAL}")
    return folder, evaluation


def _timings(results: Path, manifest: dict, workers: Path, evaluation: Path) -> dict[str, Any]:
    """timings.json of the sweep, or (a sweep from before it was written) the stage times its
    other records hold: Tier I training (workers.json), each grid and the total (sweep.json),
    the Figs 3-4 evaluation (manifest.json); the figures and the report were not timed."""
    if (results / TIMINGS_FILE).is_file():
        timings = {"source": f"{TIMINGS_FILE} of the sweep", **read_json(results / TIMINGS_FILE)}
        # A sweep that reused its Tier I checkpoint timed ~0 s for it: add the checkpoint's own
        # training time (tier1_eval.json), which a reader needs to size a rerun.
        # (train_s: Tune's training time over every resume; wall_s in an older tier1_eval.json)
        ev = read_json(evaluation) if evaluation.is_file() else {}
        trained = ev.get("train_s", ev.get("wall_s"))
        return {**timings, "tier1_train_s": trained}
    if not (results / "sweep.json").is_file():
        raise ValueError(f"`{results}` holds neither {TIMINGS_FILE} nor sweep.json: the stage times are unknown")
    sweep = read_json(results / "sweep.json")
    train = read_json(workers / WORKERS_MANIFEST).get("wall_s") if (workers / WORKERS_MANIFEST).is_file() else None
    return {
        "source": "sweep.json, workers.json and manifest.json (this sweep predates timings.json)",
        "tier1_train_s": train,
        "grids_s": sweep.get("grid_wall_s"),
        "eval_fig3_4_s": manifest.get("wall_s"),
        "figures_s": None,
        "report_s": None,
        "total_s": sweep.get("wall_s"),
    }


def _rewrite_images(report: str, figures: set[str], results: Path) -> str:
    """Point every image link at figures/<name>.png, which the published folder holds."""

    def fix(m: re.Match) -> str:
        name = Path(m.group(2)).name
        if name not in figures:
            raise ValueError(f"`{results / 'report.md'}` links `{m.group(2)}`, which is not in figures/")
        return f"![{m.group(1)}](figures/{name})"

    return IMAGE.sub(fix, report)


def collect(results: str | os.PathLike, out: str | os.PathLike | None = None) -> dict[str, bytes]:
    """The published folder's files (relative path -> content) from ``results``, to be written
    under ``out``; ValueError naming what is missing or unreadable."""
    results = Path(results)
    if not results.is_dir():
        raise ValueError(f"results folder `{results}` does not exist")
    missing = [name for name in COPIED if not (results / name).is_file()]
    pngs = sorted((results / "figures").glob("*.png")) if (results / "figures").is_dir() else []
    if not pngs:
        missing.append("figures/*.png")
    if missing:
        raise ValueError(f"`{results}` is incomplete: no {', '.join(missing)} (has the sweep finished?)")
    manifest = read_json(results / MANIFEST_FILE)
    lacking = [k for k in ("git_commit", "packages") if not manifest.get(k)]
    if lacking:
        raise ValueError(f"`{results / MANIFEST_FILE}` lacks {', '.join(lacking)}")
    workers, evaluation = _workers_dir(manifest, results)
    files = {name: (results / name).read_bytes() for name in (*COPIED, *OPTIONAL) if (results / name).is_file()}
    # A published record names no machine's absolute paths.
    files[MANIFEST_FILE] = _portable_json(manifest)
    read_json(results / JSON_FILE), read_json(results / TRIALS_FILE)
    files[REPORT_FILE] = _rewrite_images(files[REPORT_FILE].decode(), {p.name for p in pngs}, results).encode()
    files.update({f"figures/{p.name}": p.read_bytes() for p in pngs})
    tables = sorted((results / TABLES_DIR).glob("*.*")) if (results / TABLES_DIR).is_dir() else []
    files.update({f"{TABLES_DIR}/{p.name}": p.read_bytes() for p in tables if p.suffix in (".csv", ".tex")})
    files[TIER1_EVAL] = _portable_json(read_json(evaluation))
    files[TIMINGS_FILE] = (json.dumps(_timings(results, manifest, workers, evaluation), indent=2) + "\n").encode()
    several = len(manifest.get("draws") or []) > 1
    # workers published before their study (`--workers-only`), in the folder the study goes to
    own = out is not None and workers.resolve() == (Path(out) / WORKERS_DIR).resolve()
    if several or own or evaluation.parent == workers:
        # The study's workers, inference only (their actors, checksummed): a reader can evaluate
        # them or build a new study on them without training Tier I again. (Another published
        # study's workers are named by the manifest, not copied.)
        files.update(_inference_files(workers))
    # Compressed for several draws, or for one draw whose plain tables would not fit (a grid of
    # many settings at N > 3: the paper's 44 at N = 6 play 7 MB of games).
    if several or sum(len(b) for b in files.values()) > MAX_BYTES:
        for name in PER_GAME:
            if name in files:
                files[f"{name}{COMPRESSED}"] = lzma.compress(files.pop(name))
    return files


def publish(results: str | os.PathLike, out: str | os.PathLike) -> list[Path]:
    """Write ``collect(results, out)`` under ``out`` (each file atomically; stale figures removed)."""
    files = collect(results, out)
    written = write_files(files, out, ("figures", TABLES_DIR))
    for name in PER_GAME:  # a table published plain before and compressed now (or back): one copy
        for variant in (name, f"{name}{COMPRESSED}"):
            if variant not in files and (Path(out) / variant).is_file():
                (Path(out) / variant).unlink()
    return written


def write_files(files: dict[str, bytes], out: str | os.PathLike, prune: tuple[str, ...] = ()) -> list[Path]:
    """``files`` (relative path -> content) under ``out``, each atomically, once they are known to
    fit ``MAX_BYTES``; then the files of ``prune``'s folders (and the workers' actors) that
    ``files`` no longer holds are removed."""
    size = sum(len(b) for b in files.values())
    if size > MAX_BYTES:
        raise ValueError(
            f"the published folder would hold {size} bytes, over the limit of {MAX_BYTES} bytes"
            " (5 MB): drop figures or rows before publishing"
        )
    out = Path(out)
    written = []
    for rel, data in files.items():
        written.append(atomic_write(out / rel, lambda tmp, data=data: Path(tmp).write_bytes(data)))
    for folder in (*prune, f"{WORKERS_DIR}/actors"):
        for old in (out / folder).glob("*"):
            if f"{folder}/{old.name}" not in files:
                old.unlink()
    return written


def profile_draws(profile: str, config: str | None = None) -> int:
    """The draws ``rayso sweep --profile`` runs (``tier1.draws``), so that ``rayso results``
    publishes the study it wrote, ``results/<profile>_draws<K>/`` when K > 1; 1 for a results
    folder named after no profile of the sweep YAML."""
    try:
        return int(load_profile(config or config_path("sweep.yaml"), profile)["tier1"].get("draws", 1))
    except ValueError:
        return 1


def workers_files(workers: str | os.PathLike) -> dict[str, bytes]:
    """The published folder of a Tier I checkpoint alone (``--workers-only``): its workers,
    inference only, and their tier1_eval.json; ValueError naming what is missing."""
    workers = Path(workers)
    evaluation = evaluation_file(workers)
    if not (workers / WORKERS_MANIFEST).is_file() or evaluation is None:
        raise ValueError(f"`{workers}` is no evaluated Tier I checkpoint (no {WORKERS_MANIFEST} or {TIER1_EVAL})")
    return {TIER1_EVAL: _portable_json(read_json(evaluation)), **_inference_files(workers)}


def _inference_files(workers: Path) -> dict[str, bytes]:
    """``workers/``'s files of the Tier I checkpoint ``workers``, exported inference only."""
    with tempfile.TemporaryDirectory() as tmp:
        exported = Path(tmp) / WORKERS_DIR
        export_inference(workers, exported)
        return {
            f"{WORKERS_DIR}/{f.relative_to(exported).as_posix()}": f.read_bytes()
            for f in sorted(exported.rglob("*"))
            if f.is_file()
        }


def main(args: argparse.Namespace) -> list[Path]:
    """``rayso results``: the study of ``--profile`` (at ``--draws``, or its draw ``--draw`` alone),
    or with ``--workers-only`` its Tier I checkpoint alone, under docs/results/<study>/."""
    draw = args.draw
    if draw is not None and args.draws is not None:
        raise ValueError(f"`--draw` {draw} publishes one draw's study: drop `--draws` {args.draws}")
    if args.workers_only and args.draws is not None:
        raise ValueError(f"`--workers-only` publishes one draw's workers (`--draw`): drop `--draws` {args.draws}")
    if draw is not None or args.workers_only:
        name = draw_label(args.profile, draw or 0)
    else:
        name = study_name(args.profile, args.draws or profile_draws(args.profile, args.config))
    out = Path(args.out or Path("docs") / "results" / name)
    if args.workers_only:
        workers = plan(args.profile, args.config, draw=draw or 0).workers
        written = write_files(workers_files(workers), out)
        print(f"results: the workers of {workers} -> {out}")
        return written
    results = Path(args.results or Path("results") / name)
    written = publish(results, out)
    size = sum(p.stat().st_size for p in written)
    print(f"results: {len(written)} files ({size / 1024:.0f} kB) from {results} -> {out}")
    return written
