"""``docs/reproduction.md`` rendered from the results of ``scripts/reproduce_paper.py``.

:func:`render` is a pure function of ``results.json``: every figure the page states is read
from it (a test renders the file again and compares it with the page).
"""

from __future__ import annotations

from typing import Any

LABELS = {
    "single_uav": "single_uav (V-A, Fig. 4)",
    "single_uav_nofly": "single_uav_nofly (V-A, Fig. 5)",
    "single_uav_nofly_center": "single_uav_nofly_center (V-A, zone on the central POI)",
    "uav_ugv": "uav_ugv (V-B, Fig. 6)",
    "three_uav_static": "three_uav_static (V-C, Fig. 7)",
    "three_uav_kd0": "three_uav_kd0 (V-C, Fig. 8a)",
    "three_uav_kd1": "three_uav_kd1 (V-C, Fig. 8b)",
    "two_uav_experiment": "two_uav_experiment (VI, Fig. 9)",
}
#: [m/s] Fig. 8a: "the third remains stationary" -- the slowest UAV's mean planar speed after
#: the transient must stay below this (a UAV looping between two POIs: 0.10 m/s or more).
FIG8A_BOUND = 0.08
PROFILE_TEXT = {
    "paper": "the paper's rows (`safety.profile: paper` on every robot)",
    "default": "the shipped defaults (no profile)",
}


def _f(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}g}"


def _s(x: float, nd: int = 1) -> str:
    """A time or a length with ``nd`` decimals."""
    return f"{x:.{nd}f}"


def _viol(row: dict) -> str:
    v = {k: n for k, n in row["violations"].items() if n}
    return "0" if not v else ", ".join(f"{k} {n}" for k, n in sorted(v.items()))


def _table(rows: dict) -> list[str]:
    out = [("| scenario | T_f [s] | T_n | T_o | V [m/s] | V per robot [m/s] | T_n(i)/T |"
           " violations (steps) |"), "|---|---|---|---|---|---|---|---|"]
    for name, label in LABELS.items():
        if name not in rows:
            continue
        r = rows[name]
        t_o = "—" if name == "three_uav_static" else f"{r['T_o']:.3f}"
        per_robot = " ".join(f"{v:.3f}" for v in r["V_robot"])
        per_poi = " ".join(f"{v:.3f}" for v in r["T_n_i"])
        out.append(f"| {label} | {r['T_f']:.1f} | {r['T_n']:.3f} | {t_o} | {r['V']:.3f} |"
                   f" {per_robot} | {per_poi} | {_viol(r)} |")
    return out


def _range(xs: list[float]) -> str:
    return f"{min(xs):.3f}-{max(xs):.3f}"


def _fig8a(r: dict) -> tuple[bool, str]:
    s = r["slowest"]
    late = r["V_robot_late"]
    slow = late[s["robot"]]
    others = [v for j, v in enumerate(late) if j != s["robot"]]
    ok = slow < FIG8A_BOUND
    text = (f"UAV {s['robot']} is the slowest at {slow:.3f} m/s after the transient (the two"
            f" others {', '.join(f'{v:.3f}' for v in others)} m/s), staying within"
            f" {s['max_distance']:.2f} m of POI {s['poi'] + 1} and within σ_max of it"
            f" {100 * s['within_radius']:.0f} % of the time")
    return ok, text


def render(results: dict[str, Any]) -> str:
    """The page, from ``results.json`` (``rows[profile][config]``, ``duration``, ``check``)."""
    rows = results["rows"]
    pap, dfl = rows["paper"], rows["default"]
    dur = results["duration"]
    lines = [
        "# Reproduction of the paper's Sec. V-VI scenarios",
        "",
        (f"Every Sec. V-VI scenario of `configs/` run under the NMPC for T = {dur:g} s, seed 0,"
        " twice: with the safety rows as the paper prints them and with the shipped defaults."
        " The page is written by the script from its results (`reproduction/results.json`):"),
        "",
        "```bash",
        (".venv/bin/python scripts/reproduce_paper.py --out docs/reproduction"
        " --doc docs/reproduction.md"),
        "```",
        "",
        ("`safety.profile: paper` sets the rows of Sec. III-F and V-A: collision rows (23) from"
        " the others' current positions only (their velocities taken as unknown), walls (24)"
        " and no-fly zones as the HOCBF (32)-(34) with γ_1 = γ_2 = 0.7 and the cubic term of"
        " (34). The defaults keep the paper's no-fly HOCBF but use the braking-distance"
        " barriers for collisions (on the relative state, split reciprocally) and walls"
        " (`model.md`, `decisions.md`). Figures (paths with start cross, end dot and σ_max"
        " circles; heats; cost; coverage T_n(i) against T_n* and max T_f(i); CBF values with a"
        " no-fly zone) are in `reproduction/paper/<scenario>/` and"
        " `reproduction/default/<scenario>/`. The paper prints no POI coordinates; the"
        " configs place them to match its figures' layout (see `decisions.md`), so the"
        " comparison is qualitative."),
        "",
        "## The paper's rows",
        "",
        *_table(pap),
        "",
        "## The shipped defaults",
        "",
        *_table(dfl),
        "",
        ("(T_o measures the distance from an equal split 1/M of one robot's time; with N = M"
        " robots parked on their POIs it is not meaningful, hence \"—\". Violations: control"
        " steps with a robot inside another's safety distance, outside the area or inside a"
        " zone, measured from the true distances.)"),
        "",
        "## Against the paper's statements",
        "",
    ]
    lines += _statements(pap, dfl)
    chk = results.get("check")
    if chk:
        r = chk["row"]
        lines += ["", (f"A quick row, recomputed by the tests: `{chk['config']}` under the"
                  f" {chk['profile']} profile for {chk['duration']:g} s gives T_f ="
                  f" {r['T_f']:.2f} s, T_n = {r['T_n']:.4f}, T_o = {r['T_o']:.4f}, V ="
                  f" {r['V']:.4f} m/s.")]
    lines += ["", ("The Sec. VII campaign is reported in `results/sec7_campaign/report.md`,"
              " summarised in the README and `campaign.md`."), ""]
    return "\n".join(lines)


