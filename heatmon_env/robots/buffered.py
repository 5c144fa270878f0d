"""A CasADi function evaluated in place on preallocated numpy buffers."""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["BufferedFunction"]


class BufferedFunction:
    """A CasADi function evaluated in place on preallocated numpy buffers.

    ``Function.buffer()`` binds the inputs and outputs to numpy arrays once, so one
    evaluation costs the function's own instructions and well under a microsecond of
    call overhead (a plain ``f(x)`` call from Python costs tens of microseconds of
    argument conversion). Write the inputs into :attr:`args`, call, read :attr:`res`.
    The CasADi virtual machine evaluates it (the world's expanded period with the safety
    filter compiled at ``-O2`` measured 35 s of compile time for 2.2x less time per call;
    the batched env compiles a conditional variant of it,
    :mod:`heatmon_env.vector.compiled_period`).

    Parameters
    ----------
    f : casadi.Function
        Dense inputs and outputs.
    """

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self._setup()

    def _setup(self) -> None:
        f = self.f
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._buf, self._eval = f.buffer()
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self._buf.set_res(i, memoryview(r))

    def __call__(self) -> None:
        self._eval()

    def __getstate__(self) -> dict:
        return {"f": self.f, "args": [a.copy() for a in self.args]}

    def __setstate__(self, state: dict) -> None:
        self.f = state["f"]
        self._setup()
        for a, v in zip(self.args, state["args"]):
            a[:] = v


def _unpack(z: ca.SX, shapes: list[tuple[int, int]]) -> list[ca.SX]:
    out, off = [], 0
    for r, c in shapes:
        out.append(ca.reshape(z[off:off + r * c], r, c))
        off += r * c
    return out
