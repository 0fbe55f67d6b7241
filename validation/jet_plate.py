"""Validation of the jet-on-plate case against free-streamline theory (issue 4).

Runs the configurations of docs/validation.md, one at a time, writes each run to
runs/validation/<name>/ and regenerates the tables and figures:

    python validation/jet_plate.py            # every run (long: about an hour on 2 cores)
    python validation/jet_plate.py --only b20 u5 u20
    python validation/jet_plate.py --report   # tables and figures from the runs already there

A run already complete in runs/validation/ is not repeated (delete its folder to redo it).
"""
from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs" / "validation"
FIG = ROOT / "docs" / "figures"
B = 0.03

#: the runs of the first validation (issue 4) started at rest, the inlet ramped over 3 B/U
SOFT = {"jet.start": "soft"}
#: N-DTS as in docs/validation.md: BDF2 in physical time, motion correction frozen over each step
DTS = {"time.integrator": "dts", "dual_time.physical": "bdf2", "scheme.corrections": ["motion"]}

#: name -> (description, overrides)
RUNSET = {
    "b10": ("dx = B/10", {**SOFT, "discretisation.dx": B / 10}),
    "b20": ("dx = B/20", {**SOFT, "discretisation.dx": B / 20}),
    "b30": ("dx = B/30 (default)", {**SOFT}),
    "b20_acoustic": ("dx = B/20, acoustic Riemann solver",
                     {**SOFT, "discretisation.dx": B / 20, "scheme.riemann": "acoustic"}),
    "b20_impulsive": ("dx = B/20, impulsive start (free jet front hits the plate)",
                      {"discretisation.dx": B / 20, "jet.start": "impulsive"}),
    "b20_h15": ("dx = B/20, h = 1.5 dx", {**SOFT, "discretisation.dx": B / 20, "discretisation.h_over_dx": 1.5}),
    "b30_h15": ("dx = B/30, h = 1.5 dx", {**SOFT, "discretisation.h_over_dx": 1.5}),
    "u5": ("dx = B/20, U = 5 m/s", {**SOFT, "discretisation.dx": B / 20, "jet.speed": 5.0}),
    "u20": ("dx = B/20, U = 20 m/s", {**SOFT, "discretisation.dx": B / 20, "jet.speed": 20.0}),
    "u7": ("dx = B/20, U = 7 m/s (not a power-of-2 scaling of U = 10)",
           {**SOFT, "discretisation.dx": B / 20, "jet.speed": 7.0}),
    "oblique30": ("dx = B/20, jet at 30 degrees", {"discretisation.dx": B / 20, "jet.angle": 30.0}),
    "b60": ("dx = B/60 (benchmark run)", {**SOFT, "discretisation.dx": B / 60}),
    # issue 5: dual time at dx = B/30, all from the free-streamline initial field
    "b30_rk3": ("N-RK3, K_CFL 0.3", {}),
    "b30_dts1": ("N-DTS, K_CFL 1", {**DTS, "time.cfl": 1.0}),
    "b30_dts2": ("N-DTS, K_CFL 2", {**DTS, "time.cfl": 2.0}),
    "b30_dts5": ("N-DTS, K_CFL 5 (k_pseudo 0.3, 60 iterations, no motion correction)",
                 {**DTS, "scheme.corrections": [], "time.cfl": 5.0, "dual_time.k_pseudo": 0.3,
                  "dual_time.max_iter": 60, "dual_time.stall": 0.0}),
    "b30_rk3_motion": ("N-RK3 + motion correction", {"scheme.corrections": ["motion"]}),
    "b30_rk3_corr": ("N-RK3 + motion and kernel-gradient corrections", {"scheme.corrections": ["motion", "gradient"]}),
    # issue 12: HAPR, coarse B/15 refined to B/30 (level 1), against uniform B/15 and B/30
    "u15": ("uniform B/15", {"discretisation.dx": B / 15}),
    "u30": ("uniform B/30", {"discretisation.dx": B / 30}),
    "hapr_rh15": ("HAPR RH: B/15 -> B/30 below H_a = 1.7 B", {"discretisation.dx": B / 15,
                                                               "jet.refine_below": 1.7 * B}),
    "hapr_rb15": ("HAPR RB: B/15 -> B/30 below H_a = 0.7 B", {"discretisation.dx": B / 15,
                                                               "jet.refine_below": 0.7 * B}),
    "hapr_box15": ("HAPR box: B/15 -> B/30 in |x| <= 2 B, y <= 1.5 B",
                   {"discretisation.dx": B / 15, "refinement.zones": [
                       {"shape": "box", "min": [-2 * B, -B / 3], "max": [2 * B, 1.5 * B]}]}),
    # eleventh session: HAPR-RK3 with the motion correction (and the guards', refinement.guard_motion)
    "hapr_rh15_motion": ("HAPR RH + motion correction", {"discretisation.dx": B / 15, "jet.refine_below": 1.7 * B,
                                                         "scheme.corrections": ["motion"]}),
    # thirteenth session: the thesis' RH at its resolution, B/30 -> B/60, with the motion correction
    "hapr_rh30_motion": ("HAPR RH B/30 -> B/60 + motion correction", {"jet.refine_below": 1.7 * B,
                                                                     "scheme.corrections": ["motion"]}),
    # fifteenth session: the RB entry of HAPR-RK3 at the thesis' resolution (since the eighteenth session
    # jet-plate's refinement.interface_motion resolves to "tangential"; the earlier rows ran "free")
    "hapr_rb30_motion": ("HAPR RB B/30 -> B/60 + motion correction", {"jet.refine_below": 0.7 * B,
                                                                     "scheme.corrections": ["motion"]}),
    "hapr_rb30_motion_free": ("HAPR RB B/30 -> B/60 + motion correction, whole at the interface",
                              {"jet.refine_below": 0.7 * B, "scheme.corrections": ["motion"],
                               "refinement.interface_motion": "free"}),
    "hapr_rh30_motion_free": ("HAPR RH B/30 -> B/60 + motion correction, whole at the interface",
                              {"jet.refine_below": 1.7 * B, "scheme.corrections": ["motion"],
                               "refinement.interface_motion": "free"}),
    "b60_rk3": ("uniform B/60, today's defaults (the thesis' fine reference)", {"discretisation.dx": B / 60}),
    # fourteenth session: the four-way table's dual-time entries, after the BDF2 fix of the particles
    # born since the last step
    "hapr_dts_rh30_motion": ("HAPR-DTS RH B/30 -> B/60 + motion correction",
                             {"jet.refine_below": 1.7 * B, "time.integrator": "dts", "scheme.corrections": ["motion"]}),
    "b30_dts": ("N-DTS at B/30, the defaults (time.integrator = dts alone)", {"time.integrator": "dts"}),
    "hapr_dts_rb30_motion": ("HAPR-DTS RB B/30 -> B/60 + motion correction",
                             {"jet.refine_below": 0.7 * B, "time.integrator": "dts", "scheme.corrections": ["motion"]}),
    "hapr_dts_box15": ("HAPR-DTS box B/15 -> B/30, no correction",
                       {"discretisation.dx": B / 15, "time.integrator": "dts", "scheme.corrections": [],
                        "refinement.zones": [{"shape": "box", "min": [-2 * B, -B / 3], "max": [2 * B, 1.5 * B]}]}),
    "hapr_dts_box15_motion": ("HAPR-DTS box B/15 -> B/30 + motion correction",
                              {"discretisation.dx": B / 15, "time.integrator": "dts", "scheme.corrections": ["motion"],
                               "refinement.zones": [{"shape": "box", "min": [-2 * B, -B / 3], "max": [2 * B, 1.5 * B]}]}),
    "hapr_rh15_motion_noguard": ("HAPR RH + motion correction, guards uncorrected",
                                 {"discretisation.dx": B / 15, "jet.refine_below": 1.7 * B,
                                  "scheme.corrections": ["motion"], "refinement.guard_motion": False}),
    "hapr_rb15_motion": ("HAPR RB + motion correction", {"discretisation.dx": B / 15, "jet.refine_below": 0.7 * B,
                                                         "scheme.corrections": ["motion"]}),
    "hapr_box15_motion": ("HAPR box + motion correction",
                          {"discretisation.dx": B / 15, "scheme.corrections": ["motion"], "refinement.zones": [
                              {"shape": "box", "min": [-2 * B, -B / 3], "max": [2 * B, 1.5 * B]}]}),
    "tall_hapr_pl_motion": ("tall jet, HAPR RH per-level steps + motion correction",
                            {"discretisation.dx": B / 15, "jet.inlet_height": 12 * B, "jet.refine_below": 1.7 * B,
                             "refinement.time_stepping": "per_level", "scheme.corrections": ["motion"]}),
    # twelfth session: the guards' and hybrids' fields by quadratic moving least squares (MLS-2)
    "hapr_rh15_mls2": ("HAPR RH, MLS-2 interpolation", {"discretisation.dx": B / 15, "jet.refine_below": 1.7 * B,
                                                        "refinement.interpolation": "mls2"}),
    "hapr_rb15_mls2": ("HAPR RB, MLS-2 interpolation", {"discretisation.dx": B / 15, "jet.refine_below": 0.7 * B,
                                                        "refinement.interpolation": "mls2"}),
    "hapr_box15_mls2": ("HAPR box, MLS-2 interpolation",
                        {"discretisation.dx": B / 15, "refinement.interpolation": "mls2", "refinement.zones": [
                            {"shape": "box", "min": [-2 * B, -B / 3], "max": [2 * B, 1.5 * B]}]}),
    # the tall jet (inlet at 12 B): where refinement should pay, global and per-level steps
    "tall_u15": ("tall jet, uniform B/15", {"discretisation.dx": B / 15, "jet.inlet_height": 12 * B}),
    "tall_u30": ("tall jet, uniform B/30", {"discretisation.dx": B / 30, "jet.inlet_height": 12 * B}),
    "tall_hapr_gl": ("tall jet, HAPR RH B/15 -> B/30, global step",
                     {"discretisation.dx": B / 15, "jet.inlet_height": 12 * B, "jet.refine_below": 1.7 * B}),
    "tall_hapr_pl": ("tall jet, HAPR RH B/15 -> B/30, per-level steps",
                     {"discretisation.dx": B / 15, "jet.inlet_height": 12 * B, "jet.refine_below": 1.7 * B,
                      "refinement.time_stepping": "per_level"}),
}
HAPR_RUNS = ["u15", "u30", "hapr_rh15", "hapr_rb15", "hapr_box15"]
#: the thesis' four-way table (issue 13): coarse B/30, fine B/60 below H_a = 1.7 B
FOURWAY_RUNS = ["b30_rk3", "hapr_rh30_motion", "b30_dts", "hapr_dts_rh30_motion"]
FOURWAY_METRICS = ["e_cp", "cp0", "cp_fluct", "disorder", "mass_balance", "n_particles", "steps", "wall_seconds",
                   "pseudo_iterations_per_step", "cpu_model"]
