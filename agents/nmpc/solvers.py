"""Solvers of the NMPC's NLP: options, ``sqpmethod``/``ipopt`` construction, JIT, cache.

:func:`build_problem` turns a :class:`~agents.nmpc.structure.ProblemStructure` into a
:class:`Problem` (the formulation with its solver, cost-term and candidate-scoring
functions) once per structure and process; :func:`clear_cache` forgets them.

With ``derivatives="compiled"`` (the default) both solvers take the NLP's functions
from :mod:`~agents.nmpc.compiled`: ``f, g`` and their exact derivatives from one
compiled sweep (``sqpmethod``: ``jac_fg``, ``hess_lag``; Ipopt: ``grad_f``, ``jac_g``,
``hess_lag``), and ``solver="rti"`` adds the one-call SQP iteration of
:mod:`~agents.nmpc.rti` (the full ``sqp`` solver is its fallback). With
``derivatives="casadi"`` the solver differentiates the symbolic NLP itself, and
``jit`` generates the solver's functions as C in a temporary folder, compiled once with
the system C compiler and kept in an on-disk cache keyed by the source's hash.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca

from .compiled import NLPFunctions, cache_dir, find_compiler, nlp_library, run_compiler
from .formulation import Formulation, formulate
from .structure import ProblemStructure
from .warm_start import candidate_scorer

__all__ = ["ACCEPTED_STATUSES", "Problem", "build_problem", "clear_cache", "jit_cache_dir",
           "nlp_key", "quiet_stdout", "solver_options"]

_log = logging.getLogger(__name__)

#: Statuses that count as a solved problem besides the solver's own ``success`` flag:
#: sqpmethod stops with this one when the step has vanished at a KKT point.
ACCEPTED_STATUSES = frozenset({"Search_Direction_Becomes_Too_Small"})


@dataclass(eq=False)
class Problem:
    """A built NLP: its structure and formulation, the solver and helper functions.

    Attributes
    ----------
    structure : ProblemStructure
    formulation : Formulation
        Bounds, parameter layout and the Bernstein matrices of the parameters.
    solver : casadi.Function
        ``nlpsol`` of the formulation; with ``solver="rti"`` (the fallback of the
        real-time iteration) built on its first use, by ``make_solver``.
    terms : casadi.Function
        ``(x, p) -> `` the cost terms :data:`~agents.nmpc.formulation.COST_TERMS`.
    scorer : casadi.Function
        Cost and constraints of several initial guesses at once (the warm start's).
    jit_used : bool
        Whether ``solver`` runs compiled code.
    functions : NLPFunctions or None
        The compiled (or, without a compiler, interpreted) derivative sweep and, for
        ``solver="rti"``, the real-time iteration ``functions["rti"]``; None with
        ``derivatives="casadi"``.
    """

    structure: ProblemStructure
    formulation: Formulation
    make_solver: Callable[[], ca.Function]
    terms: ca.Function
    scorer: ca.Function
    jit_used: bool = False
    functions: NLPFunctions | None = None
    _solver: ca.Function | None = field(default=None, init=False, repr=False)

    @property
    def solver(self) -> ca.Function:
        """The full solver (made on the first read)."""
        if self._solver is None:
            self._solver = self.make_solver()
        return self._solver

    @property
    def compiled(self) -> bool:
        """Whether the problem's functions run compiled code (derivatives or JIT)."""
        return self.jit_used or bool(self.functions and self.functions.compiled)


_CACHE: dict[ProblemStructure, Problem] = {}
_FUNCTIONS: dict[ProblemStructure, NLPFunctions] = {}


def clear_cache() -> None:
    """Forget every built NMPC problem (the on-disk cache of compiled code is kept)."""
    _CACHE.clear()
    _FUNCTIONS.clear()


def nlp_key(st: ProblemStructure) -> ProblemStructure:
    """``st`` without its solver settings: the key of the NLP's functions."""
    return dataclasses.replace(st, solver="sqp", max_iter=1, jit=False, hessian="exact",
                               solver_options="{}")


def build_problem(st: ProblemStructure) -> Problem:
    """Build (or fetch from the process-wide cache) the problem of one structure."""
    hit = _CACHE.get(st)
    if hit is not None:
        return hit
    form = formulate(st)
    hess = _gauss_newton_hessian(st, form) if st.hessian == "gauss-newton" else None
    if st.derivatives == "casadi":
        nlp = {"x": form.x, "p": form.p, "f": form.f, "g": form.g}
        solver, jit_used = _make_solver(st, nlp, hess)
        terms = ca.Function("nmpc_terms", [form.x, form.p], [form.terms])
        prob = Problem(st, form, lambda: solver, terms, candidate_scorer(form), jit_used)
    else:
        key = nlp_key(st)
        funcs = _FUNCTIONS.get(key)
        if funcs is None:
            funcs = _FUNCTIONS[key] = nlp_library(st, form, compiled=find_compiler() is not None
                                                   or _warn_no_compiler())
        def make_solver(funcs: NLPFunctions = funcs) -> ca.Function:
            return _make_sweep_solver(st, form, funcs, hess)

        prob = Problem(st, form, make_solver, funcs["terms"], funcs["fg_map"], False, funcs)
        # the real-time iteration's fallback is built when it is first needed, unless
        # options were given (built now, so that a bad one fails at reset)
        if st.solver != "rti" or st.solver_options != "{}":
            prob.solver  # noqa: B018
    _CACHE[st] = prob
    return prob


def _warn_no_compiler() -> bool:
    warnings.warn("nmpc: no C compiler ($CC, gcc or cc on PATH); the NLP's derivatives run "
                  "interpreted (several times slower)", RuntimeWarning, stacklevel=4)
    return False


def _make_sweep_solver(st: ProblemStructure, form: Formulation, funcs: NLPFunctions,
                       hess: ca.Function | None) -> ca.Function:
    """``nlpsol`` over the sweep's functions: ``f, g`` and the derivatives given as options."""
    x = ca.MX.sym("x", form.lbx.size)
    p = ca.MX.sym("p", form.n_p)
    plugin, opts = solver_options(st)

    def oracle(name: str) -> ca.Function:
        fn = funcs[name]
        if funcs.compiled:  # the solver builds (never evaluates) a gradient of the oracle
            fn = ca.external(fn.name(), str(funcs.library), {"enable_fd": True})
        return fn

    if plugin == "ipopt":  # Ipopt evaluates f and g apart; g holds no heat
        f, g = oracle("f")(x, p), oracle("g")(x, p)
    else:
        f, g = oracle("fg")(x, p)
    opts["calc_lam_p"] = False
    if plugin == "ipopt":
        opts.update(grad_f=funcs["grad_f"], jac_g=funcs["jac_g"],
                    hess_lag=hess if hess is not None else funcs["hess_lag_triu"])
    else:
        opts.update(jac_fg=funcs["jac_fg"],
                    hess_lag=hess if hess is not None else funcs["hess_lag"])
    with quiet_stdout():
        return ca.nlpsol("nmpc", plugin, {"x": x, "p": p, "f": f, "g": g}, opts)


def solver_options(st: ProblemStructure) -> tuple[str, dict[str, Any]]:
    """The ``nlpsol`` plugin and its options for ``st`` (the settings' own merged in).

    ``solver="rti"`` gets the ``sqp`` options: its full solver is the fallback.
    """
    extra = st.extra_solver_options
    if st.solver == "ipopt":
        opts: dict[str, Any] = {
            "print_time": False,
            "error_on_fail": False,
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "linear_solver": "mumps",
                "hessian_approximation": "exact",
                "max_iter": st.max_iter,
                "tol": 1e-6,
                "acceptable_tol": 1e-4,
                "acceptable_iter": 3,
                "warm_start_init_point": "yes",
                "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6,
                "mu_init": 1e-3,
                "mu_strategy": "monotone",
            },
        }
        opts["ipopt"].update({k.removeprefix("ipopt."): v for k, v in extra.items()
                              if k.startswith("ipopt.")})
        opts.update({k: v for k, v in extra.items() if not k.startswith("ipopt.")})
        return "ipopt", opts
    opts = {
        "qpsol": "qpoases",
        "qpsol_options": {"printLevel": "none", "error_on_fail": False, "sparse": False},
        "convexify_strategy": "eigen-clip",
        "max_iter_ls": 10,  # the default 3 lets the active set cycle (measured)
        "hessian_approximation": "exact",
        "max_iter": st.max_iter,
        "tol_pr": 1e-6,
        "tol_du": 1e-2,  # absolute, on a cost of order 1e3
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        "error_on_fail": False,
    }
    opts.update(extra)
    return "sqpmethod", opts


