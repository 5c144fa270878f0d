"""The world's control period for all copies in one kernel, the copies innermost.

Generated from the one-source definitions (:mod:`.lanes` writes their SX instructions out
as C): one physics step of the team, :func:`heatmon_env.period.build_uav_step` (references
(1), trackers (27), the CBF-QP (22)-(25) with every robot's exact part solution,
:meth:`heatmon_env.safety.SafetyFilter.symbolic_filter`, bound (25), plants (26)) with the
true-distance monitor and the safety counters (``heatmon_env.period._physics_step_body``),
then one RK4 step of the heats (``heatmon_env.period._heat_step`` on
:func:`heatmon_env.heat.rk4_heats_casadi`, (4)-(6), (36), and the trapezoid of
``xi^T H xi``). Per chunk of copies the kernel runs the ``n_sub`` physics steps, then the
``n_sub`` heat steps on the planar positions they left, as
:func:`heatmon_env.period.build_uav_period` composes the same two functions.

The physics step is split at the robots' exact QP parts (:class:`_QPSplit`): the step's
expressions up to the parts' arguments, then per robot its first candidate alone
(:func:`heatmon_env.safety.exact_qp.first_candidate`, the clipped point) and, only for a
vector of copies where that candidate is not certified for every copy (one of the
robot's rows is violated there), all its candidates; then the rest of the step on the
parts' results. Within a vector every candidate is evaluated (selects, no branches),
the expanded period's expressions, so positions, velocities and the safety counters are
the per-copy compiled period's to the last bit; the heats differ from it by the vector
``exp``/``tanh`` only (``tests/test_period_kernel.py``).

:class:`PeriodKernel` has the interface of
:class:`heatmon_env.vector.compiled_period.MappedPeriod` (``z`` (B, nz) in, ``out``
(B, n_out) out, the period's packing), so the batch runs either.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from ..period import _heat_step, _physics_step_body, build_uav_step, reference_weights
from ..safety.exact_qp import _local_qp, first_candidate
from . import lanes

__all__ = ["PeriodKernel", "period_kernel_body"]

#: SX instructions of one physics step above which the kernel is not generated (its C would
#: take minutes to compile; large teams keep the mapped per-copy period): three UAVs with
#: a safety layer have ~5,300
MAX_INSTRUCTIONS = 40_000
SIGNATURE = "const double* restrict z, const double* restrict W, double* restrict out, long bp"
CALL = "z, W, out, bp"


class _QPSplit:
    """Stands for the robots' exact QP parts in :func:`build_uav_step` (``qp``): symbols
    for their results, and the parts' arguments recorded."""

    def __init__(self) -> None:
        self.inputs: list = []
        self.parts: list = []  # (dim, n_rows, args)
        self.step_inputs: list = []

    def __call__(self, e: int, dim: int, n_rows: int, args: tuple) -> tuple:
        found, x = ca.SX.sym(f"qp_found_{e}"), ca.SX.sym(f"qp_x_{e}", dim)
        self.inputs += [found, x]
        self.parts.append((dim, n_rows, args))
        return found, x

    def bind(self, inputs: list) -> None:
        self.step_inputs = inputs

    def functions(self, n: int, nx: int) -> tuple[ca.Function, list, list]:
        """``(pre, full, first)``: ``pre (x (nx), w (12)) -> (the parts' varying
        arguments)`` on the physics-step body's state, per part the function of its
        varying arguments giving all candidates' ``(found, x)`` and the first's
        ``(certified, x)``. Constant arguments stay constants and a repeated one is one
        variable, so the parts simplify as where they are inlined into the step."""
        pre_out, full, first = [], [], []
        for dim, n_rows, args in self.parts:
            seen: dict[int, ca.SX] = {}
            varying = []
            arg_syms = []
            for arg in args:
                arg = ca.SX(arg)
                nz = []
                for k in range(arg.nnz()):
                    el = arg.nz[k]
                    if not el.is_constant():
                        key = el.element_hash()
                        if key not in seen:
                            seen[key] = ca.SX.sym(f"a{len(seen)}")
                            varying.append(el)
                        el = seen[key]
                    nz.append(el)
                arg_syms.append(ca.SX(arg.sparsity(), ca.vertcat(*nz)) if nz
                                else ca.SX(arg.sparsity()))
            v = ca.vertcat(*seen.values()) if seen else ca.SX(0, 1)
            for fs, f in ((full, _local_qp(dim, n_rows)), (first, first_candidate(dim, n_rows))):
                fs.append(ca.Function(f"qp_{f.name()}", [v],
                                      [ca.densify(o) for o in f(*arg_syms)]))
            pre_out += varying
        p, v, cps, w = self.step_inputs
        args = ca.Function("qp_args", [p, v, cps, w], [ca.vertcat(*pre_out)])
        xs, ws = ca.SX.sym("x", nx), ca.SX.sym("w", 12)
        P, V = ca.reshape(xs[:3 * n], 3, n), ca.reshape(xs[3 * n:6 * n], 3, n)
        pre = ca.Function("qp_pre", [xs, ws], [args(P, V, ca.reshape(xs[6 * n:18 * n], 12, n),
                                                    ws)])
        return pre, full, first