TALL_RUNS = ["tall_u15", "tall_u30", "tall_hapr_gl", "tall_hapr_pl"]
HAPR_METRICS = ["e_cp", "cp0", "cp_fluct", "force_ratio", "plate_force_n", "mass_balance", "disorder",
                "wall_crossings", "n_particles_by_level", "n_guards", "n_hybrids", "n_dormant", "refinements",
                "derefinements", "steps", "wall_seconds"]
DTS_RUNS = ["b30_rk3", "b30_rk3_motion", "b30_rk3_corr", "b30_dts1", "b30_dts2", "b30_dts5"]
METRICS = ["e_cp", "cp0", "cp_fluct", "force_ratio", "mass_balance", "disorder", "wall_crossings",
           "n_particles", "steps", "wall_seconds", "particle_steps_per_s", "pseudo_iterations_per_step"]


def run(name):
    import sphale.api as sph

    out = RUNS / name
    if (out / "summary.json").exists():
        return json.loads((out / "summary.json").read_text())
    desc, over = RUNSET[name]
    over = dict(over)
    over.setdefault("output.vtk", name in ("b30", "b30_rk3", "b30_dts1", "hapr_rh15", "hapr_rb15", "u15", "u30",
                                           "hapr_rh30_motion", "hapr_dts_rh30_motion", "b30_dts"))
    print(f"[{name}] {desc} ...", flush=True)
    res = sph.run(sph.load_case("jet-plate", over), out_dir=out, quiet=True)
    return res.summary


