"""CasADi code generation, compilation with the system C compiler, and a content-hash cache.

Compiled functions are keyed by a SHA-256 of (what the caller says defines them, the rodocp
source that builds them: the builder's module and every module it imports, the CasADi version,
the compiler and its flags), like acados' reuse of
generated code: a second start-up loads the shared library in milliseconds. Without a C compiler
(or with ``RODOCP_NO_COMPILE=1``) the CasADi virtual machine evaluates the same functions.
"""

from __future__ import annotations

import ast
import contextlib
import functools
import hashlib
import json
import logging
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import casadi as ca

log = logging.getLogger(__name__)

BASE_CFLAGS = ("-O2", "-fPIC", "-shared")
CFLAGS = (*BASE_CFLAGS, "-march=native")
_PACKAGE = Path(__file__).resolve().parent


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


@functools.cache
def target_cpu() -> str:
    """What ``-march=native`` compiles for on this machine: a hash of every target option the
    compiler enables for it (a cache shared by machines, as by Dask workers with one home
    directory, then never loads code built for another CPU, which can die of an illegal
    instruction)."""
    cc = compiler()
    if cc is not None:
        try:
            out = subprocess.run([cc, "-march=native", "-Q", "--help=target"],
                                 capture_output=True, text=True, timeout=30)
            if out.returncode == 0 and out.stdout:
                return hashlib.sha256(out.stdout.encode()).hexdigest()[:16]
        except (OSError, subprocess.SubprocessError):
            pass
    return f"{platform.machine()} {platform.processor()}"


def _module_file(module: str) -> Path | None:
    """The file of a rodocp module name (None: not a module of the package, e.g. a name
    imported from a package's ``__init__``)."""
    parts = module.split(".")
    if parts[0] != "rodocp":
        return None
    path = _PACKAGE.joinpath(*parts[1:])
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


@functools.cache
def source_modules(module: str) -> tuple[str, ...]:
    """``module`` and every rodocp module it imports, directly or not (at any depth of the
    code: function-level imports too), sorted: the source that builds its compiled code.

    Derived from the import statements, so that no module a builder reaches is left out of
    the cache key (a hand-written list had missed the NMPC's and the shapes' modules)."""
    seen: set[str] = set()
    todo = [module, "rodocp.compile"]
    while todo:
        name = todo.pop()
        path = _module_file(name)
        if name in seen or path is None:
            continue
        seen.add(name)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                todo += [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the module's package, level − 1 up
                    anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                # ``from rodocp.rod import model``: a submodule, or a name of the package
                todo += [base] + [f"{base}.{alias.name}" for alias in node.names]
    return tuple(sorted(seen))


def _source_fingerprint(modules: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    for name in sorted(set().union(*(source_modules(m) for m in modules))):
        h.update(name.encode())
        h.update(_module_file(name).read_bytes())
    return h.hexdigest()


def _builder_module(build: Callable) -> str:
    """The module whose code ``build`` runs (a function's, a bound method's, a partial's)."""
    function = getattr(build, "func", build)
    return getattr(function, "__module__", None) or "rodocp.compile"


def content_hash(key: Mapping[str, Any], modules: tuple[str, ...] = ("rodocp.compile",)) -> str:
    """Hash identifying a set of compiled functions, built by the code of ``modules`` (and of
    every rodocp module they import: :func:`source_modules`)."""
    blob = json.dumps({
        "key": key,
        "source": _source_fingerprint(modules),
        "casadi": ca.__version__,
        "cc": compiler(),
        "cflags": CFLAGS,
        "cpu": target_cpu() if "-march=native" in CFLAGS else None,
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
    # the code that asked for the functions and the code that builds them
    caller = sys._getframe(1).f_globals.get("__name__", "rodocp.compile")
    digest = content_hash(key, (caller, _builder_module(build)))
    cc = compiler()
    folder = cache_dir() / f"{label}_{digest}"
    lib = folder / f"{label}.so"
    names_file = folder / "names.json"
    info: dict[str, Any] = {"hash": digest, "path": str(lib), "cached": False, "compiled": False}
    if cc is None:
        funcs = build()
        info["seconds"] = time.perf_counter() - t0
        return funcs, info
    built = None  # the functions, when this process built them
    if not (lib.is_file() and names_file.is_file()):
        folder.mkdir(parents=True, exist_ok=True)
        with _build_lock(folder):  # one process compiles; the others wait and load its code
            if not (lib.is_file() and names_file.is_file()):
                built = _build_library(build, folder, label, lib, names_file, cc)
    if not (lib.is_file() and names_file.is_file()):  # the C compiler failed: the CasADi VM
        info["seconds"] = time.perf_counter() - t0
        return (built if built is not None else build()), info
    names = json.loads(names_file.read_text())
    funcs = {n: ca.external(n, str(lib)) for n in names}
    info.update(cached=built is None, compiled=True, seconds=time.perf_counter() - t0)
    return funcs, info


@contextlib.contextmanager
def _build_lock(folder: Path):
    """An exclusive lock on ``folder`` across processes (held while one of them compiles)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: concurrent builders each compile (the writes are atomic)
        yield
        return
    with open(folder / ".lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _build_library(build: Callable[[], dict[str, ca.Function]], folder: Path, label: str,
                   lib: Path, names_file: Path, cc: str) -> dict[str, ca.Function]:
    """Build the functions, generate their C code and compile it into ``lib``; returns the
    built functions (when the compiler fails there is no ``lib``, and the caller runs them in
    the CasADi VM)."""
    funcs = build()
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
            return funcs
        os.replace(tmp_lib, lib)  # atomic: a concurrent reader never sees a partial library
    names_tmp = names_file.with_suffix(".tmp")
    names_tmp.write_text(json.dumps(list(funcs)))
    os.replace(names_tmp, names_file)
    return funcs
