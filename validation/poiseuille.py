r"""Plane Poiseuille flow: the laminar viscous term and the no-slip walls (not part of pytest).

The case is ``examples/poiseuille.toml`` (generic sections only): a channel 0 < y < L = 1 mm
between two no-slip plane walls, periodic along x, started from rest and driven by the body
force g along x; nu = 1e-6 m^2/s, u_max = g L^2 / (8 nu) = 2.5e-4 m/s, Re = 0.25,
c0 = 10 u_max, Lagrangian particles. The exact solution (Morris, Fox & Zhu 1997, eq. 21):

.. math::
    u(y, t) = \frac{g}{2\nu} y (L - y) - \sum_{n \ge 0} \frac{4 g L^2}{\nu \pi^3 (2n+1)^3}
              \sin\Big(\frac{\pi y (2n+1)}{L}\Big) \exp\Big(-\frac{(2n+1)^2 \pi^2 \nu t}{L^2}\Big)

Measured, per resolution N = L/dx: the max error of u over the particles against the steady
profile at t_end = 0.6 s and against the series at t = 0.05, 0.1, 0.2, 0.4, 0.6 s (divided by
u_max), the first time the profile is within 1 % of u_max of the steady one (the series:
ln(103)/pi^2 L^2/nu = 0.47 s), the steps, the wall time, and the share of the step spent in the
viscous pass (timed on the final state: 20 steps, then 20 x 3 viscous passes). Writes
``validation/results/poiseuille.json`` and ``docs/figures/poiseuille.png``.

Usage::

    .venv/bin/python validation/poiseuille.py                 # N = 10, 20, 40
    .venv/bin/python validation/poiseuille.py --n 10 20 40 80
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

import sphale.api as sph
from sphale.cases import get_case_module
from sphale.solver import Solver

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "examples" / "poiseuille.toml"
RESULTS = ROOT / "validation" / "results" / "poiseuille.json"
FIGURE = ROOT / "docs" / "figures" / "poiseuille.png"
TIMES = (0.05, 0.1, 0.2, 0.4, 0.6)


def series(y, t, g, nu, L, terms=200):
    """Morris et al. (1997) eq. 21: the start-up of plane Poiseuille flow from rest."""
    u = g / (2.0 * nu) * y * (L - y)
    for n in range(terms):
        k = 2 * n + 1
        u -= 4.0 * g * L**2 / (nu * math.pi**3 * k**3) * np.sin(math.pi * y * k / L) * math.exp(
            -(k * math.pi) ** 2 * nu * t / L**2)
    return u


def run(n, overrides=None, times=TIMES):
    """One resolution: profiles at ``times`` (the steps end on them), errors, timings."""
    cfg = sph.load_case(CASE, {"discretisation.dx": 1e-3 / n, "time.t_end": max(times), **(overrides or {})})
    g, nu = float(cfg.fluid.gravity[0]), float(cfg.fluid.viscosity)
    L = float(cfg.periodic.max[1])
    u_max = g * L**2 / (8.0 * nu)
    solver = Solver(cfg, get_case_module(cfg.case.template))
    state = solver.initial_state()
    out = {"n": n, "dx": 1e-3 / n, "u_max": u_max, "profiles": {}, "err_series": {}}
    out["err_steady_t"] = {}
    out["t_steady_1pct"] = None  # first time the profile is within 1 % of u_max of the steady one
    t0 = time.perf_counter()
    for t_s in times:
        while state.t < t_s * (1 - 1e-12):
            dt = min(solver.stable_dt(state), t_s - state.t)
            status = solver.step(state, dt)
            assert status.ok, status.message
            if out["t_steady_1pct"] is None:
                pa = state.particles
                y = pa.x[1, : pa.n_real]
                e = np.abs(pa.v[0, : pa.n_real] - g / (2 * nu) * y * (L - y)).max() / u_max
                if e < 0.01:
                    out["t_steady_1pct"] = state.t
        pa = state.particles
        y = pa.x[1, : pa.n_real].copy()
        u = pa.v[0, : pa.n_real].copy()
        out["err_series"][str(t_s)] = float(np.abs(u - series(y, state.t, g, nu, L)).max() / u_max)
        out["err_steady_t"][str(t_s)] = float(np.abs(u - g / (2 * nu) * y * (L - y)).max() / u_max)
        out["profiles"][str(t_s)] = (y.tolist(), u.tolist())
    out["wall_s"] = time.perf_counter() - t0
    out["steps"] = state.step
    pa = state.particles
    y = pa.x[1, : pa.n_real]
    out["err_steady"] = float(np.abs(pa.v[0, : pa.n_real] - g / (2 * nu) * y * (L - y)).max() / u_max)
    out["v_y_max"] = float(np.abs(pa.v[1, : pa.n_real]).max() / u_max)
    out["rho_dev"] = float(np.abs(pa.rho[: pa.n_real] / cfg.fluid.rho0 - 1.0).max())
    out["mass_drift"] = solver.conservation(state)["mass_drift"]
    out["n_particles"] = int(pa.n_real)
    # the viscous pass against a whole step, timed on the final state
    reps = 20
    t1 = time.perf_counter()
    for _ in range(reps):
        solver.step(state, solver.stable_dt(state))
    t_step = (time.perf_counter() - t1) / reps
    t2 = time.perf_counter()
    for _ in range(reps * solver.tableau.stages):
        solver.viscous_rates(pa, solver.work.k["mv"][0])
    t_visc = (time.perf_counter() - t2) / reps
    out["step_ms"] = 1e3 * t_step
    out["viscous_ms_per_step"] = 1e3 * t_visc
    out["viscous_share"] = t_visc / t_step
    return out


def plot(results, path=FIGURE):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fine = max(results, key=lambda r: r["n"])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2))
    L = 1e-3
    yy = np.linspace(0.0, L, 201)
    g, nu = 2e-3, 1e-6
    for k, t_s in enumerate(TIMES):
        key = str(t_s)
        if key not in fine["profiles"]:
            continue
        y, u = (np.asarray(a) for a in fine["profiles"][key])
        ax.plot(y / L, u / fine["u_max"], ".", ms=2.5, color=f"C{k}")
        ax.plot(yy / L, series(yy, t_s, g, nu, L) / fine["u_max"], "-", lw=1, color=f"C{k}",
                label=f"t = {t_s:g} s")
    ax.set_xlabel("y / L")
    ax.set_ylabel("u / u_max")
    ax.set_title(f"N = {fine['n']} across: particles (dots), series (lines)")
    ax.legend(fontsize=8)
    ns = np.array([r["n"] for r in results], float)
    err = np.array([r["err_steady"] for r in results])
    bx.loglog(ns, err, "o-", label="steady profile, t = 0.6 s")
    err_t = np.array([r["err_series"][str(TIMES[-1])] for r in results])
    bx.loglog(ns, err_t, "s--", label="series at t = 0.6 s")
    bx.loglog(ns, err[0] * (ns / ns[0]) ** -2, "k:", lw=1, label="slope -2")
    bx.axhline(0.02, color="gray", lw=0.8, label="2 % (the test's bound, N = 20)")
    yy_t = np.linspace(0.0, L, 401)
    rest = np.abs(series(yy_t, TIMES[-1], g, nu, L) - g / (2 * nu) * yy_t * (L - yy_t)).max() / fine["u_max"]
    bx.axhline(rest, color="C1", lw=0.8, ls=":", label=f"series - steady at t = {TIMES[-1]:g} s ({rest:.4f})")
    bx.set_xticks(ns, [f"{int(v)}" for v in ns])
    bx.minorticks_off()
    bx.set_xlabel("N = L / dx")
    bx.set_ylabel("max |u - u_exact| / u_max")
    bx.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--eulerian", action="store_true", help="scheme.motion = eulerian")
    args = ap.parse_args(argv)
    over = {"scheme.motion": "eulerian"} if args.eulerian else {}
    results = []
    for n in args.n:
        r = run(n, over)
        results.append(r)
        print(f"N = {n:3d}: {r['n_particles']} particles, {r['steps']} steps, {r['wall_s']:.1f} s; "
              f"steady error {r['err_steady']:.4f}, series error "
              + ", ".join(f"t={t}: {e:.4f}" for t, e in r["err_series"].items())
              + f"; within 1 % at t = {r['t_steady_1pct']}; |v_y| {r['v_y_max']:.1e}, |rho/rho0 - 1| {r['rho_dev']:.1e}; step {r['step_ms']:.2f} ms, "
              f"viscous {r['viscous_ms_per_step']:.2f} ms ({100 * r['viscous_share']:.0f} %)", flush=True)
    if not args.eulerian:
        plot(results)
    slim = [{k: v for k, v in r.items() if k != "profiles"} for r in results]
    meta = {"command": "validation/poiseuille.py " + " ".join(argv or []), "date": datetime.datetime.now(
        datetime.timezone.utc).isoformat(timespec="seconds"), "machine": platform.node(), "motion":
        "eulerian" if args.eulerian else "lagrangian", "threads": __import__("numba").get_num_threads()}
    path = RESULTS if not args.eulerian else RESULTS.with_name("poiseuille_eulerian.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"meta": meta, "results": slim}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