def load(name):
    f = RUNS / name / "summary.json"
    return json.loads(f.read_text()) if f.exists() else None


def fmt(v):
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.1e}"
    return str(v)


def table(names, metrics=METRICS):
    rows = ["| run | " + " | ".join(metrics) + " |", "|---" * (len(metrics) + 1) + "|"]
    for n in names:
        s = load(n)
        if s is None:
            continue
        rows.append(f"| {RUNSET[n][0]} | " + " | ".join(fmt(s.get(m)) for m in metrics) + " |")
    return "\n".join(rows)


def cp_figure(plt, jet_plate, jet_theory, names, file, title=None, difference=False):
    """Time-mean plate Cp of the runs ``names`` against the theory (``difference``: and, beside
    it, their difference from the theory, for means that lie within 1e-2 of it)."""
    if not all((RUNS / n / "plate_cp.csv").exists() for n in names):
        return  # a run missing here: keep the figure as it is (a part would replace the whole)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4)) if difference else plt.subplots(figsize=(7, 4))
    ax, ad = (axes if difference else (axes, None))
    xs = np.linspace(-3, 3, 601)
    ax.plot(xs, jet_theory.cp_plate(np.abs(xs)), "k--", label="theory")
    for n in names:
        xb, mean, _, _ = jet_plate.read_profile(RUNS / n)
        ax.plot(xb, mean, label=RUNSET[n][0])
        if ad is not None:
            ad.plot(xb, mean - jet_theory.cp_plate(np.abs(xb)), label=RUNSET[n][0])
    ax.set_ylabel("time-mean Cp")
    for a_ in (ax, ad) if ad is not None else (ax,):
        a_.set_xlim(-3, 3)
        a_.set_xlabel("x / B")
        a_.grid(alpha=0.3)
    if ad is not None:
        ad.set_ylabel("time-mean Cp - theory")
        ad.axhline(0.0, color="k", lw=0.5)
    if title and difference:
        fig.suptitle(title, fontsize=10)
    elif title:
        ax.set_title(title)
    (ad if ad is not None else ax).legend(fontsize=7)  # the difference panel has room for it
    fig.tight_layout()
    fig.savefig(FIG / file, dpi=120)
    plt.close(fig)


