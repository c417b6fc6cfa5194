"""The module and test paths that prose names, and whether each one exists.

Prose is every docstring and comment of the Python files under ``rayso/``, ``analysis/``,
``bench/`` and ``tests/``, the Markdown docs (README.md, CONTRIBUTING.md, docs/*.md) and the
published reports (docs/results/*/report.md). Two kinds of name are read from it:

* a file path below ``rayso/``, ``analysis/``, ``tests/`` or ``bench/`` ending in ``.py``
  (relative to the repository); it resolves when that file exists;
* a dotted name that starts with ``rayso.`` or ``analysis.``; it resolves when its longest prefix
  that is a module or package exists and the rest names something defined there (a top-level
  def, class, assignment or import, or an attribute of such a class), read with ``ast``: nothing
  is imported. A dotted name that ends in a file ending (``.py``, ``.json``, ...) is a file name.

A name with a placeholder (``tests/<stage>/test_<module>.py``) or a glob is not read.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from collections.abc import Iterator
from pathlib import Path

PACKAGES = ("rayso", "analysis", "tests", "bench")
PATH = re.compile(r"(?<![\w./<>*-])((?:rayso|analysis|tests|bench)/(?:[\w-]+/)*[\w-]+\.py)(?![\w<>*/-])")
DOTTED = re.compile(r"(?<![\w./-])((?:rayso|analysis)(?:\.[A-Za-z_]\w*)+)")
# A dotted name whose last part is a file ending is a file name, not a module path.
ENDINGS = {"py", "md", "json", "csv", "yaml", "yml", "png", "pdf", "npz", "txt", "toml", "pkl", "npy"}


def names_in(text: str) -> list[tuple[int, str]]:
    """(offset, name) of every path and dotted name ``text`` names, in order."""
    found = [(m.start(), m.group(1)) for m in PATH.finditer(text)]
    for m in DOTTED.finditer(text):
        name = m.group(1)
        if name.rsplit(".", 1)[-1] not in ENDINGS:
            found.append((m.start(), name))
    return sorted(found)


def _defined(tree: ast.Module | ast.ClassDef) -> set[str]:
    """The names a module or class body binds."""
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                names |= {n.id for n in ast.walk(target) if isinstance(n, ast.Name)}
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, (ast.If, ast.Try)):  # guarded definitions
            names |= _defined(ast.Module(body=node.body + getattr(node, "orelse", []), type_ignores=[]))
    return names


def resolves(name: str, root: Path) -> bool:
    """Whether the path or dotted ``name`` names something that exists under ``root``."""
    if "/" in name:
        return (root / name).is_file()
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        base = root.joinpath(*parts[:k])
        module = base / "__init__.py" if base.is_dir() else base.with_suffix(".py")
        if module.is_file():
            break
    else:
        return False
    rest = parts[k:]
    if not rest:
        return True
    tree = ast.parse(module.read_text())
    if rest[0] not in _defined(tree):
        return False
    if len(rest) == 1:
        return True
    cls = next((n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == rest[0]), None)
    # An attribute of a class: defined in its body (a NamedTuple field, a method, a constant).
    return cls is None or rest[1] in _defined(cls) or any(isinstance(b, ast.Name) for b in cls.bases)


def python_prose(path: Path) -> Iterator[tuple[int, str]]:
    """(line, text) of every docstring and comment of the Python file ``path``."""
    source = path.read_text()
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc is not None:  # the docstring's first line (its quotes open it)
                yield node.body[0].lineno, doc
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            yield tok.start[0], tok.string


def prose_files(root: Path) -> list[Path]:
    """The files whose prose is checked: see the module docstring."""
    py = sorted(p for pkg in PACKAGES for p in (root / pkg).rglob("*.py") if "__pycache__" not in p.parts)
    md = [root / "README.md", root / "CONTRIBUTING.md", *sorted((root / "docs").glob("*.md"))]
    reports = sorted((root / "docs" / "results").glob("*/report.md"))
    return [*py, *(p for p in md if p.is_file()), *reports]


def unresolved(root: Path) -> list[str]:
    """``file:line: name`` for every name in the prose under ``root`` that does not resolve."""
    problems = []
    for path in prose_files(root):
        chunks = python_prose(path) if path.suffix == ".py" else enumerate(path.read_text().splitlines(), 1)
        for line, text in chunks:
            for offset, name in names_in(text):
                if not resolves(name, root):
                    problems.append(f"{path.relative_to(root)}:{line + text.count(chr(10), 0, offset)}: {name}")
    return problems


LISTED = re.compile(r"^[ \t]*((?:[\w-]+/)*[\w-]+\.py)[ \t]", re.M)


def listing_problems(root: Path) -> list[str]:
    """A package whose docstring lists its modules, one a line (``name.py  what it does``), must
    list each one that exists and only those; a subfolder's modules are due once it lists one."""
    problems = []
    for init in sorted(p for pkg in ("rayso", "analysis") for p in (root / pkg).rglob("__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        listed = set(LISTED.findall(doc))
        if not listed:
            continue
        folder = init.parent
        folders = {folder} | {folder / Path(name).parent for name in listed}
        held = {str(p.relative_to(folder)) for f in folders for p in f.glob("*.py") if p.name != "__init__.py"}
        rel = init.relative_to(root)
        problems += [f"{rel}: lists {name}, which does not exist" for name in sorted(listed - held)]
        problems += [f"{rel}: does not list {name}" for name in sorted(held - listed)]
    return problems
