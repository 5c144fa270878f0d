"""CasADi SX functions written out as C on vectors of copies, and their library.

:func:`statements` writes one C statement per instruction of an SX function, as CasADi's
own code generator writes them (same operations in the same order), where every work
variable is a vector (GCC's ``vector_size`` extension) holding the values of a few copies:
the copies are innermost, each operation is one vector instruction. Branches of the SX
graph (``if_else_zero``, comparisons, ``fmin``) become bitwise selects, so every copy runs
the same instructions; ``exp``, ``tanh`` and ``pow`` are glibc's vector functions
(libmvec), ``sqrt`` the vector square root (exact, as the scalar one).

:func:`build` compiles a kernel with the project's compile path and cache
(:func:`heatmon_env.compiled.compile_library`, the compiler given by the caller, from
:func:`heatmon_env.compiled.find_compiler`: ``$CC`` or the ``PATH``, never a file): one
function per instruction set (AVX-512: 8 copies per vector, AVX2: 4, SSE2: 2), the first
the CPU has chosen at run time. No ``-ffast-math`` and no contraction into FMA: the only
results that differ from the per-copy compiled functions are those of the vector
``exp``/``tanh``/``pow`` (within a few ulp of the scalar ones); where libmvec is missing,
the library is built again with the scalar functions lane by lane (the per-copy results
to the last bit).
"""

from __future__ import annotations

import ctypes
import logging
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca

from .. import compiled

__all__ = ["CHUNK", "Library", "build", "c_constant", "source", "statements"]

log = logging.getLogger(__name__)

CHUNK = 8  #: the copies are padded to a multiple of this (every vector width divides it)
# -ffp-contract=off: no FMA, the per-copy functions' roundings; -fno-math-errno: the
# lane-by-lane scalar fallback's exp without errno (no value changes)
FLAGS = ["-ffp-contract=off", "-fno-math-errno"]
#: instruction sets compiled into a library: (name, doubles per vector, libmvec letter,
#: the intrinsics' suffix); the first the CPU supports is used
TARGETS = (("avx512f", 8, "e", "512"), ("avx2", 4, "d", "256"), (None, 2, "b", ""))

_BINARY = {ca.OP_ADD: "({0}+{1})", ca.OP_SUB: "({0}-{1})", ca.OP_MUL: "({0}*{1})",
           ca.OP_DIV: "({0}/{1})", ca.OP_LT: "ONE_IF({0}<{1})", ca.OP_LE: "ONE_IF({0}<={1})",
           ca.OP_EQ: "ONE_IF({0}=={1})", ca.OP_NE: "ONE_IF({0}!={1})",
           ca.OP_AND: "ONE_IF(({0}!=ZERO)&({1}!=ZERO))",
           ca.OP_OR: "ONE_IF(({0}!=ZERO)|({1}!=ZERO))",
           ca.OP_IF_ELSE_ZERO: "SEL({0}!=ZERO, {1}, ZERO)",
           ca.OP_POW: "POW({0},{1})", ca.OP_CONSTPOW: "POW({0},{1})",
           # fmin / fmax: a NaN operand gives the other one, as C's fmin / fmax
           ca.OP_FMIN: "SEL(({0}<={1})|({1}!={1}), {0}, {1})",
           ca.OP_FMAX: "SEL(({0}>={1})|({1}!={1}), {0}, {1})"}
_UNARY = {ca.OP_ASSIGN: "{0}", ca.OP_NEG: "(-{0})", ca.OP_SQ: "({0}*{0})",
          ca.OP_TWICE: "(BC(2.)*{0})", ca.OP_INV: "(BC(1.)/{0})", ca.OP_NOT: "ONE_IF({0}==ZERO)",
          ca.OP_FABS: "((V)((I){0} & ABSMASK))", ca.OP_SQRT: "SQRT({0})",
          ca.OP_EXP: "EXP({0})", ca.OP_TANH: "TANH({0})"}


def c_constant(v: float) -> str:
    """A double as a C expression (infinities and NaN included)."""
    v = float(v)
    if math.isnan(v):
        return "(0.0/0.0)"
    if math.isinf(v):
        return "(1.0/0.0)" if v > 0 else "(-1.0/0.0)"
    return repr(v)