def figures():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sys.path.insert(0, str(ROOT / "src"))
    from sphale.cases import jet_plate, jet_theory

    FIG.mkdir(parents=True, exist_ok=True)
    cp_figure(plt, jet_plate, jet_theory, ("b10", "b20", "b30", "b60", "b20_acoustic"), "jet_cp_convergence.png")
    cp_figure(plt, jet_plate, jet_theory, ("hapr_rh30_motion",), "jet_hapr_rh30_cp.png",
              "HAPR RH at B/30 -> B/60 with the motion correction")
    dts_figures(plt, jet_plate, jet_theory)
    hapr_figures(plt, jet_plate, jet_theory)
    fourway_figures(plt, jet_plate, jet_theory)
    for n in ("b30",):
        if (RUNS / n / "cp.png").exists():
            (FIG / f"jet_cp_{n}.png").write_bytes((RUNS / n / "cp.png").read_bytes())


def dts_figures(plt, jet_plate, jet_theory):
    """Issue 5: mean Cp of each integrator against theory; pressure snapshots N-RK3 | N-DTS."""
    import glob

    cp_figure(plt, jet_plate, jet_theory, DTS_RUNS, "jet_cp_dts.png", "jet on a plate, dx = B/30")
    pair = [n for n in ("b30_rk3", "b30_dts1") if glob.glob(str(RUNS / n / "snapshots" / "*.vtu"))]
    if len(pair) < 2:
        return
    import meshio

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    for ax, n in zip(axes, pair):
        f = sorted(glob.glob(str(RUNS / n / "snapshots" / "*.vtu")))[-1]
        m = meshio.read(f)
        fluid = m.point_data["kind"] == 0
        summ = json.loads((RUNS / n / "summary.json").read_text())
        with open(RUNS / n / "config.toml", "rb") as fh:
            cfg = tomllib.load(fh)
        u, b = cfg["jet"]["speed"], cfg["jet"]["width"]
        q = 0.5 * cfg["fluid"]["rho0"] * u**2
        sc = ax.scatter(m.points[fluid, 0] / B, m.points[fluid, 1] / B, c=m.point_data["pressure"][fluid] / q,
                        s=1.5, cmap="viridis", vmin=-0.1, vmax=1.1, rasterized=True)
        ax.set_title(f"{RUNSET[n][0]}, t = {summ.get('t', 0.0) * u / b:.0f} B/U", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x / B")
    axes[0].set_ylabel("y / B")
    fig.colorbar(sc, ax=axes, label="Cp = p / (rho U^2 / 2)", shrink=0.8)
    fig.savefig(FIG / "jet_pressure_rk3_dts.png", dpi=130)
    plt.close(fig)


def fourway_figures(plt, jet_plate, jet_theory):
    """Issue 13: the four-way table's mean plate Cp, and the pressure of its material particles at
    the end of each run (N-RK3, HAPR-RK3, N-DTS, HAPR-DTS)."""
    cp_figure(plt, jet_plate, jet_theory, FOURWAY_RUNS, "jet_fourway_cp.png",
              "coarse B/30, fine B/60 below H_a = 1.7 B, averaged over [10, 30] B/U", difference=True)
    snaps = [(n, _last_snapshot(n)[0]) for n in FOURWAY_RUNS]
    snaps = [(n, m) for n, m in snaps if m is not None]
    if len(snaps) < len(FOURWAY_RUNS):
        return  # a run (or its snapshots) missing: keep the figure as it is
    q = 0.5 * 1000.0 * 10.0**2
    fig, axes = plt.subplots(2, 2, figsize=(11, 3.6), sharex=True, sharey=True)
    for ax, (n, m) in zip(axes.ravel(), snaps):
        pd = m.point_data
        mat = (pd["role"] == 0) & (pd["kind"] == 0)  # material fluid (no guard, hybrid, dormant, inlet)
        x = m.points[mat] / B
        sc = ax.scatter(x[:, 0], x[:, 1], c=pd["pressure"][mat] / q, s=0.8, cmap="viridis", vmin=-0.1, vmax=1.1,
                        rasterized=True)
        ax.set_title(RUNSET[n][0], fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlim(-4.2, 4.2)
        ax.set_ylim(0, 3.1)
        if "refine_below" in str(RUNSET[n][1]):
            ax.axhline(1.7, color="w", lw=0.5)
    for ax in axes[1]:
        ax.set_xlabel("x / B")
    for ax in axes[:, 0]:
        ax.set_ylabel("y / B")
    fig.colorbar(sc, ax=axes, label="Cp = p / (rho U^2 / 2), last snapshot", shrink=0.8)
    fig.savefig(FIG / "jet_fourway_pressure.png", dpi=130)
    plt.close(fig)


def _last_snapshot(name):
    import glob

    import meshio

    files = sorted(glob.glob(str(RUNS / name / "snapshots" / "snap_*.vtu")))
    return (meshio.read(files[-1]), files) if files else (None, [])


def hapr_figures(plt, jet_plate, jet_theory):
    """Issue 12: Cp of the refined runs against uniform ones; a snapshot by role and by pressure;
    the time-mean pressure along the jet axis through the interface."""
    import meshio

    cp_figure(plt, jet_plate, jet_theory, HAPR_RUNS, "jet_cp_hapr.png", "HAPR: coarse B/15, fine B/30")
    cp_figure(plt, jet_plate, jet_theory, TALL_RUNS, "jet_cp_tall.png", "tall jet (inlet at 12 B): HAPR B/15 -> B/30")
    m, files = _last_snapshot("hapr_rh15")
    if m is None:
        return
    q = 0.5 * 1000.0 * 10.0**2
    x, pd = m.points / B, m.point_data
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    names = {(0, 0): ("coarse material", "tab:blue", 6), (0, 1): ("fine material", "tab:orange", 1.5),
             (1, 0): ("coarse guard", "tab:red", 6), (1, 1): ("fine guard", "m", 1.5),
             (2, 1): ("fine hybrid", "tab:green", 1.5), (3, 0): ("dormant mother", "k", 4)}
    for (r, lv), (lab, c, size) in names.items():
        sel = (pd["role"] == r) & (pd["level"] == lv) & (pd["kind"] != 1)
        axes[0].scatter(x[sel, 0], x[sel, 1], s=size, c=c, label=lab, rasterized=True)
    axes[0].legend(fontsize=6, markerscale=2, loc="upper right")
    axes[0].set_title("HAPR RH (B/15 -> B/30 below 1.7 B): particles by role", fontsize=9)
    mat = (pd["role"] == 0) & (pd["kind"] == 0)
    sc = axes[1].scatter(x[mat, 0], x[mat, 1], c=pd["pressure"][mat] / q, s=1.5, cmap="viridis", vmin=-0.1,
                         vmax=1.1, rasterized=True)
    axes[1].set_title("material particles: Cp", fontsize=9)
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x / B")
        ax.set_xlim(-4, 4)
    axes[0].set_ylabel("y / B")
    fig.colorbar(sc, ax=axes, shrink=0.8)
    fig.savefig(FIG / "jet_hapr_roles_pressure.png", dpi=130)
    plt.close(fig)
    # pressure along the axis, |x| < B/4, averaged over the snapshots of the averaging window
    fig, ax = plt.subplots(figsize=(7, 4))
    bins = np.arange(0.0, 3.01, 0.05)
    for name, style in (("hapr_rh15", "-"), ("hapr_rb15", "-"), ("u15", ":"), ("u30", "--")):
        _, fl = _last_snapshot(name)
        if not fl:
            continue
        acc = {0: [np.zeros(bins.size), np.zeros(bins.size)], 1: [np.zeros(bins.size), np.zeros(bins.size)]}
        for f in fl[len(fl) // 3:]:
            mm = meshio.read(f)
            xx, dd = mm.points / B, mm.point_data
            for lv in (0, 1):
                sel = (np.abs(xx[:, 0]) < 0.25) & (dd["role"] == 0) & (dd["kind"] == 0) & (dd["level"] == lv)
                k = np.digitize(xx[sel, 1], bins) - 1
                np.add.at(acc[lv][0], k, dd["pressure"][sel] / q)
                np.add.at(acc[lv][1], k, 1.0)
        for lv in (0, 1):
            ok = acc[lv][1] > 0
            if ok.any():
                ax.plot(bins[ok] + 0.025, acc[lv][0][ok] / acc[lv][1][ok], style,
                        label=f"{RUNSET[name][0]}, level {lv}")
    ys = np.linspace(0, 3, 301)
    ax.plot(ys, jet_theory.cp_axis(ys), "k", lw=0.8, label="theory")
    for ha in (1.7, 0.7):
        ax.axvline(ha, color="grey", lw=0.5)
    ax.set_xlabel("y / B (jet axis)")
    ax.set_ylabel("time-mean Cp, |x| < B/4")
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(FIG / "jet_hapr_axis.png", dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="*", help="run only these (names: " + ", ".join(RUNSET) + ")")
    ap.add_argument("--report", action="store_true", help="no runs: tables and figures from existing runs")
    ap.add_argument("--runs", help="folder of the runs (default runs/validation)")
    args = ap.parse_args(argv)
    global RUNS
    if args.runs:
        RUNS = Path(args.runs)
    if not args.report:
        for n in args.only or list(RUNSET):
            s = run(n)
            print(f"[{n}] " + ", ".join(f"{m}={fmt(s.get(m))}" for m in METRICS), flush=True)
    figures()
    print(table(list(RUNSET)))
    print()
    print(table(DTS_RUNS))
    print()
    print(table(HAPR_RUNS, HAPR_METRICS))
    print()
    print(table(TALL_RUNS, HAPR_METRICS + ["particle_steps_per_s"]))
    print()
    print(table(FOURWAY_RUNS, FOURWAY_METRICS))


if __name__ == "__main__":
    main()
