r"""Convergence and dissipation studies on the periodic cases (not part of pytest).

Studies (``--only`` picks some; each can run alone, results accumulate):

``gresho``       L1 error of u_theta at three resolutions; observed order = slope of
                 ``polyfit(log dx, log err)``. Full: n = 25, 50, 100 to t = 0.5;
                 quick: n = 20, 40, 80 to t = 0.1.
``riemann``      L1 errors of rho and u of the Tait Riemann tube at three resolutions.
                 Full: n = 200, 400, 800; quick: n = 100, 200, 400 (t = 0.2 L/c0 both).
``tg-limiters``  2D Taylor-Green KE(t)/KE(0) at n = 50 for each MUSCL limiter
                 (minmod, vanleer, vanalbada, none, unlimited) with the acoustic Riemann
                 solver and no correction (the schema defaults). Full: to t = 1;
                 quick: to t = 0.2.
``tg-limiters-ld`` the same with the low-dissipation solver and the particle-motion
                 correction, alpha = -1 (the taylor-green case file's scheme since cb71ad1).
``tg3d``         3D Taylor-Green at its defaults (n = 16, t = 0.2), acoustic and
                 low-dissipation Riemann solvers (quick: acoustic only).

Each study stores its numbers in ``validation/results/<study>_<mode>.json`` (with the
command, the machine and the wall time), draws ``docs/figures/<study>_<mode>.png`` and
then the Markdown tables of every stored result are rewritten between the markers
``<!-- BEGIN generated -->`` / ``<!-- END generated -->`` of the study's validation page
(``PAGES``: docs/validation/gresho.md, riemann-tube.md, taylor-green.md; text outside the markers
is kept).

Usage::

    .venv/bin/python validation/convergence.py --quick                # every study, quick
    .venv/bin/python validation/convergence.py --only gresho          # one study, full
    .venv/bin/python validation/convergence.py --tables-only          # rewrite the tables
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "validation" / "results"
FIGURES = ROOT / "docs" / "figures"
VALIDATION = ROOT / "docs" / "validation"
#: the page of the documentation site that holds each study's tables and figures
PAGES = {"gresho": VALIDATION / "gresho.md", "riemann": VALIDATION / "riemann-tube.md",
         "tg-limiters": VALIDATION / "taylor-green.md", "tg-limiters-ld": VALIDATION / "taylor-green.md",
         "tg3d": VALIDATION / "taylor-green.md"}
BEGIN, END = "<!-- BEGIN generated -->", "<!-- END generated -->"

LIMITERS = ("minmod", "vanleer", "vanalbada", "none", "unlimited")
STUDIES = ("gresho", "riemann", "tg-limiters", "tg-limiters-ld", "tg3d")
#: the scheme of each Taylor-Green limiter study (pinned: the case file's [scheme] may change)
TG_SCHEMES = {
    "tg-limiters": {"scheme.riemann": "acoustic", "scheme.corrections": [], "scheme.motion": "lagrangian"},
    "tg-limiters-ld": {"scheme.riemann": "low_dissipation", "scheme.corrections": ["motion"],
                       "scheme.alpha": -1.0, "scheme.motion": "lagrangian"},
}


# ---------------------------------------------------------------------------
# Running a case (in memory, recording a history)
# ---------------------------------------------------------------------------
def run_case(name, overrides, history_every=None):
    """Run ``name`` to ``time.t_end``. Returns (summary, history [(t, summary)], state, solver, wall)."""
    import sphale.api as sph
    from sphale.cases import get_case_module
    from sphale.solver import Solver

    cfg = sph.load_case(name, overrides)
    solver = Solver(cfg, get_case_module(cfg.case.template))
    state = solver.initial_state()
    t_end = float(cfg.time.t_end)
    history = [(0.0, solver.summary(state))]
    wall0 = time.perf_counter()
    while state.t < t_end * (1.0 - 1e-12):
        dt = min(solver.stable_dt(state), t_end - state.t)
        status = solver.step(state, dt)
        msg = status.message if not status.ok else solver.diagnose(state)
        if msg:
            raise RuntimeError(f"{name} {overrides}: {msg}")
        if history_every and state.step % history_every == 0:
            history.append((state.t, solver.summary(state)))
    wall = time.perf_counter() - wall0
    summary = solver.summary(state)
    if history_every:
        history.append((state.t, summary))
    return summary, history, state, solver, wall


def scheme_of(cfg) -> dict:
    """The numerics that matter for a comparison (scheme, time, h/dx, kernel)."""
    d = cfg.discretisation
    return {**{k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.scheme.model_dump().items()},
            "integrator": cfg.time.integrator, "cfl": cfg.time.cfl, "h_over_dx": d.h_over_dx,
            "kernel": d.kernel}


def observed_order(dx, err):
    """Slope of polyfit(log dx, log err)."""
    return float(np.polyfit(np.log(np.asarray(dx)), np.log(np.asarray(err)), 1)[0])


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ---------------------------------------------------------------------------
# Studies
# ---------------------------------------------------------------------------
def study_gresho(quick):
    from sphale.cases import gresho

    ns, t_end = ((20, 40, 80), 0.1) if quick else ((25, 50, 100), 0.5)
    rows, profiles = [], []
    for n in ns:
        s, _, state, solver, wall = run_case("gresho", {"gresho.n": n, "time.t_end": t_end})
        pa = state.particles
        ut, r = gresho.u_theta(pa.real("x"), pa.real("v"))
        profiles.append((n, r, ut))
        rows.append({"n": n, "dx": 1.0 / n, "particles": pa.n_real, "steps": state.step,
                     "l1_error_u_theta": s["l1_error_u_theta"],
                     "kinetic_energy_ratio": s["kinetic_energy_ratio"],
                     "volume_drift": s["volume_drift"], "mass_drift": s["mass_drift"],
                     "momentum_drift": s["momentum_drift"], "wall_s": wall})
        print(f"  gresho n = {n}: L1(u_theta) = {s['l1_error_u_theta']:.4g}, "
              f"KE/KE0 = {s['kinetic_energy_ratio']:.4f}, {wall:.1f} s", flush=True)
    order = observed_order([r["dx"] for r in rows], [r["l1_error_u_theta"] for r in rows])
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    rr = np.linspace(0, 0.6, 500)
    for n, r, ut in profiles:
        ax[0].plot(r, ut, ".", ms=1.5, label=f"n = {n}")
    ax[0].plot(rr, gresho.u_theta_exact(rr), "k-", lw=1, label="exact")
    ax[0].set(xlabel="r [m]", ylabel="u_theta [m/s]", title=f"Gresho vortex, t = {t_end}", xlim=(0, 0.6))
    ax[0].legend()
    dx = np.array([r["dx"] for r in rows])
    err = np.array([r["l1_error_u_theta"] for r in rows])
    ax[1].loglog(dx, err, "o-", label=f"L1(u_theta), slope {order:.2f}")
    ax[1].loglog(dx, err[0] * (dx / dx[0]), "k--", lw=0.8, label="order 1")
    ax[1].loglog(dx, err[0] * (dx / dx[0]) ** 2, "k:", lw=0.8, label="order 2")
    ax[1].set(xlabel="dx [m]", ylabel="L1 error / u_max")
    ax[1].legend()
    fig.tight_layout()
    return {"params": {"n": list(ns), "t_end": t_end, "scheme": scheme_of(solver.cfg)},
            "rows": rows, "order": {"l1_error_u_theta": order}}, fig


def study_riemann(quick):
    from sphale.cases import riemann_tube

    ns = (100, 200, 400) if quick else (200, 400, 800)
    rows, profiles = [], []
    for n in ns:
        s, _, state, solver, wall = run_case("riemann-tube", {"riemann_problem.n": n})
        pa = state.particles
        profiles.append((n, pa.real("x")[0].copy(), pa.real("rho").copy(), pa.real("v")[0].copy()))
        rows.append({"n": n, "dx": 1.0 / n, "particles": pa.n_real, "steps": state.step,
                     "l1_error_rho": s["l1_error_rho"], "l1_error_u": s["l1_error_u"],
                     "volume_drift": s["volume_drift"], "mass_drift": s["mass_drift"],
                     "momentum_drift": s["momentum_drift"], "wall_s": wall})
        print(f"  riemann n = {n}: L1(rho) = {s['l1_error_rho']:.4g}, L1(u) = {s['l1_error_u']:.4g}, "
              f"{wall:.1f} s", flush=True)
    dx = [r["dx"] for r in rows]
    order = {k: observed_order(dx, [r[k] for r in rows]) for k in ("l1_error_rho", "l1_error_u")}
    cfg = solver.cfg
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    xx = np.linspace(0.25, 0.75, 2001)
    ex = riemann_tube.exact(xx, state.t, cfg)
    for n, x, rho, u in profiles:
        sel = np.abs(x - 0.5) <= 0.25
        ax[0].plot(x[sel], rho[sel], ".", ms=2, label=f"n = {n}")
        ax[1].plot(x[sel], u[sel], ".", ms=2, label=f"n = {n}")
    ax[0].plot(xx, ex["rho"], "k-", lw=1, label="exact")
    ax[1].plot(xx, ex["u"], "k-", lw=1, label="exact")
    ax[0].set(xlabel="x [m]", ylabel="rho [kg/m^3]", title=f"central problem, t = {state.t:.3g} s")
    ax[1].set(xlabel="x [m]", ylabel="u [m/s]")
    ax[0].legend()
    for k, lab in (("l1_error_rho", "L1(rho)/drho"), ("l1_error_u", "L1(u)/du")):
        e = [r[k] for r in rows]
        ax[2].loglog(dx, e, "o-", label=f"{lab}, slope {order[k]:.2f}")
    d = np.array(dx)
    ax[2].loglog(d, rows[0]["l1_error_u"] * (d / d[0]) ** 0.5, "k:", lw=0.8, label="order 1/2")
    ax[2].loglog(d, rows[0]["l1_error_u"] * (d / d[0]), "k--", lw=0.8, label="order 1")
    ax[2].set(xlabel="dx [m]", ylabel="L1 error (relative to the jump)")
    ax[2].legend()
    fig.tight_layout()
    rp = cfg.riemann_problem
    return {"params": {"n": list(ns), "t_end": cfg.time.t_end, "c0": cfg.fluid.c0,
                       "states": [rp.rho_l, rp.u_l, rp.rho_r, rp.u_r],
                       "layers": riemann_tube.strip_layers(cfg), "scheme": scheme_of(cfg)},
            "rows": rows, "order": order}, fig


def study_tg_limiters(quick, study="tg-limiters"):
    t_end = 0.2 if quick else 1.0
    n = 50
    rows, curves = [], []
    every = 10
    scheme = TG_SCHEMES[study]
    for lim in LIMITERS:
        s, hist, state, solver, wall = run_case(
            "taylor-green", {"taylor_green.n": n, "time.t_end": t_end, **scheme, "scheme.limiter": lim},
            every)
        curves.append((lim, [h[0] for h in hist], [h[1]["kinetic_energy_ratio"] for h in hist]))
        at = {}
        for t_mark in (0.2, 0.5, 1.0):
            if t_mark <= t_end + 1e-12:
                at[f"ke_{t_mark:g}"] = float(np.interp(t_mark, curves[-1][1], curves[-1][2]))
        rows.append({"limiter": lim, "n": n, "steps": state.step, "t_end": t_end,
                     "kinetic_energy_ratio": s["kinetic_energy_ratio"],
                     "velocity_l1_error": s["velocity_l1_error"], "mass_drift": s["mass_drift"],
                     "momentum_drift": s["momentum_drift"], "wall_s": wall, **at})
        print(f"  taylor-green n = {n}, {lim}: KE/KE0(t = {t_end:g}) = {s['kinetic_energy_ratio']:.4f}, "
              f"{wall:.1f} s", flush=True)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for lim, t, ke in curves:
        ax.plot(t, ke, label=lim)
    title = {"tg-limiters": "acoustic", "tg-limiters-ld": "low-dissipation + motion correction"}[study]
    ax.set(xlabel="t [s]", ylabel="KE / KE0", title=f"2D Taylor-Green, n = {n}, {title}")
    ax.legend()
    fig.tight_layout()
    sch = scheme_of(solver.cfg)
    sch["limiter"] = list(LIMITERS)
    return {"params": {"n": n, "t_end": t_end, "scheme": sch}, "rows": rows}, fig


def study_tg3d(quick):
    solvers = ("acoustic",) if quick else ("acoustic", "low_dissipation")
    rows, curves = [], []
    for rs in solvers:
        s, hist, state, solver, wall = run_case("taylor-green-3d", {"scheme.riemann": rs}, 5)
        curves.append((rs, [h[0] for h in hist], [h[1]["kinetic_energy_ratio"] for h in hist]))
        sch = scheme_of(solver.cfg)
        rows.append({"riemann": rs, "n": solver.cfg.taylor_green.n, "particles": state.particles.n_real,
                     "steps": state.step, "t_end": state.t,
                     "kinetic_energy_ratio": s["kinetic_energy_ratio"], "volume_drift": s["volume_drift"],
                     "mass_drift": s["mass_drift"], "momentum_drift": s["momentum_drift"], "wall_s": wall})
        print(f"  taylor-green-3d {rs}: KE/KE0 = {s['kinetic_energy_ratio']:.4f}, {wall:.1f} s", flush=True)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for rs, t, ke in curves:
        ax.plot(t, ke, label=rs)
    ax.set(xlabel="t [s]", ylabel="KE / KE0", title="3D Taylor-Green, n = 16 (minmod, lagrangian)")
    ax.legend()
    fig.tight_layout()
    sch["riemann"] = list(solvers)
    return {"params": {"n": rows[0]["n"], "t_end": rows[0]["t_end"], "scheme": sch},
            "rows": rows}, fig


RUNNERS = {"gresho": study_gresho, "riemann": study_riemann, "tg-limiters": study_tg_limiters,
           "tg-limiters-ld": lambda quick: study_tg_limiters(quick, "tg-limiters-ld"), "tg3d": study_tg3d}


# ---------------------------------------------------------------------------
# Machine, results, Markdown
# ---------------------------------------------------------------------------
def machine() -> str:
    import numba

    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{os.cpu_count()}-core sandbox ({model}), shared with other jobs; numba "
            f"{numba.__version__}, {numba.get_num_threads()} threads, layer "
            f"{numba.config.THREADING_LAYER}; Python {platform.python_version()}")


def code_state() -> str:
    """The commit and the tracked files changed since (the tree others edit is shared)."""
    import subprocess

    try:
        run = lambda *a: subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True, text=True,
                                        check=True).stdout.strip()
        head = run("rev-parse", "--short", "HEAD")
        dirty = [line[3:] for line in run("status", "--porcelain", "--untracked-files=no").splitlines()]
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return f"commit {head}" + (f" + uncommitted changes in {', '.join(dirty)}" if dirty else " (clean)")


def _f(v, fmt=".4g"):
    return "-" if v is None else (f"{v:{fmt}}" if isinstance(v, float) else str(v))


def tables(studies=STUDIES) -> str:
    out = []
    for study in studies:
        for mode in ("quick", "full"):
            path = RESULTS / f"{study}_{mode}.json"
            if not path.is_file():
                continue
            d = json.loads(path.read_text())
            out.append(f"### {study} ({mode})\n")
            out.append(f"Command: `{d['command']}`  ")
            out.append(f"Machine: {d['machine']}  ")
            out.append(f"Code: {d.get('code', 'not recorded')}  ")
            out.append(f"Date: {d['date']}, wall time of the study {d['wall_s']:.0f} s  ")
            out.append(f"Parameters: `{json.dumps(d['params'])}`\n")
            rows = d["rows"]
            if study == "gresho":
                out.append("| n | particles | steps | L1(u_theta)/u_max | KE/KE0 | volume drift | mass drift "
                           "| momentum drift | wall [s] |")
                out.append("|---|---|---|---|---|---|---|---|---|")
                for r in rows:
                    out.append(f"| {r['n']} | {r['particles']} | {r['steps']} | {_f(r['l1_error_u_theta'])} | "
                               f"{_f(r['kinetic_energy_ratio'])} | {_f(r['volume_drift'], '.2e')} | "
                               f"{_f(r['mass_drift'], '.1e')} | {_f(r['momentum_drift'], '.1e')} | "
                               f"{_f(r['wall_s'], '.1f')} |")
                out.append(f"\nObserved order of L1(u_theta): **{d['order']['l1_error_u_theta']:.2f}**\n")
            elif study == "riemann":
                out.append("| n | particles | steps | L1(rho)/drho | L1(u)/du | volume drift | mass drift "
                           "| momentum drift | wall [s] |")
                out.append("|---|---|---|---|---|---|---|---|---|")
                for r in rows:
                    out.append(f"| {r['n']} | {r['particles']} | {r['steps']} | {_f(r['l1_error_rho'])} | "
                               f"{_f(r['l1_error_u'])} | {_f(r['volume_drift'], '.2e')} | "
                               f"{_f(r['mass_drift'], '.1e')} | {_f(r['momentum_drift'], '.1e')} | "
                               f"{_f(r['wall_s'], '.1f')} |")
                o = d["order"]
                out.append(f"\nObserved orders: L1(rho) **{o['l1_error_rho']:.2f}**, "
                           f"L1(u) **{o['l1_error_u']:.2f}**\n")
            elif study.startswith("tg-limiters"):
                marks = [k for k in ("ke_0.2", "ke_0.5", "ke_1") if k in rows[0]]
                out.append("| limiter | steps | " + " | ".join(f"KE/KE0 at t = {k[3:]}" for k in marks)
                           + " | velocity L1 / U | momentum drift | wall [s] |")
                out.append("|---|---|" + "---|" * len(marks) + "---|---|---|")
                for r in rows:
                    out.append(f"| {r['limiter']} | {r['steps']} | "
                               + " | ".join(_f(r[k], ".4f") for k in marks)
                               + f" | {_f(r['velocity_l1_error'])} | {_f(r['momentum_drift'], '.1e')} | "
                               f"{_f(r['wall_s'], '.1f')} |")
                out.append("")
            elif study == "tg3d":
                out.append("| Riemann solver | n | particles | steps | t | KE/KE0 | volume drift | mass drift "
                           "| momentum drift | wall [s] |")
                out.append("|---|---|---|---|---|---|---|---|---|---|")
                for r in rows:
                    out.append(f"| {r['riemann']} | {r['n']} | {r['particles']} | {r['steps']} | "
                               f"{_f(r['t_end'])} | {_f(r['kinetic_energy_ratio'], '.4f')} | "
                               f"{_f(r['volume_drift'], '.2e')} | {_f(r['mass_drift'], '.1e')} | "
                               f"{_f(r['momentum_drift'], '.1e')} | {_f(r['wall_s'], '.1f')} |")
                out.append("")
            fig = f"../figures/{study}_{mode}.png"
            if (FIGURES / f"{study}_{mode}.png").is_file():
                out.append(f"![{study} {mode}]({fig})\n")
    return "\n".join(out) + "\n"


def write_markdown() -> None:
    for page in dict.fromkeys(PAGES.values()):
        body = tables([s for s in STUDIES if PAGES[s] == page])
        if page.is_file():
            text = page.read_text()
            if BEGIN in text and END in text:
                head, rest = text.split(BEGIN, 1)
                tail = rest.split(END, 1)[1]
                page.write_text(f"{head}{BEGIN}\n{body}{END}{tail}")
                continue
        page.parent.mkdir(parents=True, exist_ok=True)
        page.write_text(f"# {page.stem}\n\nGenerated by `validation/convergence.py`.\n\n{BEGIN}\n{body}{END}\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small/short variants of the studies")
    ap.add_argument("--only", action="append", choices=STUDIES, help="run only this study (repeatable)")
    ap.add_argument("--tables-only", action="store_true", help="rewrite the Markdown from stored results")
    ap.add_argument("--code-state", help="what code ran (default: git commit and changed files)")
    args = ap.parse_args(argv)
    if not args.tables_only:
        mode = "quick" if args.quick else "full"
        RESULTS.mkdir(parents=True, exist_ok=True)
        FIGURES.mkdir(parents=True, exist_ok=True)
        command = ("python validation/convergence.py" + (" --quick" if args.quick else "")
                   + "".join(f" --only {s}" for s in args.only or []))
        for study in args.only or STUDIES:
            print(f"{study} ({mode})", flush=True)
            t0 = time.perf_counter()
            result, fig = RUNNERS[study](args.quick)
            wall = time.perf_counter() - t0
            fig.savefig(FIGURES / f"{study}_{mode}.png", dpi=110)
            result.update({"study": study, "mode": mode, "command": command.strip(), "machine": machine(),
                           "code": args.code_state or code_state(),
                           "date": datetime.date.today().isoformat(), "wall_s": wall})
            (RESULTS / f"{study}_{mode}.json").write_text(json.dumps(result, indent=1) + "\n")
            print(f"  {study}: {wall:.0f} s", flush=True)
    write_markdown()
    print(tables())
    return 0


if __name__ == "__main__":
    sys.exit(main())