def _gauss_newton_hessian(st: ProblemStructure, form: Formulation) -> ca.Function:
    """``hess_lag`` of ``f = ||r||^2 + SLACK_L1 s``: ``2 lam_f J_r^T J_r``, constraints dropped."""
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", form.g.numel())
    jac = ca.jacobian(form.residuals, form.x)
    hmat = 2 * lam_f * ca.mtimes(jac.T, jac)
    hmat = ca.triu(hmat) if st.solver == "ipopt" else ca.densify(hmat)
    return ca.Function("nmpc_hess_gn", [form.x, form.p, lam_f, lam_g], [hmat])


class quiet_stdout:
    """Silence C-level stdout while a solver is constructed.

    qpOASES prints its licence banner from C when a solver's memory is made and has no
    option against it; file descriptor 1 is pointed at the null device for that only
    and restored at once.
    """

    def __enter__(self) -> None:
        try:
            sys.stdout.flush()
            self._fd = os.dup(1)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            self._fd = None

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.dup2(self._fd, 1)
            os.close(self._fd)


def _make_solver(st: ProblemStructure, nlp: dict, hess: ca.Function | None
                 ) -> tuple[ca.Function, bool]:
    plugin, opts = solver_options(st)
    if hess is not None:
        opts["hess_lag"] = hess
    with quiet_stdout():
        solver = ca.nlpsol("nmpc", plugin, nlp, opts)
    if not st.jit:
        return solver, False
    try:
        lib = _jit_library(solver)
    except Exception as err:  # noqa: BLE001  (no compiler, compile error: fall back)
        warnings.warn(f"nmpc jit: compilation failed ({err}); using the interpreted problem",
                      RuntimeWarning, stacklevel=4)
        return solver, False
    with quiet_stdout():
        return ca.nlpsol("nmpc", plugin, str(lib), opts), True


