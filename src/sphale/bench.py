r"""The benchmark suite (``sphale bench``): residual and RK3 step costs, jet time to solution.

Separate from the tests: it times, it does not check. Each measurement runs in its own
subprocess (``python -m sphale.bench --worker SPEC``) so that its peak memory is its own:

* ``taylor-green`` 2D at N = 1e4, 1e5, 1e6 and 3D (``taylor-green-3d``) at N = 1e5, on 1 and
  2 threads (``numba.set_num_threads`` inside the worker, thread counts interleaved round by
  round so that a change of machine load hits both): one residual evaluation
  (``Solver.rates``: ghosts, gradients, fluxes) and one full RK3 step, median of the rounds;
* ``dam-break/rk3``: the dam break at dx = 0.03 (2,211 particles, the size users start with),
  N-RK3 steps in rounds on each thread count, interleaved: how a small step scales;
* ``jet-plate`` (N-RK3) to ``t_end = 30 B/U`` at ``dx = B/30`` (``--jet-n``), 2 threads, then the
  same jet refined (HAPR, level 1 below 1.7 B: ``jet-plate-hapr``), then the 3D round jet
  (``jet-plate-3d-round``, dx = D/8 to 10 D/U; ``--quick`` D/6 to 3 D/U, ``--smoke`` D/4, 5 steps):
  time to solution and 3D particle-steps per second.

Records (JSON list, one per case, size and thread count)::

    {case, dim, integrator, n_particles, threads, steps, wall_seconds, particle_steps_per_s,
     pair_interactions_per_s, peak_rss_mb, ...}

``steps`` is the number of timed evaluations; ``pair_interactions_per_s`` counts the ordered
pairs (i, j) inside the kernel support summed per evaluation (``count_interactions``: a
residual sums each such pair term once, an RK3 step three times). Extra keys: the median
``cpu_seconds`` (process CPU time, all threads), ``ns_per_interaction`` (wall, times the
thread count: the cost on one core), ``bytes_per_particle`` (peak RSS growth over the
worker's warm start, divided by N), the load average, the threading layer, the CPU model
(``cpu_model``) and the CPU LLVM tunes for (``llvm_cpu``).

``--quick`` (about a minute): 2D at N = 1e4 and 1e5, 3D at N = 1.5e4, the jet at dx = B/8
to 3 B/U. ``--smoke`` (seconds, for the tests): 2D at N = 2500, 3D at N = 1000, 1 round,
the jet at dx = B/6 for 5 steps. The plot (cost per particle-step against N, log-log) goes
next to the JSON file, or into ``--out``.

The threading layer is OpenMP with ``OMP_WAIT_POLICY=PASSIVE``, workqueue where libgomp
is missing (``sphale._numba``: OpenMP's default spinning wait collapsed on a loaded 2-core
machine, workqueue's per-loop wake-up costs a third of a small step); a worker inherits
``NUMBA_THREADING_LAYER`` and ``OMP_WAIT_POLICY`` when set.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from .machine import cpu_model

#: full suite: (template case, dim, particles per side)
FULL_TG = [("taylor-green", 2, 100), ("taylor-green", 2, 316), ("taylor-green", 2, 1000),
           ("taylor-green-3d", 3, 46)]
QUICK_TG = [("taylor-green", 2, 100), ("taylor-green", 2, 316), ("taylor-green-3d", 3, 25)]
SMOKE_TG = [("taylor-green", 2, 50), ("taylor-green-3d", 3, 10)]

KEYS = ("case", "dim", "integrator", "n_particles", "threads", "steps", "wall_seconds",
        "particle_steps_per_s", "pair_interactions_per_s", "peak_rss_mb")


def add_arguments(q) -> None:
    """The options of ``sphale bench`` (the CLI adds the subcommand and calls :func:`main`)."""
    q.add_argument("--quick", action="store_true", help="smaller sizes and a short jet (about a minute)")
    q.add_argument("--smoke", action="store_true", help="tiny sizes, one round (seconds; for the tests)")
    q.add_argument("--json", metavar="FILE", help="write the records as a JSON list to FILE")
    q.add_argument("--out", metavar="DIR", help="folder for the plot (default: next to --json, else .)")
    q.add_argument("--threads", default="1,2", metavar="LIST", help="thread counts, comma separated "
                   "(default 1,2)")
    q.add_argument("--rounds", type=int, metavar="K", help="timed rounds per size (median; default 5, "
                   "3 from N = 1e6 or in 3D, 1 with --smoke)")
    q.add_argument("--jet-n", type=float, metavar="B_OVER_DX", help="jet resolution B/dx (default 30; "
                   "--quick 8)")
    q.add_argument("--jet-t-end", type=float, metavar="T_U_OVER_B", help="jet end time in B/U "
                   "(default 30; --quick 3)")
    q.add_argument("--no-jet", action="store_true", help="skip the jet time to solution")
    q.add_argument("--no-plot", action="store_true", help="no PNG")
    q.add_argument("--mpi", choices=("weak", "strong"), help="distributed scaling instead of the suite: the RK3 "
                   "step of Taylor-Green 2D under mpiexec for each of --ranks (one thread per rank), particles per "
                   "rank fixed (weak, --per-rank) or in all (strong, --total); needs the extra 'mpi'")
    q.add_argument("--ranks", default="1,2", metavar="LIST", help="rank counts of --mpi (default 1,2)")
    q.add_argument("--per-rank", type=int, default=50000, metavar="N", help="--mpi weak: particles per rank")
    q.add_argument("--total", type=int, default=100000, metavar="N", help="--mpi strong: particles in all")
    q.add_argument("--steps", type=int, default=20, metavar="S", help="--mpi: timed steps per point")


# ---------------------------------------------------------------------------
# Workers (one subprocess per size)
# ---------------------------------------------------------------------------
def _rss_mb() -> float:
    from .machine import peak_rss_mb

    return peak_rss_mb()


def _load() -> float:
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return float("nan")


def _serial_below(threads: int) -> int:
    """The loop length below which a per-particle pass ran on one thread (sphale._numba)."""
    from ._numba import serial_below

    return serial_below(threads)


def _layer() -> str:
    import numba

    try:
        return str(numba.threading_layer())
    except ValueError:
        return str(numba.config.THREADING_LAYER)


def _llvm_cpu() -> str:
    """The CPU LLVM compiles for (its tuning: e.g. 256-bit vectors on Intel's AVX-512 parts)."""
    import llvmlite.binding as ll

    return str(ll.get_host_cpu_name())


def _solver_for(case, n_side, extra=None):
    import sphale.api as sph
    from sphale.cases import get_case_module
    from sphale.solver import Solver

    cfg = sph.load_case(case, {"taylor_green.n": int(n_side), "time.t_end": 1e3, **(extra or {})})
    solver = Solver(cfg, get_case_module(cfg.case.template))
    state = solver.initial_state()
    return solver, state


def _warm(case):
    """Load the compiled loops (cache) and touch every code path on a tiny case."""
    solver, state = _solver_for(case, 6 if case.endswith("3d") else 12)
    for _ in range(2):
        solver.step(state, solver.stable_dt(state))


def _probe_loop():
    from sphale._numba import pnjit, prange

    @pnjit(cache=False)
    def probe(n_chunks, n, out):
        for c in prange(n_chunks):
            acc = 0.0
            x = 1.0 + c
            for _ in range(n):
                x = x * 1.0000001 + 1e-9
                acc += x
            out[c] = acc

    return probe


def machine_speedup(threads, rounds=5) -> dict:
    """Speed-up of an embarrassingly parallel compute loop on this machine, now (``t -> t_1/t_t``).

    The yardstick of the measured thread speed-ups: on a shared machine where another process
    holds a core it is about 1, whatever the code.
    """
    import numba
    import numpy as np

    probe = _probe_loop()
    out = np.zeros(64)
    probe(64, 10, out)
    times = {t: [] for t in threads}
    for _ in range(rounds):
        for t in threads:
            numba.set_num_threads(t)
            w0 = time.perf_counter()
            probe(64, 200_000, out)
            times[t].append(time.perf_counter() - w0)
    base = _median(times[threads[0]])
    return {t: base / _median(v) for t, v in times.items()}


def _median(xs):
    xs = sorted(xs)
    k = len(xs)
    return 0.5 * (xs[(k - 1) // 2] + xs[k // 2])


def _worker_tg(spec: dict) -> list[dict]:
    import numba

    from sphale.kernels import KAPPA
    from sphale.neighbours.cell_list import count_interactions

    case, dim, n_side = spec["case"], spec["dim"], spec["n_side"]
    threads = [t for t in spec["threads"] if t <= numba.config.NUMBA_NUM_THREADS]
    _warm(case)
    rss0 = _rss_mb()
    load0 = _load()
    solver, state = _solver_for(case, n_side)
    pa = state.particles
    n = pa.n_real
    dt = solver.stable_dt(state)
    solver.step(state, dt)  # first touch of every array
    solver.update_primitives(pa)
    solver.select_pairs(pa)
    n_int = count_interactions(solver.pairs, pa.x, pa.h, KAPPA)
    times = {(kind, t): ([], []) for kind in ("residual", "rk3") for t in threads}
    for _ in range(spec["rounds"]):
        for t in threads:
            numba.set_num_threads(t)
            solver.rates(pa, 0)  # warm the threads
            w0, c0 = time.perf_counter(), time.process_time()
            solver.rates(pa, 0)
            times[("residual", t)][0].append(time.perf_counter() - w0)
            times[("residual", t)][1].append(time.process_time() - c0)
            w0, c0 = time.perf_counter(), time.process_time()
            solver.step(state, dt)
            times[("rk3", t)][0].append(time.perf_counter() - w0)
            times[("rk3", t)][1].append(time.process_time() - c0)
    rss = _rss_mb()
    load1 = _load()
    probe = machine_speedup(threads)
    stages = solver.tableau.stages
    out = []
    for (kind, t), (walls, cpus) in times.items():
        wall = _median(walls)
        evals = 1 if kind == "residual" else stages
        out.append({
            "case": f"{case}/{kind}", "dim": dim, "integrator": "residual" if kind == "residual" else "rk3",
            "n_particles": n, "threads": t, "steps": len(walls), "wall_seconds": wall,
            "particle_steps_per_s": n / wall, "pair_interactions_per_s": evals * n_int / wall,
            "peak_rss_mb": rss, "cpu_seconds": _median(cpus), "interactions_per_particle": n_int / n,
            "ns_per_interaction": 1e9 * wall * t / (evals * n_int), "bytes_per_particle": (rss - rss0) * 2**20 / n,
            "wall_seconds_all": walls, "load_average": [load0, load1], "threading_layer": _layer(),
            "riemann": solver.cfg.scheme.riemann, "corrections": list(solver.cfg.scheme.corrections),
            "n_blocks": solver.blocks.n_blocks, "machine_speedup": probe[t],
            "cpu_model": cpu_model(), "llvm_cpu": _llvm_cpu(), "serial_below": _serial_below(t),
        })
    return out


def _worker_small(spec: dict) -> list[dict]:
    """A small case as users start with: the dam break at dx = 0.03 (2,211 particles and
    ~500 mirror ghosts), N-RK3 steps in rounds of ``steps`` on each thread count, interleaved.

    At this size the per-step costs that do not scale (the launch of each parallel region,
    the per-particle passes that run on one thread, Python between the loops) weigh as much as
    the pair loops: this is the record of how a small step scales.
    """
    import numba

    import sphale.api as sph
    from sphale.cases import get_case_module
    from sphale.solver import Solver

    threads = [t for t in spec["threads"] if t <= numba.config.NUMBA_NUM_THREADS]
    load0 = _load()
    cfg = sph.load_case("dam-break", {"discretisation.dx": 0.03, "time.t_end": 1e3, "output.vtk": False})
    solver = Solver(cfg, get_case_module(cfg.case.template))
    state = solver.initial_state()
    solver.rebuild(state)
    solver.update_primitives(state.particles)
    dt = solver.stable_dt(state)
    for t in threads:  # compiled loops from the cache, the threads started
        numba.set_num_threads(t)
        for _ in range(5):
            solver.step(state, dt)
    times = {t: ([], []) for t in threads}
    for _ in range(spec["rounds"]):
        for t in threads:
            numba.set_num_threads(t)
            w0, c0 = time.perf_counter(), time.process_time()
            for _ in range(spec["steps"]):
                solver.step(state, dt)
            times[t][0].append((time.perf_counter() - w0) / spec["steps"])
            times[t][1].append((time.process_time() - c0) / spec["steps"])
    probe = machine_speedup(threads)
    n = state.particles.n_real
    return [{
        "case": "dam-break/rk3", "dim": 2, "integrator": "rk3", "n_particles": n, "threads": t,
        "steps": spec["rounds"] * spec["steps"], "wall_seconds": _median(walls),
        "particle_steps_per_s": n / _median(walls), "pair_interactions_per_s": float("nan"),
        "peak_rss_mb": _rss_mb(), "cpu_seconds": _median(cpus), "wall_seconds_all": walls,
        "n_ghosts_last": state.particles.n_ghost, "load_average": [load0, _load()], "threading_layer": _layer(),
        "n_blocks": solver.blocks.n_blocks, "machine_speedup": probe[t], "cpu_model": cpu_model(),
        "llvm_cpu": _llvm_cpu(), "serial_below": _serial_below(t),
    } for t, (walls, cpus) in times.items()]


def _worker_jet(spec: dict) -> list[dict]:
    import numba

    import sphale.api as sph

    threads = min(spec["threads"], numba.config.NUMBA_NUM_THREADS)
    b = 0.03
    over = {"jet.width": b, "discretisation.dx": b / spec["b_over_dx"], "output.vtk": False}
    if spec.get("max_steps"):
        over["time.max_steps"] = spec["max_steps"]
    if spec.get("refine_below"):  # HAPR: level 1 below refine_below x B (the thesis' RH at 1.7)
        over["jet.refine_below"] = spec["refine_below"] * b
    if spec.get("shape"):  # the 3D jets: 'round' (or 'plane', periodic along z)
        over.update({"case.dim": 3, "jet.shape": spec["shape"]})
    cfg = sph.load_case("jet-plate", over)
    u = float(cfg.jet.speed)
    cfg = cfg.with_updates({"time.t_end": spec["t_end_b_over_u"] * b / u})
    warm = cfg.with_updates({"time.max_steps": 2})
    sph.run(warm, threads=threads)  # compiled loops from the cache, first touches
    rss0 = _rss_mb()
    load0 = _load()
    res = sph.run(cfg, threads=threads)
    s = res.summary
    rss = _rss_mb()
    steps = int(s["steps"])
    wall = float(s["wall_seconds"])
    case = "jet-plate-hapr" if spec.get("refine_below") else "jet-plate"
    if spec.get("shape"):
        case = f"jet-plate-3d-{spec['shape']}"
    rec = {
        "case": f"{case}/time-to-solution",
        "dim": int(cfg.case.dim), "integrator": cfg.time.integrator,
        "n_particles": int(s["n_particles"]), "threads": threads, "steps": steps, "wall_seconds": wall,
        "particle_steps_per_s": float(s["particle_steps_per_s"]), "pair_interactions_per_s": float("nan"),
        "peak_rss_mb": rss, "bytes_per_particle": (rss - rss0) * 2**20 / max(int(s["n_particles"]), 1),
        "b_over_dx": spec["b_over_dx"], "t_end": float(cfg.time.t_end), "t_reached": float(s["t"]),
        "status": s.get("status"), "load_average": [load0, _load()], "threading_layer": _layer(),
        "e_cp": s.get("e_cp"), "mass_balance": s.get("mass_balance"),
    }
    if spec.get("shape"):
        rec.update({"cp0": s.get("cp0"), "plate_force_n": s.get("plate_force_n")})
    for k in ("n_particles_by_level", "n_guards", "n_hybrids", "n_dormant"):
        if k in s:
            rec[k] = s[k]
    return [rec]


def _run_worker(spec: dict) -> list[dict]:
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    proc = subprocess.run([sys.executable, "-m", "sphale.bench", "--worker", json.dumps(spec)],
                          capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark worker {spec} failed:\n{proc.stderr[-4000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------
def _table(records) -> str:
    head = (f"{'case':<34} {'dim':>3} {'N':>9} {'thr':>3} {'wall s':>9} {'p-steps/s':>10} "
            f"{'pairs/s':>9} {'ns/pair':>8} {'B/part':>7} {'RSS MB':>7} {'load':>5}")
    lines = [head, "-" * len(head)]
    for r in records:
        ns = r.get("ns_per_interaction", float("nan"))
        lines.append(f"{r['case']:<34} {r['dim']:>3} {r['n_particles']:>9} {r['threads']:>3} "
                     f"{r['wall_seconds']:>9.4g} {r['particle_steps_per_s']:>10.3g} "
                     f"{r['pair_interactions_per_s']:>9.3g} {ns:>8.1f} {r.get('bytes_per_particle', 0):>7.0f} "
                     f"{r['peak_rss_mb']:>7.0f} {max(r.get('load_average', [float('nan')])):>5.2f}")
    return "\n".join(lines)


def _speedups(records) -> list[str]:
    out = []
    by = {(r["case"], r["n_particles"], r["threads"]): r for r in records}
    for (case, n, t), r in sorted(by.items()):
        if t == 1 and (case, n, 2) in by:
            s = r["wall_seconds"] / by[(case, n, 2)]["wall_seconds"]
            probe = by[(case, n, 2)].get("machine_speedup", float("nan"))
            out.append(f"  {case:<34} N = {n:>8}: 1 -> 2 threads speed-up {s:.2f} "
                       f"(machine probe, same worker: {probe:.2f})")
    if not out and records:
        threads = sorted({r["threads"] for r in records})
        out.append(f"  1 -> 2 threads speed-up not measured: threads {threads} only "
                   f"(--threads, and NUMBA_NUM_THREADS caps them)")
    return out


def plot(records, path: Path) -> Path | None:
    """Cost per particle-step against N (log-log), one line per evaluation kind and thread count."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib.pyplot as plt

    series = {}
    for r in records:
        if "/time-to-solution" in r["case"]:
            continue
        series.setdefault((r["case"], r["dim"], r["threads"]), []).append(
            (r["n_particles"], r["wall_seconds"] / r["n_particles"]))
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for (case, dim, t), pts in sorted(series.items()):
        pts.sort()
        ns, cs = zip(*pts)
        kind = case.split("/")[-1]
        ax.loglog(ns, [c * 1e6 for c in cs], "o-" if dim == 2 else "s--",
                  label=f"{kind}, {dim}D, {t} thread{'s' if t > 1 else ''}")
    ax.set_xlabel("particles N")
    ax.set_ylabel("wall time per particle and evaluation [us]")
    ax.set_title("sphale: cost against N (flat = O(N))")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(args) -> int:
    """Run the suite; print the table, write ``--json`` and the plot. Returns the exit code."""
    if getattr(args, "mpi", None):
        return mpi_main(args)
    threads = sorted({int(t) for t in str(args.threads).split(",") if t.strip()})
    if args.smoke:
        sizes, rounds, jet, small = SMOKE_TG, 1, (6.0, 3.0, 5), (1, 3)
        jet3d = (4.0, 3.0, 5)
    elif args.quick:
        sizes, rounds, jet, small = QUICK_TG, 3, (8.0, 3.0, None), (5, 40)
        jet3d = (6.0, 3.0, None)
    else:
        sizes, rounds, jet, small = FULL_TG, 5, (30.0, 30.0, None), (9, 100)
        jet3d = (8.0, 10.0, None)
    b_over_dx = args.jet_n or jet[0]
    t_end = args.jet_t_end or jet[1]
    records = []
    t0 = time.monotonic()
    print(f"sphale bench: {cpu_model()}, load average {_load():.2f}, {os.cpu_count()} CPUs, threads {threads}",
          file=sys.stderr)
    for case, dim, n_side in sizes:
        k = args.rounds or (rounds if n_side ** dim < 5e5 and dim == 2 else min(rounds, 3))
        spec = {"kind": "tg", "case": case, "dim": dim, "n_side": n_side, "threads": threads, "rounds": k}
        print(f"  {case} N = {n_side ** dim:.3g} ...", file=sys.stderr, flush=True)
        records += _run_worker(spec)
    if small:
        print(f"  dam-break dx = 0.03 ({small[0]} x {small[1]} steps) ...", file=sys.stderr, flush=True)
        records += _run_worker({"kind": "small", "threads": threads, "rounds": small[0], "steps": small[1]})
    if not args.no_jet:
        print(f"  jet-plate dx = B/{b_over_dx:g} to {t_end:g} B/U ...", file=sys.stderr, flush=True)
        records += _run_worker({"kind": "jet", "b_over_dx": b_over_dx, "t_end_b_over_u": t_end,
                                "threads": max(threads), "max_steps": jet[2]})
        print(f"  jet-plate HAPR dx = B/{b_over_dx:g} -> B/{2 * b_over_dx:g} below 1.7 B ...", file=sys.stderr,
              flush=True)
        records += _run_worker({"kind": "jet", "b_over_dx": b_over_dx, "t_end_b_over_u": t_end,
                                "threads": max(threads), "max_steps": jet[2], "refine_below": 1.7})
        print(f"  jet-plate 3D round jet dx = D/{jet3d[0]:g} to {jet3d[1]:g} D/U ...", file=sys.stderr, flush=True)
        records += _run_worker({"kind": "jet", "b_over_dx": jet3d[0], "t_end_b_over_u": jet3d[1],
                                "threads": max(threads), "max_steps": jet3d[2], "shape": "round"})
    print(_table(records))
    for line in _speedups(records):
        print(line)
    print(f"total {time.monotonic() - t0:.0f} s")
    out_dir = Path(args.out) if args.out else (Path(args.json).parent if args.json else Path("."))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(records, indent=1, default=float) + "\n")
        print(f"records: {args.json}")
    if not args.no_plot:
        out_dir.mkdir(parents=True, exist_ok=True)
        png = plot(records, out_dir / "bench_cost_vs_n.png")
        if png is not None:
            print(f"plot: {png}")
    if not args.smoke:  # the RK3 rates, for the wall-time estimates of sphale run (sphale.estimate)
        from .estimate import write_calibration

        cal = write_calibration(records)
        if cal is not None:
            print(f"rates for the estimates of sphale run: {cal}")
    return 0


def mpi_main(args) -> int:
    """``sphale bench --mpi weak|strong``: one ``sphale.bench_mpi`` point per rank count (a
    subprocess under mpiexec), a table with the efficiency against the first count."""
    import shutil

    mpiexec = shutil.which("mpiexec", path=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))
    ranks = sorted({int(r) for r in str(args.ranks).split(",") if r.strip()})
    if mpiexec is None and max(ranks) > 1:
        print("error: --mpi needs mpiexec and mpi4py: pip install -e '.[mpi]'", file=sys.stderr)
        return 2
    size = ["--per-rank", str(args.per_rank)] if args.mpi == "weak" else ["--total", str(args.total)]
    print(f"sphale bench --mpi {args.mpi}: {cpu_model()}, load average {_load():.2f}, ranks {ranks}, "
          f"{size[0][2:]} {size[1]}, {args.steps} steps", file=sys.stderr)
    records = []
    for r in ranks:
        cmd = [sys.executable, "-m", "sphale.bench_mpi", *size, "--steps", str(args.steps), "--threads", "1"]
        if r > 1:
            cmd = [mpiexec, "-n", str(r)] + cmd
        out = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, NUMBA_NUM_THREADS="1"))
        if out.returncode != 0:
            print(out.stderr[-2000:], file=sys.stderr)
            return 1
        records.append(json.loads(out.stdout.strip().splitlines()[-1]))
    base = records[0]
    print("| ranks | particles | s/step | particle-steps/s | per rank | efficiency | halo/owned | "
          "halo MB/evaluation | state + gradient messages s/step |")
    print("|---|---|---|---|---|---|---|---|---|")
    for rec in records:
        ph = rec["message_seconds_per_step"]
        if args.mpi == "weak":
            eff = rec["particle_steps_per_s_per_rank"] / base["particle_steps_per_s_per_rank"]
        else:
            eff = rec["particle_steps_per_s"] / (base["particle_steps_per_s"] * rec["ranks"] / base["ranks"])
        rec["efficiency"] = eff
        print(f"| {rec['ranks']} | {rec['particles']} | {rec['seconds_per_step']:.4g} | "
              f"{rec['particle_steps_per_s']:.3g} | {rec['particle_steps_per_s_per_rank']:.3g} | {eff:.3f} | "
              f"{rec['halo_over_owned']:.3f} | {rec['halo_bytes_per_evaluation'] / 1e6:.3g} | "
              f"{ph.get('state', 0.0) + ph.get('gradients', 0.0):.3g} |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(records, indent=1, default=float) + "\n")
        print(f"records: {args.json}")
    return 0


def _worker_main(spec_json: str) -> None:
    spec = json.loads(spec_json)
    fn = {"tg": _worker_tg, "small": _worker_small, "jet": _worker_jet}[spec["kind"]]
    print(json.dumps(fn(spec), default=float))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        _worker_main(sys.argv[2])
    else:
        import argparse

        parser = argparse.ArgumentParser(prog="python -m sphale.bench")
        add_arguments(parser)
        sys.exit(main(parser.parse_args()))
