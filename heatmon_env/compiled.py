"""Compiling generated C into an on-disk cache of shared libraries.

:func:`compile_library` compiles C sources once with the system C compiler into a folder
of :func:`cache_root` (``$HEATMON_CACHE``, default ``~/.cache/heatmon``), keyed by the
hash of the sources, the flags and the CasADi version, so an unchanged function loads
its cached library. Used by the batched env's compiled period
(:mod:`heatmon_env.vector.compiled_period`) and by the NMPC's derivative library.
No ``-ffast-math``: it would change results (and NaN handling) against the interpreted
functions.
"""

from __future__ import annotations

import hashlib
import logging
import os
import resource
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

__all__ = ["cache_root", "cached_library", "compile_library", "find_compiler", "run_compiler"]

_log = logging.getLogger(__name__)


def cache_root() -> Path:
    """The cache of compiled functions: ``$HEATMON_CACHE`` (default ``~/.cache/heatmon``)."""
    return Path(os.environ.get("HEATMON_CACHE", Path.home() / ".cache" / "heatmon"))


def find_compiler() -> str | None:
    """The C compiler: ``$CC``, else ``gcc`` or ``cc`` on the ``PATH``; None if there is none."""
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if cc is None or (os.sep in cc and not os.access(cc, os.X_OK)):
        return None
    return cc


def run_compiler(cmd: list[str], cwd: str | Path, timeout: float) -> None:
    """Run a compiler command in ``cwd`` (never the process's own working directory).

    Raises
    ------
    RuntimeError
        The compiler failed (its last error lines) or took longer than ``timeout`` s (it is
        killed with its children).
    """
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # the compiler and its children
        proc.wait()
        raise RuntimeError(f"{cmd[0]} took longer than {timeout} s") from None
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[0]} failed: {err.decode(errors='replace')[-300:]}")


def _library_path(name: str, sources: dict[str, str], flags: list[str], cache: Path,
                  opt: str, libs: list[str]) -> Path:
    """Where the library of these sources, flags and CasADi version lives in ``cache``."""
    h = hashlib.sha1()
    for key in sorted(sources):
        h.update(key.encode() + b"\0" + sources[key].encode() + b"\0")
    h.update(" ".join([opt, *flags, *libs, ca.__version__]).encode())
    return cache / f"{name}_{h.hexdigest()[:16]}.so"


def cached_library(name: str, sources: dict[str, str], flags: list[str], cache: Path,
                   opt: str = "-O2", libs: list[str] | None = None) -> Path | None:
    """The library :func:`compile_library` made earlier from the same arguments, or None
    (nothing is compiled)."""
    lib = _library_path(name, sources, flags, cache, opt, list(libs or []) + ["-lm"])
    return lib if lib.exists() else None


def compile_library(name: str, sources: dict[str, str], flags: list[str], cache: Path,
                    compiler: str, opt: str = "-O2", libs: list[str] | None = None,
                    stats: dict[str, float] | None = None, timeout: float | None = None) -> Path:
    """Compile ``sources`` (file name -> C text) into a cached shared library.

    Parameters
    ----------
    name : str
        Stem of the library's file name.
    sources : dict of str
        The C files, compiled together.
    flags : list of str
        Extra compiler flags (include directories).
    cache : Path
        The folder of compiled libraries (created if missing).
    compiler : str
        The C compiler (:func:`find_compiler`).
    opt : str
        Optimisation flag.
    libs : list of str, optional
        Static libraries or ``-l`` flags to link (``-lm`` is always added).
    stats : dict, optional
        Filled with ``compile_cpu_s``, the compiler's CPU time (0 for a cached library).
    timeout : float, optional
        Seconds before the compiler is killed; default ``$HEATMON_JIT_TIMEOUT`` or 900.

    Returns
    -------
    Path
        The library in ``cache``.

    Raises
    ------
    RuntimeError
        If the compiler fails or takes longer than ``timeout``.
    """
    libs = list(libs or []) + ["-lm"]
    if timeout is None:
        timeout = float(os.environ.get("HEATMON_JIT_TIMEOUT", "900"))
    lib = _library_path(name, sources, flags, cache, opt, libs)
    digest = lib.stem.rsplit("_", 1)[1]
    if stats is not None:
        stats["compile_cpu_s"] = 0.0
    if lib.exists():
        _log.debug("loading the cached %s", lib)
        return lib
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="heatmon_cc_") as tmp:
        for key, text in sources.items():
            Path(tmp, key).write_text(text)
        size = sum(len(t) for t in sources.values()) / 1e6
        _log.info("compiling %s (%s, %.2f MB of C)", lib.name, opt, size)
        cmd = [compiler, opt, "-fPIC", "-shared", *flags, *sorted(sources), *libs, "-o", "out.so"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        run_compiler(cmd, tmp, timeout)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if stats is not None:
            stats["compile_cpu_s"] = (after.ru_utime + after.ru_stime
                                      - before.ru_utime - before.ru_stime)
        # copied next to its final name, then renamed: a reader never sees half a file
        part = cache / f".{name}_{digest}.{os.getpid()}.so"
        shutil.copyfile(Path(tmp, "out.so"), part)
        os.replace(part, lib)
    return lib