def period_kernel_body(world) -> tuple[Callable[[int], list[str]], dict]:
    """The kernel's C statements for ``world`` (a :class:`heatmon_env.world.World` of a
    UAV team), as a function of the vector width, and its layout: ``nx`` (physics state),
    ``acc`` (accumulators: names, start values), ``W`` (the reference weights, (n_sub, 12)).

    Inputs ``z[v * bp + e]``: the period's packing (``xi0 (m), p (3 n), v (3 n), control
    points (12 n), poi (2 m), gains (6 m), h (m)``); output ``out[v * bp + e]``: the
    physics state at the end (``p, v, control points, accumulators``), then ``xi_end,
    cost``.
    """
    team, m, n, n_sub, dt = world.team, world.m, world.n, world.n_sub, world.dt
    safety = world.safety if world.use_safety and world.safety.n_var > 0 else None
    split = _QPSplit() if safety is not None else None
    step = build_uav_step(team, dt, safety, qp=split)  # SX, the QP parts apart
    body, acc = _physics_step_body(step, n, world.monitor, safety)
    nx = body.nnz_in(0)
    pre, full, first = split.functions(n, nx) if split is not None else (None, [], [])
    size = body.n_instructions() + sum(f.n_instructions() for f in full + first)
    if size > MAX_INSTRUCTIONS:
        raise NotImplementedError(f"period kernel: {size} instructions per"
                                  f" physics step (more than {MAX_INSTRUCTIONS})")
    heat = _heat_step(m, n, dt)
    n_pos = 2 * n * (2 * n_sub + 1)
    acc0 = np.concatenate([a for _, a in acc]) if acc else np.zeros(0)
    o_tail = m + 18 * n
    ind = "      "
    # the QP parts: arguments qa (part e's from qa[a_off[e]]), results qo (found, x)
    qp, a_off, o_off, read_qo = [], 0, 0, []
    if pre is not None:
        qp += ["      {", *lanes.statements(pre, [lambda q: f"x[{q}]", lambda q: f"BC(pw[{q}])"],
                                            [lambda q: f"qa[{q}]"], ind + "  "), "      }"]
    for f_all, f_first in zip(full, first):
        dim = f_all.nnz_out(1)
        rd = [lambda q, a=a_off: f"qa[{a} + {q}]"]
        wr = [lambda q, o=o_off: f"qo[{o}]", lambda q, o=o_off: f"qo[{o + 1} + {q}]"]
        qp += ["      {", *lanes.statements(f_first, rd, wr, ind + "  "), "      }",
               f"      if (!ALL_SET(qo[{o_off}])) {{",  # a copy's rows violated: all candidates
               *lanes.statements(f_all, rd, wr, ind + "  "), "      }"]
        read_qo += [lambda q, o=o_off: f"qo[{o}]", lambda q, o=o_off: f"qo[{o + 1} + {q}]"]
        a_off += f_all.nnz_in(0)
        o_off += 1 + dim
    phys = lanes.statements(
        body, [lambda q: f"x[{q}]", lambda q: f"BC(pw[{q}])", *read_qo],
        [lambda q: f"xn[{q}]", lambda q: f"pos[{2 * n}*(2*k + 1) + {q}]"], ind)
    # heat step k reads instants 2k, 2k+1 (start, middle) and 2k+1, 2k+2 (middle, end)
    heats = lanes.statements(
        heat, [lambda q: f"hx[{q}]", lambda q: f"pos[{4 * n}*k + {q}]",
               lambda q: f"pos[{4 * n}*k + {2 * n + q}]", lambda q: f"LOAD(pp + {q}*bp)",
               lambda q: f"LOAD(pg + {q}*bp)", lambda q: f"LOAD(ph + {q}*bp)"],
        [lambda q: f"hn[{q}]"], ind)

    def lines(vw: int) -> list[str]:
        out = [f"  for (long e0 = 0; e0 < bp; e0 += {vw}) {{",
               f"    V x[{nx}], xn[{nx}], pos[{n_pos}], hx[{m + 1}], hn[{m + 1}];",
               f"    V qa[{max(a_off, 1)}], qo[{max(o_off, 1)}];",
               f"    for (int i = 0; i < {18 * n}; ++i) x[i] = LOAD(z + ({m} + i)*bp + e0);"]
        out += [f"    x[{18 * n + i}] = BC({lanes.c_constant(a)});"  # fmin's start: +inf
                for i, a in enumerate(acc0)]
        out += [(f"    for (int j = 0; j < {n}; ++j) {{ pos[2*j] = x[3*j];"  # instant 0
                 " pos[2*j + 1] = x[3*j + 1]; }"),
                f"    for (int k = 0; k < {n_sub}; ++k) {{",
                "      const double* pw = W + 12*k;",
                *qp,
                "      {", *phys, "      }",
                f"      for (int i = 0; i < {nx}; ++i) x[i] = xn[i];",
                "    }",
                f"    for (int i = 0; i < {m}; ++i) hx[i] = LOAD(z + i*bp + e0);",
                f"    hx[{m}] = ZERO;",
                f"    const double* pp = z + {o_tail}*bp + e0;",
                f"    const double* pg = z + {o_tail + 2 * m}*bp + e0;",
                f"    const double* ph = z + {o_tail + 8 * m}*bp + e0;",
                f"    for (int k = 0; k < {n_sub}; ++k) {{",
                "      {", *heats, "      }",
                f"      for (int i = 0; i < {m + 1}; ++i) hx[i] = hn[i];",
                "    }",
                f"    for (int i = 0; i < {nx}; ++i) STORE(out + i*bp + e0, x[i]);",
                f"    for (int i = 0; i < {m + 1}; ++i) STORE(out + ({nx} + i)*bp + e0, hx[i]);",
                "  }"]
        return out

    W = np.ascontiguousarray(np.hstack(reference_weights(n_sub, dt, world.horizon)))
    return lines, {"nx": nx, "acc": acc, "W": W}


