"""The warm start's candidate scoring as one compiled C function (``nmpc_score``).

:func:`agents.nmpc.warm_start.best_candidate` clips the candidates to the bounds,
evaluates the NLP's cost and constraints at each (the mapped ``fg``) and picks the one of
least cost plus slack penalty; in numpy that is a dozen array operations over the
``(K, n_g)`` constraint values around the compiled call. ``nmpc_score`` does the whole
of it in C, with the same operations in the same order (the clip, ``fg`` of each
candidate, the largest violation with NaN propagated as numpy's ``maximum`` does, the
score ``f + SLACK_L1 v + SLACK_L2 v^2``, a non-finite score counted as ``inf``, the first
least score), so its choice and scores are the numpy ones bit for bit.

Signature: ``(xs[n_x, K], p[n_p]) -> (x0[n_x], score[K])``: ``x0`` the best candidate,
clipped, its slack set to its violation; ``K`` is
:data:`~agents.nmpc.warm_start.N_CANDIDATES`.
"""

from __future__ import annotations

import numpy as np

from .formulation import SLACK_L1, SLACK_L2, Formulation

__all__ = ["score_c_source"]


def _bounds(name: str, values: np.ndarray) -> str:
    """A C array of the bounds, infinities as ``HUGE_VAL`` (numpy's ``inf``, exactly)."""
    def lit(v: float) -> str:
        return "HUGE_VAL" if v == np.inf else "-HUGE_VAL" if v == -np.inf else repr(float(v))
    vals = ", ".join(lit(v) for v in values) or "0"
    return f"static const double {name}[{max(len(values), 1)}] = {{{vals}}};\n"


def score_c_source(form: Formulation, n_candidates: int) -> str:
    """C source of ``nmpc_score`` for one formulation (its bounds baked in)."""
    head = (f"#define NX {form.lbx.size}\n#define NG {form.lbg.size}\n#define NP {form.n_p}\n"
            f"#define NK {n_candidates}\n#define SLACK_L1 {SLACK_L1!r}\n"
            f"#define SLACK_L2 {SLACK_L2!r}\n")
    arrays = (_bounds("S_LBX", form.lbx) + _bounds("S_UBX", form.ubx)
              + _bounds("S_LBG", form.lbg) + _bounds("S_UBG", form.ubg))
    return _HEADER + head + arrays + _BODY


_HEADER = r"""/* The warm start's candidate scores (agents.nmpc.score). */
#include <math.h>
#include <string.h>

#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("default")))

int nmpc_fg(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
int nmpc_fg_work(casadi_int*, casadi_int*, casadi_int*, casadi_int*);

"""

_BODY = r"""
#define S_IN 2
#define S_OUT 2

static casadi_int s_sizes[4];
static int s_ready = 0;

static void s_work(void) {
  if (s_ready) return;
  nmpc_fg_work(&s_sizes[0], &s_sizes[1], &s_sizes[2], &s_sizes[3]);
  s_ready = 1;
}

CASADI_SYMBOL_EXPORT int nmpc_score(const casadi_real** arg, casadi_real** res, casadi_int* iw,
                                    casadi_real* w, int mem) {
  const casadi_real **sarg = arg + S_IN;
  casadi_real **sres = res + S_OUT, *xs, *g, *viols, *scores;
  double f;
  int k, i, best = 0;
  (void)mem;
  s_work();
  xs = w + s_sizes[3];
  g = xs + NX * NK;
  viols = g + NG;
  scores = viols + NK;
  for (k = 0; k < NK; ++k) {
    double *x = xs + k * NX, v = 0.0, s;
    int nan = 0;
    for (i = 0; i < NX; ++i) { /* np.minimum(np.maximum(x, lbx), ubx) */
      double a = arg[0][k * NX + i];
      if (isnan(a)) { x[i] = a; continue; }
      a = a < S_LBX[i] ? S_LBX[i] : a;
      x[i] = a > S_UBX[i] ? S_UBX[i] : a;
    }
    sarg[0] = x; sarg[1] = arg[1];
    sres[0] = &f; sres[1] = g;
    if (nmpc_fg(sarg, sres, iw, w, 0)) return 1;
    for (i = 0; i < NG; ++i) { /* max(lbg - g, g - ubg, 0), NaN propagated */
      double lo = S_LBG[i] - g[i], hi = g[i] - S_UBG[i];
      if (isnan(lo) || isnan(hi)) { nan = 1; break; }
      if (lo > v) v = lo;
      if (hi > v) v = hi;
    }
    if (nan) v = NAN;
    s = f + SLACK_L1 * v + SLACK_L2 * (v * v);
    if (!isfinite(s)) s = HUGE_VAL;
    viols[k] = v;
    scores[k] = s;
    if (s < scores[best]) best = k;
  }
  if (res[0]) {
    memcpy(res[0], xs + best * NX, sizeof(double) * NX);
    res[0][NX - 1] = viols[best];
  }
  if (res[1]) memcpy(res[1], scores, sizeof(double) * NK);
  return 0;
}

static const casadi_int s_sp_xs[3] = {NX, NK, 1}; /* dense */
static const casadi_int s_sp_x[3] = {NX, 1, 1};
static const casadi_int s_sp_p[3] = {NP, 1, 1};
static const casadi_int s_sp_k[3] = {NK, 1, 1};

CASADI_SYMBOL_EXPORT casadi_int nmpc_score_n_in(void) { return S_IN; }
CASADI_SYMBOL_EXPORT casadi_int nmpc_score_n_out(void) { return S_OUT; }
CASADI_SYMBOL_EXPORT const char* nmpc_score_name_in(casadi_int i) {
  switch (i) { case 0: return "xs"; case 1: return "p"; default: return 0; }
}
CASADI_SYMBOL_EXPORT const char* nmpc_score_name_out(casadi_int i) {
  switch (i) { case 0: return "x0"; case 1: return "score"; default: return 0; }
}
CASADI_SYMBOL_EXPORT const casadi_int* nmpc_score_sparsity_in(casadi_int i) {
  switch (i) { case 0: return s_sp_xs; case 1: return s_sp_p; default: return 0; }
}
CASADI_SYMBOL_EXPORT const casadi_int* nmpc_score_sparsity_out(casadi_int i) {
  switch (i) { case 0: return s_sp_x; case 1: return s_sp_k; default: return 0; }
}
CASADI_SYMBOL_EXPORT int nmpc_score_work(casadi_int* sz_arg, casadi_int* sz_res,
                                         casadi_int* sz_iw, casadi_int* sz_w) {
  s_work();
  if (sz_arg) *sz_arg = S_IN + s_sizes[0];
  if (sz_res) *sz_res = S_OUT + s_sizes[1];
  if (sz_iw) *sz_iw = s_sizes[2];
  if (sz_w) *sz_w = s_sizes[3] + NX * NK + NG + 2 * NK;
  return 0;
}
"""
