"""The NMPC's act as one compiled C function (``nmpc_act``): parameters, start, solve, curve.

Around its real-time iteration the act does a few dozen small numpy operations: it
fills the parameter vector (the measured state, the heats, the others' curves on the
prediction grid, the own previous curve), picks the starting point (the shifted previous
curve, or every :data:`~agents.nmpc.warm_start.MULTISTART_PERIOD` periods the best of
the candidates), and turns the solution into the four control points. ``nmpc_act``
does all of it in one call, with the same arithmetic as the numpy code it replaces,
operation for operation, so that its parameters, starting point and curve equal
:meth:`NMPCPolicy.parameters <agents.nmpc.policy.NMPCPolicy.parameters>`,
:class:`~agents.nmpc.warm_start.WarmStart` and the act's own assembly bit for bit:

* the matrix products (the others' and the own previous Bernstein products, the shift
  of the previous curve, the fixed control points ``W (p0, v0, a0)``) as the BLAS does
  them: one fused multiply-add per term, in the order of the inner index, from zero;
* the candidates' lengths as ``sqrt`` of that dot product (``numpy.linalg.norm``);
* the elementwise expressions in numpy's evaluation order, their Python constants
  (``T_f / 3``, ``T_f^2 / 6``, the reach) computed in Python and written exactly;
* the clip and the scoring as :mod:`agents.nmpc.score`.

Two things stay in Python: the acceleration ``a0`` of the previous curve (numpy's
vector-matrix product, whose BLAS kernel sums in an order of its own) and the ranking
of the POIs for the candidates (``numpy.argsort``), passed in.

Inputs: ``base[n_p]`` (the parameters' constant part), ``state[3 + 3 + d + 1]``
(position, velocity, ``a0``, heading), ``cps[12]`` (the own last curve, row-major
``(4, 3)``), ``xi[m]``, ``w[m]`` (the escape's POI weights), ``active[m]``,
``poi[2m]``, ``others[12 n_others]`` (their curves, scenario order), ``lam_g0[n_g]``,
``ctrl[K + 1]`` (iterations, whether to score, the K - 2 POI ranks, whether to time the
sub-calls). Outputs: ``x, lam_x, lam_g, info`` as ``nmpc_rti``, ``p[n_p]``, ``x0[n_x]``,
``out[12]`` (the four control points, row-major, for a successful solve), ``score[K]``,
``ok[1]`` (a QP solved and a finite solution), ``cpu[2]`` (when timed: the thread CPU
seconds of the real-time iteration and of the scoring, else 0).
"""

from __future__ import annotations

import numpy as np

from heatmon_env import bezier

from .formulation import Formulation
from .score import _bounds
from .structure import ProblemStructure

__all__ = ["act_c_source"]


def _matrix(name: str, a: np.ndarray) -> str:
    a = np.atleast_2d(np.asarray(a, float))
    vals = ", ".join(repr(float(v)) for v in a.ravel()) or "0"
    return f"static const double {name}[{max(a.size, 1)}] = {{{vals}}};\n"


def act_c_source(st: ProblemStructure, form: Formulation, n_candidates: int) -> str:
    """C source of ``nmpc_act`` for one structure (its constants baked in)."""
    sl = form.slices
    d = st.d
    rows = st.free_rows
    fixed = np.asarray(bezier.continuity_points(np.eye(3)[0], np.eye(3)[1], st.horizon,
                                                np.eye(3)[2] if st.acc_continuity else None))
    shift = bezier.resample(np.eye(4), st.control_dt, st.horizon)
    defs = {"NX": form.lbx.size, "NG": form.lbg.size, "NP": form.n_p, "D": d, "M": st.m,
            "NO": st.n_others, "NSTAGE": 2 * st.n_f + 1, "NF": st.n_f, "NK": n_candidates,
            "NFIX": fixed.shape[0], "NROWS": len(rows), "ACC": int(st.acc_continuity),
            "KR": int(st.k_r > 0),
            **{f"O_{k.upper()}": sl[k].start for k in ("p0", "v0", "a0", "theta0", "xi0",
                                                       "poi", "h", "others", "prev")}}
    head = "".join(f"#define {k} {v}\n" for k, v in defs.items())
    head += (f"#define H3 {st.horizon / 3.0!r}\n#define K6 {st.horizon**2 / 6.0!r}\n"
             f"#define REACH {st.horizon * st.planar_speed / 3.0!r}\n"
             f"#define TWO_REACH {2 * (st.horizon * st.planar_speed / 3.0)!r}\n"
             f"#define Z_D {float(st.z_d)!r}\n")
    arrays = (_matrix("OTHERS_B", form.others_basis) + _matrix("PREV_B", form.previous_basis)
              + _matrix("SHIFT", shift) + _matrix("FIXED_W", fixed)
              + f"static const int FREE_ROWS[{len(rows)}] = {{{', '.join(map(str, rows))}}};\n"
              + _bounds("A_LBX", form.lbx) + _bounds("A_UBX", form.ubx))
    return _HEADER + head + arrays + _BODY


