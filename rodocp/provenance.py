"""Provenance of results: the code that made them, and paths that mean something elsewhere.

Every run log line and every results file names the commit of the rodocp that computed it
(:func:`code_version`), and the paths it records are relative to the data folder or the
repository (:func:`portable_path`), never a path of the machine that ran it.
"""

from __future__ import annotations

import functools
import os
import subprocess
from pathlib import Path

__all__ = ["DATA", "code_version", "portable_path"]

DATA = "DATA"
"""The placeholder for the data folder in recorded paths and commands (as in the README)."""

_PACKAGE = Path(__file__).resolve().parent


@functools.cache
def code_version() -> str:
    """The git commit of the rodocp source that runs (``+dirty`` when it has uncommitted
    changes to tracked files), or ``rodocp <version>`` for an installed copy outside git."""
    try:
        commit = subprocess.run(["git", "-C", str(_PACKAGE), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=10, check=True
                                ).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(_PACKAGE), "status", "--porcelain",
                                "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True
                               ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        from rodocp import __version__

        return f"rodocp {__version__}"
    return commit + ("+dirty" if dirty else "")


def portable_path(path: str | os.PathLike, data: str | os.PathLike | None = None) -> str:
    """``path`` as it may be recorded: under ``data`` as ``DATA/…``, under the repository as a
    relative path, else its file name alone (a temporary or machine-specific folder).

    Parameters
    ----------
    path
        The path to record.
    data
        The data folder, written :data:`DATA`; None: no data folder.

    Examples
    --------
    >>> portable_path("/scratch/me/rodocp-data/1seg.zarr", "/scratch/me/rodocp-data")
    'DATA/1seg.zarr'
    """
    p = Path(path).expanduser().resolve()
    if data is not None:
        try:
            return str(Path(DATA) / p.relative_to(Path(data).expanduser().resolve()))
        except ValueError:
            pass
    try:
        return str(p.relative_to(_PACKAGE.parent))
    except ValueError:
        return p.name
