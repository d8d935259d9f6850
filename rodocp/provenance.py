"""Provenance of results: the code that made them, and paths that mean something elsewhere.

Every run log line and every results file names the commit of the rodocp that computed it
(:func:`code_version`), and the paths it records are relative to the data folder or the
repository (:func:`portable_path`), never a path of the machine that ran it.
"""

from __future__ import annotations

import functools
import os
import re
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["DATA", "ABSOLUTE_PATH", "code_version", "git_version", "data_folders", "portable",
           "portable_path"]

DATA = "DATA"
"""The placeholder for the data folder in recorded paths and commands (as in the README)."""

_PACKAGE = Path(__file__).resolve().parent

ABSOLUTE_PATH = re.compile(r"(?<![\w.~/+=-])/(?:[\w.+-]+/)+[\w.+-]*")
"""An absolute path of two or more components inside a text (``/data/1seg.zarr``; not
``m/s``, ``1/3`` or ``E / 2``)."""
_DATA_OPTION = re.compile(r"--data[= ](/\S+)")


def data_folders(text: str) -> list[str]:
    """The absolute data folders that the commands in ``text`` name (``--data X``)."""
    return [m.group(1) for m in _DATA_OPTION.finditer(text)]


@functools.cache
def code_version() -> str:
    """The git commit of the rodocp source that runs (``+dirty`` when a tracked Python file
    of its repository, package, studies, benchmarks or tools, has uncommitted changes), or
    ``rodocp <version>`` for an installed copy that is not tracked by a git repository (a
    copy inside another project's tree records that project's commit nowhere).

    Read once per process, at the first call: a commit made while a long run goes on is not
    the code that run loaded (call it when a run starts)."""
    version = git_version(_PACKAGE)
    if version is None:
        from rodocp import __version__

        return f"rodocp {__version__}"
    return version


def git_version(package: Path) -> str | None:
    """``<commit>`` or ``<commit>+dirty`` of the git repository that tracks ``package`` (a
    folder with an ``__init__.py``); None when no repository tracks it.

    The dirty mark looks at every tracked ``.py`` file from the repository's root (a
    results file that a study rewrites is not a change of its code)."""
    def git(*args: str, cwd: Path) -> str:
        return subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()

    try:
        root = Path(git("rev-parse", "--show-toplevel", cwd=package))
        # the package must be this repository's own, not an untracked copy inside it
        git("ls-files", "--error-unmatch", str(Path(package).resolve() / "__init__.py"),
            cwd=root)
        commit = git("rev-parse", "HEAD", cwd=root)
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", "*.py", cwd=root)
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")


Folders = str | os.PathLike | Sequence[str | os.PathLike] | None


def _folders(data: Folders) -> list[str]:
    if data is None:
        return []
    if isinstance(data, str | os.PathLike):
        data = [data]
    return [os.path.abspath(Path(d).expanduser()) for d in data]


def portable_path(path: str | os.PathLike, data: Folders = None) -> str:
    """``path`` as it may be recorded: under ``data`` as ``DATA/…``, under the repository as a
    relative path, else ``…/`` and its name (a temporary or machine-specific folder).

    Parameters
    ----------
    path
        The path to record.
    data
        The data folder (or folders), written :data:`DATA`; None: no data folder.

    Examples
    --------
    >>> portable_path("/scratch/me/rodocp-data/1seg.zarr", "/scratch/me/rodocp-data")
    'DATA/1seg.zarr'
    """
    p = Path(os.path.abspath(Path(path).expanduser()))
    for folder in sorted(_folders(data), key=len, reverse=True):  # the innermost first
        try:
            return str(Path(DATA) / p.relative_to(folder))
        except ValueError:
            pass
    try:
        return str(p.relative_to(_PACKAGE.parent))
    except ValueError:
        return f"…/{p.name}"  # a folder of the machine that ran it: only the name means anything


def portable(value: Any, data: Folders = None) -> Any:
    """``value`` (a results record: dicts, lists, strings) with every absolute path in its
    texts made portable (:func:`portable_path`). A text that holds ``--data X`` (a recorded
    command) takes X as its data folder; ``data`` is the data folder of the others.

    Examples
    --------
    >>> portable({"command": "shape_control.py --data /scratch/d --results /tmp/x/res"})
    {'command': 'shape_control.py --data DATA --results …/res'}
    """
    if isinstance(value, dict):
        return {k: portable(v, data) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [portable(v, data) for v in value]
    if not isinstance(value, str):
        return value
    folders = _folders(data) + data_folders(value)[:1]
    return ABSOLUTE_PATH.sub(lambda m: portable_path(m.group(0), folders), value)
