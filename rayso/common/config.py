"""Configs are data: commented YAML, loaded into typed, frozen dataclasses.

Every YAML in ``tune_configs/`` has the same shape::

    defaults:            # the full config, every key commented
      section: {key: value}
    profiles:            # named overrides, deep-merged over ``defaults``
      quick: {section: {key: value}}
      paper: {...}

``load_profile`` merges a profile over the defaults; ``build`` turns a mapping into a
dataclass, rejecting unknown keys and wrong types with a ``ValueError`` that names the
dotted key. Range checks live in each dataclass's ``__post_init__``.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")

# The YAML profiles: inside the installed package (setup.py copies tune_configs/ there), or, in a
# checkout, the editable tune_configs/ beside the package.
_PACKAGED = Path(__file__).resolve().parents[1] / "tune_configs"
CONFIG_DIR = _PACKAGED if _PACKAGED.is_dir() else Path(__file__).resolve().parents[2] / "tune_configs"


def config_path(name: str) -> Path:
    """A file of the YAML profiles, ``CONFIG_DIR / name`` (looked up when called, so that a test
    can point ``CONFIG_DIR`` at a copy)."""
    return CONFIG_DIR / name


def deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` merged in; nested mappings merge, everything else replaces."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def load_yaml(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file `{path}` does not exist")
    try:
        with path.open() as f:
            data = yaml.safe_load(f) or {}
    except yaml.YAMLError as err:
        raise ValueError(yaml_error_line(path, err)) from None
    if not isinstance(data, dict):
        raise ValueError(f"config file `{path}` must hold a mapping at top level")
    return data


def yaml_error_line(path: str | os.PathLike, err: yaml.YAMLError) -> str:
    """One line naming the file, the line and column (1-based) and PyYAML's complaint."""
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "somewhere"
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    context, cmark = getattr(err, "context", None), getattr(err, "context_mark", None)
    opened = (
        f" ({context} at line {cmark.line + 1}, column {cmark.column + 1})"
        if context and cmark is not None and cmark is not mark
        else ""
    )
    return f"config file `{path}` does not parse at {where}: {problem}{opened}"


def load_profile(path: str | os.PathLike, profile: str) -> dict[str, Any]:
    """The ``defaults`` of a YAML config with the named ``profile`` merged over them."""
    data = load_yaml(path)
    unknown = set(data) - {"defaults", "profiles"}
    if unknown:
        raise ValueError(f"unknown top-level key `{sorted(unknown)[0]}` in `{path}`")
    profiles = data.get("profiles") or {}
    merged, seen = {}, []
    # A profile may start from another one (`extends: quick`), which starts from `defaults`.
    while True:
        if profile not in profiles:
            raise ValueError(f"unknown profile `{profile}` in `{path}` (known: {', '.join(sorted(profiles))})")
        if profile in seen:
            raise ValueError(f"`{path}`: profiles extend each other in a loop: {' -> '.join([*seen, profile])}")
        seen.append(profile)
        body = dict(profiles[profile] or {})
        base = body.pop("extends", None)
        merged = deep_merge(body, merged)
        if base is None:
            return deep_merge(data.get("defaults") or {}, merged)
        if not isinstance(base, str):
            raise ValueError(f"`{path}`: profiles.{profile}.extends must be a profile name, got {base!r}")
        profile = base


def _check_type(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            try:
                return _check_type(value, arg, key)
            except ValueError:
                continue
        raise ValueError(f"`{key}` = {value!r} has the wrong type (expected {tp})")
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ValueError(f"`{key}` = {value!r} must be one of {', '.join(map(repr, typing.get_args(tp)))}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"`{key}` = {value!r} must be a list")
        args = typing.get_args(tp)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_type(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if origin is tuple and args:
            if len(args) != len(value):
                raise ValueError(f"`{key}` must have {len(args)} entries, got {len(value)}")
            return tuple(_check_type(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        return list(value)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ValueError(f"`{key}` = {value!r} must be a mapping")
        return dict(value)
    if dataclasses.is_dataclass(tp):
        return build(tp, value, prefix=key)
    if tp is type(None):
        if value is None:
            return None
        raise ValueError(f"`{key}` = {value!r} must be null")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"`{key}` = {value!r} must be a number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"`{key}` = {value!r} must be an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"`{key}` = {value!r} must be true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"`{key}` = {value!r} must be a string")
        return value
    return value


def build(cls: type[T], data: Mapping[str, Any] | None, prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; unknown keys, missing keys (a field without a
    default) and wrong types name the key."""
    data = dict(data or {})
    if isinstance(data, cls):  # already built
        return data  # type: ignore[return-value]
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = {f.name for f in fields}
    for key in data:
        if key not in names:
            raise ValueError(f"unknown config key `{prefix + '.' if prefix else ''}{key}`")
    kwargs = {
        key: _check_type(value, hints[key], f"{prefix + '.' if prefix else ''}{key}") for key, value in data.items()
    }
    for f in fields:
        if f.name not in data and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ValueError(f"missing config key `{prefix + '.' if prefix else ''}{f.name}`")
    return cls(**kwargs)


def to_dict(obj: Any) -> Any:
    """A plain, YAML/JSON-ready copy of a (nested) config dataclass."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def require(condition: bool, key: str, message: str) -> None:
    """Raise ``ValueError`` naming ``key`` unless ``condition`` holds."""
    if not condition:
        raise ValueError(f"`{key}` {message}")


def require_held_out(games: int, seed: int | None, base: int) -> None:
    """The rule of every ``eval:`` block: at least one game, and a first seed in the held-out
    range, at or above ``base`` (the games trained on draw their seeds below it); ``None`` leaves
    the seed to a default that is."""
    require(games >= 1, "eval.games", f"must be >= 1, got {games}")
    require(
        seed is None or seed >= base,
        "eval.seed",
        f"must be >= {base} (the held-out range: training draws its seeds below it), got {seed}",
    )
