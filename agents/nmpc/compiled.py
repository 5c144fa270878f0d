"""Compiling generated C into the on-disk cache, and the NLP's compiled functions.

:func:`compile_library` (:mod:`heatmon_env.compiled`) compiles C sources once with the
system C compiler into
``$HEATMON_CACHE/nmpc`` (default ``~/.cache/heatmon/nmpc``), keyed by the hash of the
sources, the flags and the CasADi version, so an unchanged problem loads its cached
library. :func:`nlp_library` generates the derivative sweep of
:mod:`~agents.nmpc.derivatives` (and the one-call SQP iteration of
:mod:`~agents.nmpc.rti` and the warm start's scoring of :mod:`~agents.nmpc.score`) as C, compiles it (``-O2``, a few seconds) and loads each
function with ``casadi.external``. Without a compiler, or if compiling fails, one
warning is issued and the same functions run interpreted in CasADi's virtual machine.
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from heatmon_env.compiled import cache_root, find_compiler, run_compiler
from heatmon_env.compiled import compile_library as _compile

from .derivatives import nlp_functions
from .formulation import Formulation
from .structure import ProblemStructure

__all__ = ["NLPFunctions", "cache_dir", "compile_library", "daqp_paths", "find_compiler",
           "nlp_library", "run_compiler"]

_log = logging.getLogger(__name__)

#: The functions of :func:`~agents.nmpc.derivatives.nlp_functions` kept in a library.
FUNCTIONS = ("fg", "f", "g", "jac_fg", "grad_f", "jac_g", "hess_lag", "hess_lag_triu", "terms",
             "fg_map", "derivs")


def cache_dir() -> Path:
    """Where compiled problems are kept: ``$HEATMON_CACHE/nmpc`` (default ``~/.cache/heatmon``)."""
    return cache_root() / "nmpc"


def daqp_paths() -> tuple[Path, Path] | None:
    """DAQP's headers and static library as shipped inside the ``casadi`` package, or None."""
    root = Path(ca.__file__).parent
    inc, lib = root / "include" / "daqp", root / "libdaqpstat.a"
    return (inc, lib) if (inc / "api.h").exists() and lib.exists() else None


def compile_library(name: str, sources: dict[str, str], flags: list[str],
                    libs: list[str] | None = None, opt: str | None = None,
                    stats: dict[str, float] | None = None) -> Path:
    """Compile ``sources`` (file name -> C text) into a cached shared library in
    :func:`cache_dir` (:func:`heatmon_env.compiled.compile_library`).

    Parameters
    ----------
    name : str
        Stem of the library's file name.
    sources : dict of str
        The C files, compiled together.
    flags : list of str
        Extra compiler flags (include directories).
    libs : list of str, optional
        Static libraries or ``-l`` flags to link.
    opt : str, optional
        Optimisation flag; default ``$HEATMON_NMPC_OPT`` or ``-O2``.
    stats : dict, optional
        Filled with ``compile_cpu_s``, the compiler's CPU time (0 for a cached library).

    Returns
    -------
    Path
        The library in :func:`cache_dir`.

    Raises
    ------
    RuntimeError
        Without a compiler, if it fails, or if it takes longer than
        ``$HEATMON_JIT_TIMEOUT`` seconds (default 900).
    """
    cc = find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler ($CC, gcc or cc on PATH)")
    opt = opt or os.environ.get("HEATMON_NMPC_OPT", "-O2")
    return _compile(name, sources, flags, cache_dir(), cc, opt, libs, stats)


def _rest_at_o1(src: str) -> str:
    """``src`` with the functions of the NLP's small part (``nmpc_rest*``) compiled at -O1.

    Their straight-line SX code (for a UGV the heading RK4 and its derivatives, some
    10^4 lines) takes most of ``-O2``'s compile time and a negligible share of the run
    time, which the heat sweep's small loops take: each is tagged with GCC's
    ``optimize`` attribute, found by the comment CasADi writes above it.
    """
    lines = src.split("\n")
    for i in range(len(lines) - 1):
        if lines[i].startswith("/* nmpc_rest") and lines[i + 1].startswith("static int "):
            lines[i + 1] = '__attribute__((optimize("O1"))) ' + lines[i + 1]
    return "\n".join(lines)


