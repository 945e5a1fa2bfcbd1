"""Where the analysis commands write (``analyze --csv/--json/--parquet``, ``plot --out``,
``report --out``), checked before any work starts, so that a bad path costs nothing and
loses nothing: an output is refused, in one line naming the path and the option, when it
is one of the logs read, an existing MCAP file (an analysis output never replaces a log,
ours or another tool's; there is no --force for it), a folder (a file for ``plot --out``),
not a regular file, read-only, under a parent that is a file or not writable, named too
long for the file system, or given twice; an OS error while checking is that line too.
Then written through ``writing`` (an OS error one line) and, for a page or a document,
``write_atomically`` (never half a file).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from replicate.errors import UsageError
from replicate.log import MCAP_MAGIC


def _is_mcap(path: Path) -> bool:
    with path.open("rb") as f:
        return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC


def _same(a: Path, b: Path) -> bool:
    """Whether two paths name the same file (the same resolved path where one is missing)."""
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


def _nearest(path: Path) -> Path:
    """The nearest existing folder above ``path`` (or where it would be created)."""
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    return parent


def _creatable(path: Path) -> str | None:
    """What stops ``path`` (not there yet) being created, with the folders above it."""
    parent = _nearest(path)
    if not parent.is_dir():
        return f"{parent} is not a folder"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"{parent} is not writable"
    longest = os.pathconf(parent, "PC_NAME_MAX")
    new = path.relative_to(parent).parts
    if any(len(part.encode()) > longest for part in new):
        return "its name is too long for the file system"
    return None


def _file_problem(path: Path, inputs: Sequence[Path], others: Sequence[Path]) -> str | None:
    if any(_same(path, log) for log in inputs):
        return "it is one of the logs"
    if any(_same(path, other) for other in others):
        return "it is given for two outputs"
    if path.is_symlink() and not path.exists():
        return "it is a symbolic link to nothing, or in a loop"
    if not path.exists():
        return _creatable(path)
    if path.is_dir():
        return "it is a folder"
    if not path.is_file():
        return "it is not a regular file"
    if _is_mcap(path):
        return "it is an MCAP log, which an analysis output never replaces"
    if not os.access(path, os.W_OK):
        return "the file is read-only"
    return None


def _folder_problem(path: Path) -> str | None:
    if not path.exists():
        return _creatable(path)
    if not path.is_dir():
        return "it is not a folder"
    if not os.access(path, os.W_OK | os.X_OK):
        return "the folder is not writable"
    return None


def _refuse(path: Path, option: str, problem: str | None) -> None:
    if problem is not None:
        raise UsageError(f"cannot write {path} ({option}): {problem}; choose another path")


def _checked(path: Path, option: str, check: Callable[[], str | None]) -> None:
    try:
        problem = check()
    except OSError as exc:  # a name too long, no permission, ...
        problem = (exc.strerror or str(exc)).lower()
    except RuntimeError:  # Path.resolve in a symbolic-link loop
        problem = "it is in a loop of symbolic links"
    _refuse(path, option, problem)


def check_files(outputs: Iterable[tuple[str, Path]], inputs: Sequence[Path] = ()) -> None:
    """Refuse (``UsageError``) any of the ``(option, path)`` outputs that must not or cannot
    be written, or that names the same file as another."""
    seen: list[Path] = []
    for option, path in outputs:
        _checked(path, option, lambda path=path: _file_problem(path, inputs, seen))
        seen.append(path)


def check_folder(path: Path, option: str) -> None:
    """Refuse (``UsageError``) an output folder that cannot be created or written into."""
    _checked(path, option, lambda: _folder_problem(path))


def writing(path: Path, write: Callable[[Path], object]) -> None:
    """``write(path)``, its folder made first; an OS error is one line naming the path
    (``UsageError``); "wrote PATH" on stdout."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(path)
    except OSError as exc:
        raise UsageError(f"cannot write {path} ({exc.strerror}); choose another path") from None
    print(f"wrote {path}")


def write_atomically(path: Path, text: str) -> None:
    """``text`` into ``path``, through a hidden file renamed over it: never half a page."""
    hidden = path.with_name(f".{path.name}.partial")
    try:
        hidden.write_text(text, encoding="utf-8")
        os.replace(hidden, path)
    finally:
        hidden.unlink(missing_ok=True)