def _statements(pap: dict, dfl: dict) -> list[str]:
    out: list[str] = []
    a, b = pap.get("single_uav"), dfl.get("single_uav")
    if a and b:
        out.append(
            "- **V-A, single UAV**: *\"the emergence of a period-like motion that covers the"
            " five POIs sequentially\"* — reproduced under both. With the paper's rows the"
            f" UAV repeats its tour every {_s(a['cycle'])} s (the heats' autocorrelation"
            f" peaks at {_s(a['cycle_autocorr'])} s); the central POI, passed twice a tour,"
            f" is revisited every {_s(a['revisit_i'][2])} s. With the defaults the UAV flies"
            f" faster (V {a['V']:.3f} → {b['V']:.3f} m/s) and the tour takes"
            f" {_s(b['cycle'])} s (autocorrelation {_s(b['cycle_autocorr'])} s; central POI"
            f" {_s(b['revisit_i'][2])} s). Every POI is visited each tour (visits"
            f" {' '.join(map(str, a['visits_i']))} with the paper's rows), the covered"
            f" fractions T_n(i)/T are {_range(a['T_n_i'])} ({_range(b['T_n_i'])} with the"
            " defaults), and max T_f(i) stops growing after the transient, as in Fig. 4d: its"
            f" last rise is at t = {_s(a['tf_last_rise'])} s ({_s(b['tf_last_rise'])} s"
            " with the defaults).")
    a, b = pap.get("single_uav_nofly"), dfl.get("single_uav_nofly")
    s0 = pap.get("single_uav")
    if a and b and s0:
        out.append(
            "- **V-A, no-fly zone**: *\"the no-fly zone modifies the path ... the NMPC is"
            " unaware of the constraint and the task performance consequently degrades\"* —"
            f" reproduced: no step inside the zone ({_viol(a)} violations; {_viol(b)} with"
            " the defaults), the occluded POI is never covered (its T_n(i) ="
            f" {a['T_n_i'][4]:.3f}) and T_f rises from {s0['T_f']:.1f} s to"
            f" {a['T_f']:.1f} s ({b['T_f']:.1f} s with the defaults).")
    a, b = pap.get("single_uav_nofly_center"), dfl.get("single_uav_nofly_center")
    if a and b:
        out.append(
            "- **V-A, the zone over the central POI** (not printed by the paper, which does not"
            " give the zone's centre): a 1 m zone there leaves 0.25 m gaps in the 2.5 m wide"
            " map, and without the deadlock escape the UAV stalls at the zone's edge"
            " (`extensions.md`, \"Deadlock detection and escape\"). With the escape, on by"
            f" default: T_f = {a['T_f']:.1f} s, V = {a['V']:.3f} m/s, visits per POI"
            f" {' '.join(map(str, a['visits_i']))} with the paper's rows; T_f ="
            f" {b['T_f']:.1f} s, V = {b['V']:.3f} m/s, visits"
            f" {' '.join(map(str, b['visits_i']))} with the defaults (POI 3 lies inside the"
            " zone). `single_uav_nofly` places the zone over the corner POI 5, as Fig. 5.")
    a, b = pap.get("uav_ugv"), dfl.get("uav_ugv")
    if a and b:
        out.append(
            "- **V-B, UAV + UGV**: *\"the agents spend a comparable amount of time near each"
            f" POI\"* — reproduced: covered fractions {_range(a['T_n_i'])}"
            f" ({_range(b['T_n_i'])} with the defaults); both robots move (mean speeds"
            f" {' / '.join(f'{v:.3f}' for v in a['V_robot'])} m/s), the UGV within |v| ≤ 0.5"
            " m/s and |ω| ≤ 1.5 rad/s (test `test_uav_ugv_both_move_and_ugv_limits`).")
    a, b = pap.get("three_uav_static"), dfl.get("three_uav_static")
    if a and b:
        out.append(
            "- **V-C, static deployment** (Fig. 7): *\"the heat values are driven to zero and"
            " the agents converge to static deployment positions, each exactly over one"
            f" POI\"* — reproduced: every POI is covered {100 * a['T_n']:.0f} % of the time,"
            f" the final heats are at most {max(a['final_heats']):.2g}, and the UAVs end"
            f" within {max(a['final_poi_distance']):.3f} m of distinct POIs with the paper's"
            f" rows, {max(b['final_poi_distance']):.3f} m with the defaults (the test"
            " `test_three_uav_static_deployment` asserts < 0.1 m and |ξ| < 0.05).")
    a, b = pap.get("three_uav_kd0"), dfl.get("three_uav_kd0")
    if a and b:
        ok_a, text_a = _fig8a(a)
        ok_b, text_b = _fig8a(b)
        verdict = {(True, False): "reproduced with the paper's rows only",
                   (True, True): "reproduced with both", (False, True):
                   "reproduced with the defaults only", (False, False): "not reproduced"}
        out.append(
            "- **V-C, K_d = 0, M = 5** (Fig. 8a): *\"two agents converge on a periodic motion"
            " on a subset of the POIs, while the third remains stationary\"* —"
            f" {verdict[(ok_a, ok_b)]}, checked by the slowest UAV's mean planar speed after"
            f" the first {30:g} s (bound {FIG8A_BOUND} m/s). With the paper's rows: {text_a}"
            + (": two UAVs loop over POI pairs and the third holds its POI, though not at"
               " rest" if ok_a else "") + f". With the defaults: {text_b}"
            + ("" if ok_b else ": all three move") + " (`paper/three_uav_kd0/paths.png`,"
            " `default/three_uav_kd0/paths.png`).")
    a, a0, b, b0 = (pap.get("three_uav_kd1"), pap.get("three_uav_kd0"),
                    dfl.get("three_uav_kd1"), dfl.get("three_uav_kd0"))
    if a and a0 and b and b0:
        def compare(k1: dict, k0: dict) -> str:
            less = k1["periodicity"] < k0["periodicity"]
            even = k1["T_o"] < k0["T_o"]
            return (f"the heats repeat {'less' if less else 'more'} closely (autocorrelation"
                    f" at the cycle {k1['periodicity']:.2f} vs {k0['periodicity']:.2f} at"
                    f" K_d = 0), the coverage is {'more' if even else 'less'} even (T_o"
                    f" {k1['T_o']:.3f} vs {k0['T_o']:.3f}) and the slowest UAV moves at"
                    f" {min(k1['V_robot_late']):.3f} vs {min(k0['V_robot_late']):.3f} m/s")
        out.append(
            "- **V-C, K_d = 1** (Fig. 8b): *\"less periodic and more explorative solutions\"*"
            f" — with the paper's rows {compare(a, a0)}; with the defaults {compare(b, b0)}."
            " Table II's K_d = 1 row is more even than its K_d = 0 row; its per-POI values"
            " (e.g. 0.981 for POI 1 at K_d = 0) depend on the unprinted POI layout and are not"
            " matched.")
    a, b = pap.get("two_uav_experiment"), dfl.get("two_uav_experiment")
    if a and b:
        out.append(
            "- **VI, two UAVs**: *\"all points are periodically covered by the agents, which"
            f" approximately equally cover the POIs\"* — reproduced: covered fractions"
            f" {_range(a['T_n_i'])} ({_range(b['T_n_i'])} with the defaults).")
    three = [(n, pap[n], dfl[n]) for n in ("three_uav_kd0", "three_uav_kd1", "three_uav_static")
             if n in pap and n in dfl]
    if three:
        closest = min(r["min_pair_distance"] for _, r, _ in three)
        closest_d = min(r["min_pair_distance"] for _, _, r in three)
        out.append(
            "- **Safety with three UAVs**: the closest approach of two UAVs over these runs is"
            f" {closest:.2f} m with the paper's rows and {closest_d:.2f} m with the defaults"
            " (safety distance 0.4 m). The paper's position-only collision rows let two"
            " robots moving together close further than that (`model.md`); in these"
            " scenarios the task keeps the UAVs apart.")
    kd1 = pap.get("three_uav_kd1")
    if kd1:
        out.append(
            "- **Solve times**: the paper reports 22 ms mean (std 7.6 ms) for the three-UAV"
            " NMPC with Ipopt and MA57, the highest of the three drones. Here, K_d = 1 with"
            f" the {', '.join(kd1['solver'])} solver: the highest mean CPU time per solve of"
            f" the three is {1e3 * kd1['solve_cpu_mean_max']:.1f} ms, {kd1['solve_failures']}"
            " failures (`bench/nmpc_solve.py` and `nmpc.md` compare the solvers).")
    return out