def statements(f: ca.Function, read: Sequence[Callable[[int], str]],
               write: Sequence[Callable[[int], str]], indent: str = "") -> list[str]:
    """C statements evaluating the SX function ``f`` on vectors ``V`` of copies.

    Parameters
    ----------
    f : casadi.Function
        An SX function.
    read, write : sequence of callable
        Per input (output) ``i``, the C vector expression (lvalue) of its nonzero ``q``.
    indent : str

    Raises
    ------
    NotImplementedError
        An operation with no C form here (the caller keeps its per-copy path).
    """
    if not f.is_a("SXFunction"):
        raise NotImplementedError(f"lanes: {f.name()} is not an SX function")
    lines = [indent + "V " + ", ".join(f"w{i}" for i in range(f.sz_w())) + ";"]
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        o = f.instruction_output(k)
        i = f.instruction_input(k)
        if op == ca.OP_INPUT:
            lines.append(f"{indent}w{o[0]} = {read[i[0]](i[1])};")
        elif op == ca.OP_OUTPUT:
            lines.append(f"{indent}{write[o[0]](o[1])} = w{i[0]};")
        elif op == ca.OP_CONST:
            lines.append(f"{indent}w{o[0]} = BC({c_constant(f.instruction_constant(k))});")
        elif op in _BINARY:
            lines.append(f"{indent}w{o[0]} = " + _BINARY[op].format(f"w{i[0]}", f"w{i[1]}") + ";")
        elif op in _UNARY:
            lines.append(f"{indent}w{o[0]} = " + _UNARY[op].format(f"w{i[0]}") + ";")
        else:
            raise NotImplementedError(f"lanes: CasADi operation {op} of {f.name()} has no C"
                                      " form here")
    return lines


def _target_prelude(isa: str | None, vw: int, letter: str, suffix: str, simd: bool) -> list[str]:
    """Types and macros of one instruction set (``V``: ``vw`` doubles)."""
    att = f'__attribute__((target("{isa}"))) ' if isa else ""
    V, I = f"hm_v{vw}", f"hm_i{vw}"
    lines = [f"typedef double {V} __attribute__((vector_size({8 * vw})));",
             f"typedef long long {I} __attribute__((vector_size({8 * vw})));",
             f"typedef double {V}u __attribute__((vector_size({8 * vw}), aligned(8)));",
             f"#define V {V}", f"#define I {I}",
             "#define BC(c) ((V){" + ", ".join(["(c)"] * vw) + "})",
             "#define ZERO BC(0.)",
             "#define ONE_IF(m) ((V)((I)BC(1.) & (m)))",
             "#define SEL(m, a, b) ((V)(((I)(a) & (m)) | ((I)(b) & ~(m))))",
             # every lane of a 0/1 vector is 1 (a branch per vector of copies)
             f"#define ALL_SET(a) hm_all_set{vw}(a)",
             "#define ABSMASK ((I)BC(0.) | 0x7fffffffffffffffLL)",
             f"#define LOAD(p) ((V)*(const {V}u*)(p))",
             f"#define STORE(p, v) (*({V}u*)(p) = (v))"]
    lines.append(f"static inline {att}int hm_all_set{vw}({V} a) {{ int r_ = 1;"
                 f" for (int i_ = 0; i_ < {vw}; ++i_) r_ &= a[i_] != 0.; return r_; }}")
    pd = f"_mm{suffix}_sqrt_pd" if suffix else "_mm_sqrt_pd"
    m_t = f"__m{suffix or '128'}d"
    lines.append(f"#define SQRT(a) ((V){pd}(({m_t})(a)))")
    for fn, nargs in (("exp", 1), ("tanh", 1), ("pow", 2)):
        up = fn.upper()
        if simd:
            sym = f"_ZGV{letter}N{vw}{'v' * nargs}_{fn}"
            lines.append(f"{att}{V} {sym}({', '.join([V] * nargs)});")
            lines.append(f"#define {up}(...) {sym}(__VA_ARGS__)")
        else:  # lane by lane, the scalar function
            args = ", ".join(f"a{j}_[i_]" for j in range(nargs))
            params = ", ".join(f"{V} a{j}_" for j in range(nargs))
            lines.append(f"static inline {att}{V} hm_{fn}_{vw}({params}) {{ {V} r_;"
                         f" for (int i_ = 0; i_ < {vw}; ++i_) r_[i_] = {fn}({args});"
                         " return r_; }")
            lines.append(f"#define {up}(...) hm_{fn}_{vw}(__VA_ARGS__)")
    return lines


