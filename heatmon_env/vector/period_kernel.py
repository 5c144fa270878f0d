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

Every candidate of the exact QP part is evaluated for every copy (selects, no branches):
the expanded period's expressions, so positions, velocities and the safety counters are
the per-copy compiled period's to the last bit; the heats differ from it by the vector
``exp``/``tanh`` only (``tests/test_period_kernel.py``).

:class:`PeriodKernel` has the interface of
:class:`heatmon_env.vector.compiled_period.MappedPeriod` (``z`` (B, nz) in, ``out``
(B, n_out) out, the period's packing), so the batch runs either.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..period import _heat_step, _physics_step_body, build_uav_step, reference_weights
from . import lanes

__all__ = ["PeriodKernel", "period_kernel_body"]

#: SX instructions of one physics step above which the kernel is not generated (its C would
#: take minutes to compile; large teams keep the mapped per-copy period): three UAVs with
#: a safety layer have ~5,300
MAX_INSTRUCTIONS = 40_000
SIGNATURE = "const double* restrict z, const double* restrict W, double* restrict out, long bp"
CALL = "z, W, out, bp"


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
    step = build_uav_step(team, dt, safety)  # SX: every candidate, the expanded period
    body, acc = _physics_step_body(step, n, world.monitor, safety)
    if body.n_instructions() > MAX_INSTRUCTIONS:
        raise NotImplementedError(f"period kernel: {body.n_instructions()} instructions per"
                                  f" physics step (more than {MAX_INSTRUCTIONS})")
    heat = _heat_step(m, n, dt)
    nx = body.nnz_in(0)
    n_pos = 2 * n * (2 * n_sub + 1)
    acc0 = np.concatenate([a for _, a in acc]) if acc else np.zeros(0)
    o_tail = m + 18 * n
    ind = "      "
    phys = lanes.statements(
        body, [lambda q: f"x[{q}]", lambda q: f"BC(pw[{q}])"],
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
               f"    for (int i = 0; i < {18 * n}; ++i) x[i] = LOAD(z + ({m} + i)*bp + e0);"]
        out += [f"    x[{18 * n + i}] = BC({lanes.c_constant(a)});"  # fmin's start: +inf
                for i, a in enumerate(acc0)]
        out += [(f"    for (int j = 0; j < {n}; ++j) {{ pos[2*j] = x[3*j];"  # instant 0
                 " pos[2*j + 1] = x[3*j + 1]; }"),
                f"    for (int k = 0; k < {n_sub}; ++k) {{",
                "      const double* pw = W + 12*k;",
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