_HEADER = r"""/* The NMPC's act in one call (agents.nmpc.act_c). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <string.h>
#include <time.h>

#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("default")))

int nmpc_rti(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
int nmpc_rti_work(casadi_int*, casadi_int*, casadi_int*, casadi_int*);
int nmpc_score(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
int nmpc_score_work(casadi_int*, casadi_int*, casadi_int*, casadi_int*);

"""

_BODY = r"""
#define A_IN 10
#define A_OUT 10
#define N_CTRL (NK + 1)
#define OWN_W (NK * NX + 4 * D)

static casadi_int a_sizes[4];
static int a_ready = 0;

static void a_work(void) {
  casadi_int s[4];
  int k;
  if (a_ready) return;
  nmpc_rti_work(&a_sizes[0], &a_sizes[1], &a_sizes[2], &a_sizes[3]);
  nmpc_score_work(&s[0], &s[1], &s[2], &s[3]);
  for (k = 0; k < 4; ++k) if (s[k] > a_sizes[k]) a_sizes[k] = s[k];
  a_ready = 1;
}

/* C[i, j] = sum_k A[i, k] B[k, j] as the BLAS does it: one fma per term, k ascending */
static double dot_fma(const double* a, int sa, const double* b, int sb, int n) {
  double s = 0.0;
  int k;
  for (k = 0; k < n; ++k) s = fma(a[k * sa], b[k * sb], s);
  return s;
}

/* the thread's CPU time [s], for the optional timing of the sub-calls */
static double cpu_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double clip(double v, int i) {
  if (isnan(v)) return v;
  v = v < A_LBX[i] ? A_LBX[i] : v;
  return v > A_UBX[i] ? A_UBX[i] : v;
}

CASADI_SYMBOL_EXPORT int nmpc_act(const casadi_real** arg, casadi_real** res, casadi_int* iw,
                                  casadi_real* w, int mem) {
  const casadi_real **sarg = arg + A_IN;
  casadi_real **sres = res + A_OUT;
  const double *base = arg[0], *state = arg[1], *cps = arg[2], *xi = arg[3], *pw = arg[4];
  const double *act = arg[5], *poi = arg[6], *oth = arg[7], *ctrl = arg[9];
  double *p = res[4], *x0 = res[5], *out = res[6], *xs, *shifted, prev[4 * D];
  double iters[1], t0 = 0.0;
  int i, j, k, c, r, scored, flag, ok, timed = ctrl[NK] != 0.0;
  (void)mem;
  a_work();
  res[9][0] = res[9][1] = 0.0;
  xs = w + a_sizes[3];
  shifted = xs + NK * NX;
  for (k = 0; k < 4; ++k) for (c = 0; c < D; ++c) prev[k * D + c] = cps[k * 3 + c];
  /* the parameters (NMPCPolicy.parameters) */
  memcpy(p, base, sizeof(double) * NP);
  for (c = 0; c < D; ++c) {
    p[O_P0 + c] = state[c];
    p[O_V0 + c] = state[3 + c];
    p[O_A0 + c] = state[6 + c];
  }
  p[O_THETA0] = state[6 + D];
  for (i = 0; i < M; ++i) {
    p[O_XI0 + i] = xi[i];
    p[O_H + i] = (base[O_H + i] * pw[i]) * act[i];  /* H, the escape's weights, the mask */
    p[O_POI + 2 * i] = poi[2 * i];
    p[O_POI + 2 * i + 1] = poi[2 * i + 1];
  }
  for (r = 0; r < NO; ++r)
    for (i = 0; i < NSTAGE; ++i)
      for (c = 0; c < 2; ++c)
        p[O_OTHERS + i * NO * 2 + r * 2 + c] = dot_fma(OTHERS_B + i * 4, 1, oth + r * 12 + c, 3, 4);
  if (KR)
    for (i = 0; i < NF; ++i)
      for (c = 0; c < D; ++c) p[O_PREV + i * D + c] = dot_fma(PREV_B + i * 4, 1, prev + c, D, 4);
  /* the start (agents.nmpc.warm_start) */
  for (k = 0; k < 4; ++k)
    for (c = 0; c < D; ++c) shifted[k * D + c] = dot_fma(SHIFT + k * 4, 1, prev + c, D, 4);
  scored = ctrl[1] != 0.0;
  if (!scored) {
    for (j = 0; j < NROWS; ++j)
      for (c = 0; c < D; ++c) x0[j * D + c] = clip(shifted[FREE_ROWS[j] * D + c], j * D + c);
    x0[NX - 1] = clip(0.0, NX - 1);
  } else {
    double c0[D], c1[D], c2[D], u[D], tgt[D], nrm;
    for (k = 0; k < NK * NX; ++k) xs[k] = 0.0;
    for (j = 0; j < NROWS; ++j)
      for (c = 0; c < D; ++c) xs[j * D + c] = shifted[FREE_ROWS[j] * D + c];
    for (c = 0; c < D; ++c) {
      c0[c] = p[O_P0 + c];
      c1[c] = c0[c] + H3 * p[O_V0 + c];
      c2[c] = (2.0 * c1[c] - c0[c]) + K6 * p[O_A0 + c];
    }
    for (c = 0; c < D; ++c) {
      if (ACC) xs[NX + c] = c2[c];
      else { xs[NX + c] = c1[c]; xs[NX + D + c] = c1[c]; }
    }
    k = 2;
    for (j = 0; j < NK - 2; ++j) {
      int q = (int)ctrl[2 + j];
      double *row = xs + k * NX;
      if (q < 0) break;
      for (c = 0; c < D; ++c) tgt[c] = c0[c];
      tgt[0] = p[O_POI + 2 * q];
      tgt[1] = p[O_POI + 2 * q + 1];
      if (D == 3) tgt[2] = Z_D;
      for (c = 0; c < D; ++c) u[c] = tgt[c] - (ACC ? c2[c] : c1[c]);
      nrm = sqrt(dot_fma(u, 1, u, 1, D));
      if (1e-9 > nrm) nrm = 1e-9;
      for (c = 0; c < D; ++c) {
        if (ACC) row[c] = c2[c] + REACH * u[c] / nrm;
        else {
          double v = u[c] / nrm;
          row[c] = c1[c] + REACH * v;
          row[D + c] = c1[c] + TWO_REACH * v;
        }
      }
      ++k;
    }
    for (; k < NK; ++k) memcpy(xs + k * NX, xs, sizeof(double) * NX);
    sarg[0] = xs; sarg[1] = p;
    sres[0] = x0; sres[1] = res[7];
    if (timed) t0 = cpu_now();
    if (nmpc_score(sarg, sres, iw, w, 0)) return 1;
    if (timed) res[9][1] = cpu_now() - t0;
  }
  /* the solve (agents.nmpc.rti) */
  iters[0] = ctrl[0];
  sarg[0] = x0; sarg[1] = p; sarg[2] = arg[8]; sarg[3] = iters;
  sres[0] = res[0]; sres[1] = res[1]; sres[2] = res[2]; sres[3] = res[3];
  if (timed) t0 = cpu_now();
  if (nmpc_rti(sarg, sres, iw, w, 0)) return 1;
  if (timed) res[9][0] = cpu_now() - t0;
  flag = (int)res[3][0];
  ok = flag == 1 || flag == 2;
  for (i = 0; ok && i < NX; ++i) ok = isfinite(res[0][i]);
  /* the curve: c_k = W[k] . (p0, v0, a0), then the free points */
  for (k = 0; k < 12; ++k) out[k] = 0.0;
  if (ok) {
    double st3[3 * D];
    for (c = 0; c < D; ++c) {
      st3[c] = p[O_P0 + c];
      st3[D + c] = p[O_V0 + c];
      st3[2 * D + c] = ACC ? p[O_A0 + c] : 0.0;
    }
    for (k = 0; k < NFIX; ++k)
      for (c = 0; c < D; ++c) out[k * 3 + c] = dot_fma(FIXED_W + k * 3, 1, st3 + c, D, 3);
    for (j = 0; j < NROWS; ++j)
      for (c = 0; c < D; ++c) out[(NFIX + j) * 3 + c] = res[0][j * D + c];
  }
  res[8][0] = ok;
  return 0;
}

static const casadi_int a_sp_base[3] = {NP, 1, 1};
static const casadi_int a_sp_state[3] = {7 + D, 1, 1};
static const casadi_int a_sp_12[3] = {12, 1, 1};
static const casadi_int a_sp_m[3] = {M, 1, 1};
static const casadi_int a_sp_2m[3] = {2 * M, 1, 1};
static const casadi_int a_sp_oth[3] = {12 * NO, 1, 1};
static const casadi_int a_sp_g[3] = {NG, 1, 1};
static const casadi_int a_sp_ctrl[3] = {N_CTRL, 1, 1};
static const casadi_int a_sp_x[3] = {NX, 1, 1};
static const casadi_int a_sp_info[3] = {6, 1, 1};
static const casadi_int a_sp_k[3] = {NK, 1, 1};
static const casadi_int a_sp_1[3] = {1, 1, 1};
static const casadi_int a_sp_2[3] = {2, 1, 1};

CASADI_SYMBOL_EXPORT casadi_int nmpc_act_n_in(void) { return A_IN; }
CASADI_SYMBOL_EXPORT casadi_int nmpc_act_n_out(void) { return A_OUT; }
CASADI_SYMBOL_EXPORT const char* nmpc_act_name_in(casadi_int i) {
  static const char* names[A_IN] = {"base", "state", "cps", "xi", "w", "active", "poi",
                                    "others", "lam_g0", "ctrl"};
  return i >= 0 && i < A_IN ? names[i] : 0;
}
CASADI_SYMBOL_EXPORT const char* nmpc_act_name_out(casadi_int i) {
  static const char* names[A_OUT] = {"x", "lam_x", "lam_g", "info", "p", "x0", "out",
                                     "score", "ok", "cpu"};
  return i >= 0 && i < A_OUT ? names[i] : 0;
}
CASADI_SYMBOL_EXPORT const casadi_int* nmpc_act_sparsity_in(casadi_int i) {
  switch (i) {
    case 0: return a_sp_base; case 1: return a_sp_state; case 2: return a_sp_12;
    case 3: case 4: case 5: return a_sp_m; case 6: return a_sp_2m; case 7: return a_sp_oth;
    case 8: return a_sp_g; case 9: return a_sp_ctrl; default: return 0;
  }
}
CASADI_SYMBOL_EXPORT const casadi_int* nmpc_act_sparsity_out(casadi_int i) {
  switch (i) {
    case 0: case 1: case 5: return a_sp_x; case 2: return a_sp_g; case 3: return a_sp_info;
    case 4: return a_sp_base; case 6: return a_sp_12; case 7: return a_sp_k;
    case 8: return a_sp_1; case 9: return a_sp_2; default: return 0;
  }
}
CASADI_SYMBOL_EXPORT int nmpc_act_work(casadi_int* sz_arg, casadi_int* sz_res,
                                       casadi_int* sz_iw, casadi_int* sz_w) {
  a_work();
  if (sz_arg) *sz_arg = A_IN + a_sizes[0];
  if (sz_res) *sz_res = A_OUT + a_sizes[1];
  if (sz_iw) *sz_iw = a_sizes[2];
  if (sz_w) *sz_w = a_sizes[3] + OWN_W;
  return 0;
}
"""