_UNDEF = ["#undef V", "#undef I", "#undef BC", "#undef ZERO", "#undef ONE_IF", "#undef SEL",
          "#undef ALL_SET",
          "#undef ABSMASK", "#undef LOAD", "#undef STORE", "#undef SQRT", "#undef EXP",
          "#undef TANH", "#undef POW"]


def source(body: Callable[[int], list[str]], signature: str, call: str,
           simd: bool = True) -> str:
    """A kernel's C file: ``body(vw)`` (the statements of ``static void NAME(signature)``
    on vectors ``V`` of ``vw`` copies) once per instruction set, and
    ``heatmon_kernel(isa, signature)`` calling the one numbered ``isa``
    (:data:`TARGETS`; ``heatmon_kernel_isa()`` gives the CPU's)."""
    src = ["/* generated: vectors of copies */", "#include <immintrin.h>",
           "double exp(double);", "double tanh(double);", "double pow(double, double);"]
    for isa, vw, letter, suffix in TARGETS:
        att = f'__attribute__((target("{isa}"))) ' if isa else ""
        src += _target_prelude(isa, vw, letter, suffix, simd)
        src += [f"{att}static void run_{isa or 'base'}({signature}) {{", *body(vw), "}"]
        src += _UNDEF
    src += ["int heatmon_kernel_isa(void) {", "  __builtin_cpu_init();"]
    src += [f'  if (__builtin_cpu_supports("{isa}")) return {r};'
            for r, (isa, *_) in enumerate(TARGETS[:-1])]
    src += [f"  return {len(TARGETS) - 1};", "}",
            f"void heatmon_kernel(int isa, {signature}) {{"]
    src += [f"  if (isa == {r}) {{ run_{isa or 'base'}({call}); return; }}"
            for r, (isa, *_) in enumerate(TARGETS)]
    src += ["}", ""]
    return "\n".join(src)


class Library:
    """A loaded kernel library: ``lib(*args)`` runs it on the CPU's instruction set.

    Attributes
    ----------
    simd : bool
        Whether libmvec's vector functions are in use (False: the scalar ones).
    isa : str
        ``"avx512f"``, ``"avx2"`` or ``"base"`` (SSE2).
    path : Path
    """

    def __init__(self, path: Path, simd: bool, n_args: int) -> None:
        self.path, self.simd = path, simd
        self._lib = ctypes.CDLL(str(path))
        self._run = self._lib.heatmon_kernel
        self._run.restype = None
        self._run.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * (n_args - 1) + [ctypes.c_long]
        self.isa_index = int(self._lib.heatmon_kernel_isa())
        self.isa = TARGETS[self.isa_index][0] or "base"

    def __call__(self, *args: int) -> None:
        self._run(self.isa_index, *args)


def build(name: str, body: Callable[[int], list[str]], signature: str, call: str,
          n_args: int, compiler: str, simd: bool | None = None) -> Library:
    """Compile (or load from the cache) the kernel ``body`` (:func:`source`) and load it:
    with libmvec first, else with the scalar math functions (``simd`` True / False: only
    that one).

    Raises
    ------
    RuntimeError
        Neither library could be built and loaded.
    """
    errors = []
    for vec in ((True, False) if simd is None else (simd,)):
        try:
            src = source(body, signature, call, vec)
            lib = compiled.compile_library(name, {f"{name}.c": src}, FLAGS,
                                           compiled.cache_root() / "vector", compiler)
            return Library(lib, vec, n_args)
        except (OSError, RuntimeError) as err:  # libmvec missing: the scalar exp
            errors.append(str(err))
            log.info("kernel %s (simd=%s): %s", name, vec, err)
    raise RuntimeError(f"kernel {name}: " + "; ".join(errors))
