"""CasADi code generation, compilation with the system C compiler, and a content-hash cache.

Compiled functions are keyed by a SHA-256 of (what the caller says defines them, the rodocp
source of the physics, the CasADi version, the compiler and its flags), like acados' reuse of
generated code: a second start-up loads the shared library in milliseconds. Without a C compiler
(or with ``RODOCP_NO_COMPILE=1``) the CasADi virtual machine evaluates the same functions.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import casadi as ca

log = logging.getLogger(__name__)

CFLAGS = ("-O2", "-fPIC", "-shared", "-march=native")
_SOURCES = ("robot.py", "rod/parameters.py", "rod/model.py", "rod/shooting.py",
            "rod/relaxation.py", "compile.py")


def cache_dir() -> Path:
    """Directory of compiled functions (``RODOCP_CACHE`` or ``~/.cache/rodocp``)."""
    root = os.environ.get("RODOCP_CACHE")
    path = Path(root) if root else Path.home() / ".cache" / "rodocp"
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiler() -> str | None:
    """The C compiler to use, or None when code generation is disabled or impossible."""
    if os.environ.get("RODOCP_NO_COMPILE", "") not in ("", "0"):
        return None
    return shutil.which(os.environ.get("CC", "gcc"))


def _source_fingerprint() -> str:
    root = Path(__file__).parent
    h = hashlib.sha256()
    for rel in _SOURCES:
        h.update((root / rel).read_bytes())
    return h.hexdigest()


def content_hash(key: Mapping[str, Any]) -> str:
    """Hash identifying a set of compiled functions."""
    blob = json.dumps({
        "key": key,
        "source": _source_fingerprint(),
        "casadi": ca.__version__,
        "cc": compiler(),
        "cflags": CFLAGS,
    }, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def describe_build(info: Mapping[str, Any]) -> str:
    """One phrase for a user on how :func:`compiled_functions` got its code (``info``)."""
    if info.get("cached"):
        return "compiled code of this topology reused"
    if info.get("compiled"):
        return f"compiled for this topology in {info.get('seconds', 0.0):.1f} s (cached now)"
    return "CasADi VM (no C compiler)"


def compiled_functions(
    key: Mapping[str, Any],
    build: Callable[[], dict[str, ca.Function]],
    *,
    label: str = "functions",
) -> tuple[dict[str, ca.Function], dict[str, Any]]:
    """Load compiled functions from the cache, or build, generate and compile them.

    Parameters
    ----------
    key
        JSON-able description of everything the functions depend on (a robot's topology,
        options); not its parameters, which are inputs of the functions.
    build
        Builds the CasADi functions; called only on a cache miss (or without compiler).
    label
        Name used for the generated file and log messages.

    Returns
    -------
    functions, info
        The functions by name, and ``info`` with ``hash``, ``path``, ``cached`` (bool),
        ``compiled`` (bool) and ``seconds`` (time spent building/compiling/loading).
    """
    t0 = time.perf_counter()
    label = re.sub(r"\W", "_", label)  # a C identifier: names the generated file and symbols
    digest = content_hash(key)
    cc = compiler()
    folder = cache_dir() / f"{label}_{digest}"
    lib = folder / f"{label}.so"
    names_file = folder / "names.json"
    info: dict[str, Any] = {"hash": digest, "path": str(lib), "cached": False, "compiled": False}
    if cc is not None and lib.is_file() and names_file.is_file():
        names = json.loads(names_file.read_text())
        funcs = {n: ca.external(n, str(lib)) for n in names}
        info.update(cached=True, compiled=True, seconds=time.perf_counter() - t0)
        return funcs, info
    funcs = build()
    if cc is None:
        info["seconds"] = time.perf_counter() - t0
        return funcs, info
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        cg = ca.CodeGenerator(f"{label}.c", {"with_header": False})
        for f in funcs.values():
            cg.add(f)
        cg.generate(tmp + os.sep)
        tmp_lib = Path(tmp) / lib.name
        cmd = [cc, *CFLAGS, str(Path(tmp) / f"{label}.c"), "-o", str(tmp_lib), "-lm"]
        log.info("compiling %s (%s)", label, " ".join(cmd))
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            log.warning("C compilation failed, using the CasADi VM: %s", proc.stderr[-2000:])
            info["seconds"] = time.perf_counter() - t0
            return funcs, info
        os.replace(tmp_lib, lib)  # atomic: a concurrent reader never sees a partial library
    names_tmp = names_file.with_suffix(".tmp")
    names_tmp.write_text(json.dumps(list(funcs)))
    os.replace(names_tmp, names_file)
    funcs = {n: ca.external(n, str(lib)) for n in funcs}
    info.update(compiled=True, seconds=time.perf_counter() - t0)
    return funcs, info