@dataclass
class NLPFunctions:
    """The NLP's functions of one structure, compiled or interpreted.

    Attributes
    ----------
    functions : dict of casadi.Function
        :data:`FUNCTIONS` and, when built with it, ``rti``
        (:func:`~agents.nmpc.rti.rti_function`); compiled, also ``score``
        (:mod:`~agents.nmpc.score`).
    compiled : bool
        Whether they run compiled code.
    library : Path or None
        The shared library they were loaded from.
    compile_time : float
        Wall seconds spent generating the C and compiling it (or loading it from the
        cache).
    compile_cpu : float
        The compiler's CPU seconds (0 when the library came from the cache).
    symbolic : dict of casadi.Function
        The functions before compilation (:func:`~agents.nmpc.derivatives.nlp_functions`).
    """

    functions: dict[str, ca.Function]
    compiled: bool
    library: Path | None = None
    compile_time: float = 0.0
    compile_cpu: float = 0.0
    symbolic: dict[str, ca.Function] = field(default_factory=dict)

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]


def nlp_library(st: ProblemStructure, form: Formulation, compiled: bool = True) -> NLPFunctions:
    """The NLP's functions of ``st``: compiled into the cache, or interpreted.

    Parameters
    ----------
    compiled : bool
        Compile (or load from the cache); False keeps them interpreted.

    Warns
    -----
    RuntimeWarning
        Once per structure, when compiling was asked for and is not possible.
    """
    from .act_c import act_c_source
    from .rti import rti_c_source, rti_python
    from .score import score_c_source
    from .warm_start import N_CANDIDATES

    sym = nlp_functions(st, form)
    if not compiled:
        return NLPFunctions({**sym, "rti": rti_python(st, form, sym)}, False, symbolic=sym)
    t0 = time.perf_counter()
    try:
        daqp = daqp_paths()
        if daqp is None:
            raise RuntimeError("DAQP's headers and library are not in the casadi package")
        with tempfile.TemporaryDirectory(prefix="heatmon_gen_") as tmp:
            gen = ca.CodeGenerator("nmpc_nlp.c", {"with_header": False})
            for name in FUNCTIONS:
                gen.add(sym[name])
            src = Path(gen.generate(str(tmp) + os.sep)).read_text()
        sources = {"nmpc_nlp.c": _rest_at_o1(src), "nmpc_rti.c": rti_c_source(st, form, sym),
                   "nmpc_score.c": score_c_source(form, N_CANDIDATES),
                   "nmpc_act.c": act_c_source(st, form, N_CANDIDATES)}
        stats: dict[str, float] = {}
        lib = compile_library("nmpc_nlp", sources, [f"-I{daqp[0]}"], [str(daqp[1])],
                              stats=stats)
    except Exception as err:  # noqa: BLE001  (no compiler, compile error: fall back)
        warnings.warn(f"nmpc: compiling the NLP's derivatives failed ({err}); using the "
                      "interpreted functions (several times slower)", RuntimeWarning,
                      stacklevel=3)
        return NLPFunctions({**sym, "rti": rti_python(st, form, sym)}, False, symbolic=sym)
    funcs = {name: ca.external(sym[name].name(), str(lib)) for name in FUNCTIONS}
    funcs["rti"] = ca.external("nmpc_rti", str(lib))
    funcs["score"] = ca.external("nmpc_score", str(lib))  # the warm start's (agents.nmpc.score)
    funcs["act"] = ca.external("nmpc_act", str(lib))  # the whole act (agents.nmpc.act_c)
    return NLPFunctions(funcs, True, lib, time.perf_counter() - t0, stats["compile_cpu_s"],
                        symbolic=sym)
