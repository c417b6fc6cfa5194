"""Atomic file writes: a reader never sees a half-written artifact.

The file gets the mode ``open()`` would give it (0666 less the process umask), not the 0600 of
the temporary file it is written to, so collaborators on a shared filesystem can read results
and checkpoints."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def current_umask() -> int:
    """The process umask, read without changing it where Linux says it (``/proc/self/status``);
    elsewhere by the set-and-restore of ``os.umask``."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` then rename the temporary file over ``path``, with the mode a
    plain ``open(path, "w")`` would give a new file (``mkstemp`` makes it 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_text(path: str | os.PathLike, text: str) -> Path:
    def _write(tmp: str) -> None:
        with open(tmp, "w") as f:
            f.write(text)

    return atomic_write(path, _write)


def json_text(data: Any) -> str:
    """The project's JSON format: indented, keys sorted, a final newline."""
    return json.dumps(data, indent=2, sort_keys=True, default=str) + "\n"


def write_json(path: str | os.PathLike, data: Any) -> Path:
    return write_text(path, json_text(data))


def read_json(path: str | os.PathLike) -> Any:
    """A JSON file's content; ``ValueError`` naming the file if it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"`{path}` is not readable JSON ({err})") from None


def recorded_folder(raw: str | os.PathLike, results: str | os.PathLike, holding: str) -> Path | None:
    """The folder a results folder's record names (such as manifest.json's ``workers_checkpoint``)
    that holds ``holding``: absolute, or relative to the working directory or to the repository
    root the results folder lies in (``results/<profile>/`` -> ``../..``); None if none does."""
    for base in (Path.cwd(), Path(results).resolve().parent.parent):
        candidate = Path(raw) if Path(raw).is_absolute() else base / raw
        if (candidate / holding).is_file():
            return candidate
    return None


COMPRESSED = ".xz"  # a published study of several draws keeps its per-game CSVs as <name>.csv.xz


def csv_file(folder: str | os.PathLike, name: str) -> Path | None:
    """``folder/name``, or its compressed copy ``folder/name.xz`` (pandas reads either); None
    when neither exists."""
    for path in (Path(folder) / name, Path(folder) / f"{name}{COMPRESSED}"):
        if path.is_file():
            return path
    return None


def write_csv(path: str | os.PathLike, frame) -> Path:
    """Write a pandas DataFrame atomically, without the index, with fixed float format."""
    return atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False, float_format="%.6g"))


def display_path(path: str | os.PathLike) -> str:
    """``path`` relative to the working directory when it lies under it (a report written from
    the repository root then names ``results/quick``, not an absolute path)."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


# The folders a run's artifacts live under: an absolute path outside the working directory is
# published from the last of these on (``/x/y/checkpoints/paper/tier1`` -> ``checkpoints/paper/tier1``).
_ANCHORS = ("checkpoints", "results", "tune")


def portable_path(raw: str) -> str:
    """An absolute path as a published record names it: relative to the working directory when
    it lies under it, else from its last ``checkpoints``/``results``/``tune`` folder on, else
    its last component. Relative paths and other strings are returned unchanged."""
    p = Path(raw)
    if not p.is_absolute():
        return raw
    shown = display_path(p)
    if not Path(shown).is_absolute():
        return shown
    anchors = [i for i, part in enumerate(p.parts) if part in _ANCHORS]
    return str(Path(*p.parts[anchors[-1] :])) if anchors else p.name


def portable_paths(data: Any) -> Any:
    """``data`` (parsed JSON) with every absolute path string made ``portable_path``."""
    if isinstance(data, dict):
        return {k: portable_paths(v) for k, v in data.items()}
    if isinstance(data, list):
        return [portable_paths(v) for v in data]
    if isinstance(data, str) and data.startswith("/"):
        return portable_path(data)
    return data