class PeriodKernel:
    """The period of B copies by the generated kernel (module docstring).

    Parameters
    ----------
    world : World
        A world of a team of UAVs (the scalar world of the batch).
    n_copies : int
        B.
    compiler : str
        The C compiler (:func:`heatmon_env.compiled.find_compiler`).
    simd : bool, optional
        True / False: with libmvec's vector ``exp``/``tanh`` / the scalar ones lane by lane
        (the per-copy period to the last bit); None: the vector ones where they link.

    Attributes
    ----------
    z : ndarray, shape (B, nz)
        The period's inputs, row ``e`` copy ``e``'s (a view of the kernel's
        variable-major buffer).
    out : ndarray, shape (B, n_out)
        The period's outputs of the last call, in the order of
        :func:`heatmon_env.period.build_uav_period`.
    library : lanes.Library
        ``library.isa`` and ``library.simd`` say how it runs.

    Raises
    ------
    RuntimeError, NotImplementedError
        The kernel could not be generated, built or loaded.
    """

    def __init__(self, world, n_copies: int, compiler: str, simd: bool | None = None) -> None:
        self._spec = (world, n_copies, compiler, simd)
        body, lay = period_kernel_body(world)
        self.library = lanes.build("period_kernel", body, SIGNATURE, CALL, 4, compiler, simd)
        m, n, B = world.m, world.n, int(n_copies)
        self.m, self.n, self.B = m, n, B
        self._nx, self._acc, self._W = lay["nx"], lay["acc"], lay["W"]
        self.bp = bp = -(-B // lanes.CHUNK) * lanes.CHUNK
        self._zT = np.zeros((m + 18 * n + 9 * m, bp))
        self._oT = np.zeros((self._nx + m + 1, bp))
        self.z = self._zT[:, :B].T
        n_out = m + 1 + 6 * n + sum(1 if name == "d_min" else a.size for name, a in self._acc)
        self.out = np.zeros((B, n_out))
        self._ptrs = (self._zT.ctypes.data, self._W.ctypes.data, self._oT.ctypes.data, bp)

    def __call__(self) -> None:
        self.library(*self._ptrs)
        m, n, B, nx = self.m, self.n, self.B, self._nx
        o = self._oT[:, :B]
        out = self.out
        out[:, :m + 1] = o[nx:].T
        out[:, m + 1:m + 1 + 6 * n] = o[:6 * n].T
        c, r = m + 1 + 6 * n, 18 * n
        for name, a in self._acc:  # as build_uav_period reduces the accumulators
            if name == "d_min":
                out[:, c] = o[r:r + a.size].min(axis=0)
                c += 1
            else:
                out[:, c:c + a.size] = o[r:r + a.size].T
                c += a.size
            r += a.size

    def __getstate__(self) -> dict:
        return {"spec": self._spec, "z": self.z.copy(), "out": self.out.copy()}

    def __setstate__(self, state: dict) -> None:
        self.__init__(*state["spec"])
        self.z[:] = state["z"]
        self.out[:] = state["out"]