def jit_cache_dir() -> Path:
    """Where compiled problems are kept: ``$HEATMON_CACHE/nmpc`` (default ``~/.cache/heatmon``)."""
    return cache_dir()


def _generate_source(solver: ca.Function, folder: Path) -> Path:
    """C source of the NLP's functions in ``folder`` (what ``generate_dependencies`` writes).

    The generator is given the folder as its prefix, so the working directory of the
    process is left alone.
    """
    gen = ca.CodeGenerator("nmpc_nlp.c", {})
    gen.add(solver.oracle())
    for name in solver.get_function():
        gen.add(solver.get_function(name))
    return Path(gen.generate(str(folder) + os.sep))


def _jit_library(solver: ca.Function) -> Path:
    """Compile the NLP's functions once into the on-disk cache; the library's path."""
    cc = find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler (gcc/cc) on PATH")
    opt = os.environ.get("HEATMON_JIT_OPT", "-O1")
    timeout = float(os.environ.get("HEATMON_JIT_TIMEOUT", "900"))
    cache = jit_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="heatmon_jit_") as tmp:
        src = _generate_source(solver, Path(tmp))
        digest = hashlib.sha1(src.read_bytes() + ca.__version__.encode()).hexdigest()[:16]
        lib = cache / f"nmpc_{digest}.so"
        if lib.exists():
            _log.debug("nmpc jit: loading the cached %s", lib)
            return lib
        _log.info("nmpc jit: compiling %s (%s, %.1f MB of C; may take minutes)", lib.name, opt,
                  src.stat().st_size / 1e6)
        cmd = [cc, opt, "-fPIC", "-shared", src.name, "-o", "nmpc_nlp.so"]
        run_compiler(cmd, tmp, timeout)
        # copied next to its final name, then renamed: a reader never sees half a file
        part = cache / f".nmpc_{digest}.{os.getpid()}.so"
        shutil.copyfile(Path(tmp, "nmpc_nlp.so"), part)
        os.replace(part, lib)
    return lib
