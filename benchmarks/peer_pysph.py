"""Peer run: PySPH's own ``dam_break_2d`` example and sphale on the same geometry, back to back.

::

    python benchmarks/peer_pysph.py [--tf 0.57] [--threads 2] [--order pysph,sphale]
                                    [--integrator rk3|dts] [--peer-python build/peer-venv/bin/python]
                                    [--omp-wait-policy passive|active|default] [--no-openmp]
                                    [--json FILE] [--work DIR] [--skip-pysph | --skip-sphale]

PySPH is not a dependency of sphale: it lives in the optional extra ``peer`` of pyproject.toml
and is installed into a separate virtual environment (see benchmarks/README.md)::

    python3.11 -m venv build/peer-venv
    build/peer-venv/bin/pip install --pre -e '.[peer]'   # or: pip install --pre pysph==1.0b2

This file is both the driver (run by sphale's python) and the PySPH worker (``--pysph-worker``,
run by the peer venv's python in a subprocess, with OMP_NUM_THREADS = --threads). The worker
imports only numpy and pysph.

PySPH side: ``pysph.examples.dam_break_2d.DamBreak2D`` as published, default scheme (WCSPH,
PEC integrator, adaptive dt), dx = 0.03, ``--openmp`` (a switch of compyle's ArgumentParser,
which PySPH's Application uses; compyle's default is off). The only addition is a ``post_step``
hook that records (t, wall time, front) after every step; output files are off
(``--disable-output``). OMP_WAIT_POLICY is ``passive`` unless ``--omp-wait-policy`` says
otherwise: with libgomp's default (threads spin at barriers) and another process holding one of
the 2 cores, the 2-thread solve was measured 12 and 22 times slower than with ``passive`` (smoke runs).
``Application.setup()`` generates and compiles the Cython code (or loads it from
``~/.pysph/source``): it is timed apart from ``solve()``.

sphale side: ``benchmarks/cases/dam_break_pysph.toml`` (template ``dam_break``), N-RK3 by default,
``--integrator dts`` sets time.integrator = "dts", time.cfl = 1. A warm-up run of 2 steps in the
same process loads (or compiles) the Numba cache first; it is timed apart. A Solver subclass
records (t, wall, front) after every step, as the PySPH hook does.

Fronts: ``max x`` of all fluid particles (what the example's own post-processing plots), and the
bed front (max x of the fluid particles in the lowest 3 dx above the lowest fluid particle:
the definition of sphale's dam-break case), both over a = 1 m, interpolated at
T = t sqrt(2 g / a) = 1, 1.5, 2, 2.5 and compared with Martin & Moyce (1952) (the table of
``sphale.cases.dam_break``). Wall times: the whole solve to ``--tf`` and, read off the per-step
record, the wall time at the first step that reaches t >= 0.5 s.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASE = HERE / "cases" / "dam_break_pysph.toml"
G = 9.81
A = 1.0  # column width a
T_PROBES = (1.0, 1.5, 2.0, 2.5)
T_WALL = 0.5  # wall time is also reported up to this simulated time
DX = 0.03  # the example's spacing (module constant dx of dam_break_2d)


def fronts(x, y, dx):
    """(max x of all fluid particles, bed front: max x over y < y.min() + 3 dx)."""
    if x.size == 0:
        return float("nan"), float("nan")
    bed = y < y.min() + 3.0 * dx
    return float(x.max()), float(x[bed].max())


def _load():
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return float("nan")


# ---------------------------------------------------------------------------
# PySPH worker (peer venv)
# ---------------------------------------------------------------------------
def pysph_worker(args) -> None:
    import pysph
    from compyle.config import get_config
    from pysph.examples import dam_break_2d as ex

    rec = {"t": [], "wall": [], "xmax": [], "bed": []}

    class Recorded(ex.DamBreak2D):
        def post_step(self, solver):
            # called after integrator.step, before solver.t += dt
            fl = self.particles[0]
            xm, bd = fronts(fl.x, fl.y, ex.dx)
            rec["t"].append(float(solver.t + solver.dt))
            rec["wall"].append(time.perf_counter())
            rec["xmax"].append(xm)
            rec["bed"].append(bd)

    cache = Path.home() / ".pysph" / "source"
    n_cached0 = len(list(cache.rglob("*.so"))) if cache.is_dir() else 0
    out = Path(args.work) / "pysph"
    argv = ["--tf", repr(args.tf), "--disable-output", "-d", str(out), "--quiet"]
    if not args.no_openmp:
        argv.append("--openmp")
    if args.max_steps:
        argv += ["--max-steps", str(args.max_steps)]
    load0 = _load()
    t0 = time.perf_counter()
    app = Recorded(fname="dam_break_2d")
    app.setup(argv)
    t1 = time.perf_counter()
    fluid, boundary = app.particles[0], app.particles[1]
    xm0, bd0 = fronts(fluid.x, fluid.y, ex.dx)
    app.solve()
    t2 = time.perf_counter()
    n_cached1 = len(list(cache.rglob("*.so"))) if cache.is_dir() else 0
    sol = app.solver
    res = {
        "code": "pysph", "version": pysph.__version__, "example": "pysph.examples.dam_break_2d",
        "argv": argv, "scheme": app.options.scheme, "integrator": type(sol.integrator).__name__,
        "openmp": bool(get_config().use_openmp), "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
        "dx": ex.dx, "hdx": ex.hdx, "h": ex.h, "m": ex.m, "c0": ex.co, "rho0": ex.ro,
        "gamma": ex.gamma, "alpha": ex.alpha, "g": ex.g,
        "n_fluid": int(fluid.get_number_of_particles()),
        "n_boundary": int(boundary.get_number_of_particles()),
        "setup_s": t1 - t0, "compiled_now": n_cached1 > n_cached0,
        "solve_s": t2 - t1, "steps": int(sol.count), "t": float(sol.t),
        "front0": [xm0, bd0], "load_average": [load0, _load()],
        "record": {"t": rec["t"], "wall": [w - t1 for w in rec["wall"]], "xmax": rec["xmax"],
                   "bed": rec["bed"]},
    }
    Path(args.result).write_text(json.dumps(res))


def run_pysph(args) -> dict:
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    result = work / "pysph_result.json"
    result.unlink(missing_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads))
    if args.omp_wait_policy != "default":
        env["OMP_WAIT_POLICY"] = args.omp_wait_policy
    else:
        env.pop("OMP_WAIT_POLICY", None)
    cmd = [args.peer_python, str(Path(__file__).resolve()), "--pysph-worker", "--tf", repr(args.tf),
           "--work", str(work), "--result", str(result)]
    if args.max_steps:
        cmd += ["--max-steps", str(args.max_steps)]
    if args.no_openmp:
        cmd.append("--no-openmp")
    print(f"[peer] PySPH: {' '.join(cmd)} (OMP_NUM_THREADS={args.threads}, "
          f"OMP_WAIT_POLICY={env.get('OMP_WAIT_POLICY', '(libgomp default)')})", flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, cwd=str(work))
    res = json.loads(result.read_text())
    res["process_s"] = time.perf_counter() - t0
    res["threads"] = args.threads
    res["n_total"] = res["n_fluid"] + res["n_boundary"]
    return res


# ---------------------------------------------------------------------------
# sphale side (this process)
# ---------------------------------------------------------------------------
def run_sphale(args) -> dict:
    import numba

    import sphale
    import sphale.api as sph
    from sphale.cases.dam_break import front as bed_front_of
    from sphale.particles.arrays import FLUID
    from sphale.solver import Solver

    over = {"time.t_end": args.tf}
    if args.integrator == "dts":
        over.update({"time.integrator": "dts", "time.cfl": 1.0})
    if args.max_steps:
        over["time.max_steps"] = args.max_steps
    # --set strings after the script's own keys (later ones win), in the CLI's KEY=TOML form
    cfg = sph.load_case(str(CASE), [f"{k}={json.dumps(v)}" for k, v in over.items()] + list(args.set))
    over = {**over, **dict(a.split("=", 1) for a in args.set)}
    dx = float(cfg.discretisation.dx)
    rec = {"t": [], "wall": [], "xmax": [], "bed": [], "n_ghost": []}

    class Recorded(Solver):
        def step(self, state, dt):
            st = super().step(state, dt)
            pa = state.particles
            n = pa.n_real
            fl = pa.kind[:n] == FLUID
            rec["t"].append(float(state.t))
            rec["wall"].append(time.perf_counter())
            rec["xmax"].append(float(pa.x[0, :n][fl].max()))
            rec["bed"].append(bed_front_of(pa, dx))
            rec["n_ghost"].append(int(pa.n_ghost))
            return st

    Recorded.__module__ = Solver.__module__  # Simulation takes State from the solver class's module

    print(f"[peer] sphale: {CASE.relative_to(ROOT)} {over} threads={args.threads}", flush=True)
    t0 = time.perf_counter()
    sph.run(cfg.with_updates({"time.max_steps": 2}), threads=args.threads)  # Numba cache load / compile
    warm_s = time.perf_counter() - t0
    rec = {k: [] for k in rec}
    load0 = _load()
    out = Path(args.work) / "sphale"
    t1 = time.perf_counter()
    res = sph.run(cfg, out_dir=out, threads=args.threads, solver_cls=Recorded)
    t2 = time.perf_counter()
    s = res.summary
    kind = res.fields["kind"]
    x = res.fields["x"]
    n_fluid = int((kind == FLUID).sum())
    pa0 = sph.get_case_module(cfg.case.template).make_particles(cfg)
    f0 = pa0.kind[: pa0.n_real] == FLUID
    front0 = fronts(pa0.x[0, : pa0.n_real][f0], pa0.x[-1, : pa0.n_real][f0], dx)
    n_ghost = np.asarray(rec["n_ghost"], float)
    return {
        "code": "sphale", "version": getattr(sphale, "__version__", "?"), "case": str(CASE.relative_to(ROOT)),
        "overrides": over, "integrator": cfg.time.integrator, "cfl": float(cfg.time.cfl),
        "riemann": cfg.scheme.riemann, "limiter": cfg.scheme.limiter, "kernel": cfg.discretisation.kernel,
        "h_over_dx": float(cfg.discretisation.h_over_dx), "dx": dx, "c0": float(cfg.fluid.c0),
        "threads": int(numba.get_num_threads()), "threading_layer": s.get("threading_layer"),
        "n_fluid": n_fluid, "n_real": int(s["n_particles"]),
        "n_ghost_mean": float(n_ghost.mean()) if n_ghost.size else float("nan"),
        "warmup_s": warm_s, "solve_s": t2 - t1, "wall_seconds_summary": float(s["wall_seconds"]),
        "steps": int(s["steps"]), "t": float(s["t"]), "status": s.get("status"),
        "front0": list(front0), "load_average": [load0, _load()],
        "case_summary_fronts": {k: v for k, v in s.items() if k.startswith("front_Z")},
        "pseudo_iterations": s.get("pseudo_iterations"),
        "record": {"t": rec["t"], "wall": [w - t1 for w in rec["wall"]], "xmax": rec["xmax"],
                   "bed": rec["bed"]},
        "x_final_max": float(x[0][kind == FLUID].max()),
    }


# ---------------------------------------------------------------------------
# Comparison
# ---------------------------------------------------------------------------
def reference():
    from sphale.cases.dam_break import read_reference

    return read_reference()


def derive(r: dict) -> dict:
    rec = r["record"]
    t = np.asarray(rec["t"])
    wall = np.asarray(rec["wall"])
    scale = math.sqrt(2.0 * G / A)
    d = {}
    hit = np.flatnonzero(t >= T_WALL * (1.0 - 1e-9))
    d["wall_to_0.5_s"] = float(wall[hit[0]]) if hit.size else None
    d["steps_to_0.5"] = int(hit[0] + 1) if hit.size else None
    for key in ("xmax", "bed"):
        z = np.asarray(rec[key]) / A
        for tp in T_PROBES:
            ok = t.size and t[-1] * scale >= tp
            d[f"Z_{key}_T{tp}"] = float(np.interp(tp, np.concatenate([[0.0], t * scale]),
                                                  np.concatenate([[r["front0"][0 if key == "xmax" else 1] / A], z]))
                                        ) if ok else None
    n = r["n_fluid"]
    d["fluid_particle_steps_per_s"] = n * r["steps"] / r["solve_s"] if r["solve_s"] > 0 else None
    n_tot = r.get("n_total", r.get("n_real", n) + r.get("n_ghost_mean", 0.0))
    d["n_total"] = n_tot
    d["total_particle_steps_per_s"] = n_tot * r["steps"] / r["solve_s"] if r["solve_s"] > 0 else None
    d["dt_mean"] = float(r["t"] / r["steps"]) if r["steps"] else None
    return d


def thin(rec: dict, n_max: int = 400) -> dict:
    """Every k-th entry of the per-step record (and the last), for the JSON file."""
    n = len(rec["t"])
    k = max(1, -(-n // n_max))
    idx = list(range(0, n, k)) + ([n - 1] if n and (n - 1) % k else [])
    return {"every_kth_step": k, **{key: [v[i] for i in idx] for key, v in rec.items()}}


def _f(v, fmt):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def table(results: dict, ref) -> str:
    t_ref, z_ref = ref
    codes = [c for c in ("pysph", "sphale") if c in results]
    rows = []
    w = 26

    def row(label, vals):
        rows.append(f"{label:<{w}}" + "".join(f"{v:>18}" for v in vals))

    row("", codes + (["sphale/PySPH"] if len(codes) == 2 else []))
    R = {c: results[c] for c in codes}
    D = {c: results[c]["derived"] for c in codes}

    def ratio(a, b):
        return _f(a / b, ".3g") if a is not None and b not in (None, 0) else "-"

    def line(label, vals, fmt, with_ratio=True):
        cells = [_f(v, fmt) for v in vals]
        if len(codes) == 2:
            cells.append(ratio(vals[1], vals[0]) if with_ratio else "")
        row(label, cells)

    row("scheme", [("WCSPH/" + R[c]["integrator"].replace("Integrator", "")) if c == "pysph" else
                   f"SPH-ALE/{R[c]['integrator']}" for c in codes])
    line("threads", [R[c]["threads"] for c in codes], "d", False)
    line("fluid particles", [R[c]["n_fluid"] for c in codes], "d")
    line("total (bnd / mean ghosts)", [D[c]["n_total"] for c in codes], ".0f")
    line("steps", [R[c]["steps"] for c in codes], "d")
    line("mean dt [s]", [D[c]["dt_mean"] for c in codes], ".3g")
    line("t reached [s]", [R[c]["t"] for c in codes], ".4g", False)
    row("set-up+compile [s]", [f"{R[c]['setup_s']:.1f} " + ("(compiled)" if R[c]["compiled_now"] else "(cached)")
                               if c == "pysph" else f"{R[c]['warmup_s']:.1f} (warm-up)" for c in codes])
    line("wall to t=0.5 [s]", [D[c]["wall_to_0.5_s"] for c in codes], ".1f")
    line("wall to tf [s]", [R[c]["solve_s"] for c in codes], ".1f")
    line("fluid p-steps/s", [D[c]["fluid_particle_steps_per_s"] for c in codes], ".3g")
    line("total p-steps/s", [D[c]["total_particle_steps_per_s"] for c in codes], ".3g")
    line("Z at t=0 (max x / a)", [R[c]["front0"][0] / A for c in codes], ".3f", False)
    for tp in T_PROBES:
        zr = float(np.interp(tp, t_ref, z_ref))
        for key, name in (("xmax", "max x"), ("bed", "bed")):
            cells = [_f(D[c][f"Z_{key}_T{tp}"], ".3f") for c in codes]
            if len(codes) == 2:
                cells.append(f"M&M {zr:.3f}")
            row(f"Z({name}) at T={tp}", cells)
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tf", type=float, default=0.57, help="end time [s] (default 0.57: T = 2.52)")
    ap.add_argument("--threads", type=int, default=2, help="OpenMP threads (PySPH), Numba threads (sphale)")
    ap.add_argument("--order", default="pysph,sphale", choices=["pysph,sphale", "sphale,pysph"])
    ap.add_argument("--integrator", default="rk3", choices=["rk3", "dts"],
                    help="sphale side: rk3 (N-RK3, the default) or dts (time.cfl = 1)")
    ap.add_argument("--set", nargs="+", metavar="KEY=VALUE", default=[],
                    help='sphale side: case keys as for `sphale run --set` (after --integrator), '
                         'e.g. time.cfl=2 dual_time.physical="bdf2"')
    ap.add_argument("--peer-python", default=str(ROOT / "build" / "peer-venv" / "bin" / "python"))
    ap.add_argument("--json", default=None,
                    help="result file (default benchmarks/results/<date>_peer_pysph.json)")
    ap.add_argument("--work", default=str(ROOT / "build" / "peer_pysph"), help="scratch folder")
    ap.add_argument("--max-steps", type=int, default=0, help="stop both after this many steps (0: none)")
    ap.add_argument("--skip-pysph", action="store_true")
    ap.add_argument("--skip-sphale", action="store_true")
    ap.add_argument("--no-openmp", action="store_true", help="PySPH without OpenMP (use with --threads 1)")
    ap.add_argument("--omp-wait-policy", default="passive", choices=["passive", "active", "default"],
                    help="OMP_WAIT_POLICY for PySPH (default passive: libgomp's spinning threads lose "
                         "badly on a shared 2-core machine; 'default' leaves it unset)")
    ap.add_argument("--pysph-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--result", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.pysph_worker:
        pysph_worker(args)
        return 0

    results: dict = {}
    for code in args.order.split(","):
        if code == "pysph" and not args.skip_pysph:
            results["pysph"] = run_pysph(args)
        elif code == "sphale" and not args.skip_sphale:
            results["sphale"] = run_sphale(args)
    for r in results.values():
        r["derived"] = derive(r)
        r["record"] = thin(r["record"])
    ref = reference()
    scale = math.sqrt(2.0 * G / A)
    out = {
        "benchmark": "peer_pysph", "date": datetime.date.today().isoformat(),
        "command": " ".join([Path(sys.executable).name] + sys.argv),
        "tf": args.tf, "T_end": args.tf * scale, "order": args.order, "threads": args.threads,
        "cpu_count": os.cpu_count(), "smoke": args.tf < 0.5 or bool(args.max_steps),
        "martin_moyce": {f"T{tp}": float(np.interp(tp, *ref)) for tp in T_PROBES},
        "results": results,
    }
    if "pysph" in results and "sphale" in results:
        a, b = results["pysph"], results["sphale"]
        out["ratio_sphale_over_pysph"] = {
            "wall_to_tf": b["solve_s"] / a["solve_s"],
            "wall_to_0.5": (b["derived"]["wall_to_0.5_s"] / a["derived"]["wall_to_0.5_s"]
                            if a["derived"]["wall_to_0.5_s"] and b["derived"]["wall_to_0.5_s"] else None),
        }
    print()
    print(f"dam break, PySPH dam_break_2d geometry, dx = {DX}, tf = {args.tf} s (T = {args.tf * scale:.3f})"
          + ("   [SMOKE RUN: not a timing]" if out["smoke"] else ""))
    print(table(results, ref))
    print("load average (1 min) start/end: "
          + ", ".join(f"{c} {r['load_average'][0]:.2f}/{r['load_average'][1]:.2f}" for c, r in results.items()))
    if not args.json and (args.skip_pysph or args.skip_sphale):
        print("one side only: no result file written (give --json FILE to keep it)")
        return 0
    path = Path(args.json) if args.json else HERE / "results" / f"{out['date']}_peer_pysph.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
