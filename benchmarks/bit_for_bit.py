"""Bit-for-bit check of a refactor: short runs of the validated configurations, with the code of
two source trees, compared file by file (checkpoint arrays, CSV rows, summary values).

    python benchmarks/bit_for_bit.py run --src SRC_DIR --out runs/bits/NAME [--only A B]
    python benchmarks/bit_for_bit.py compare runs/bits/A runs/bits/B

``--src`` is the ``src`` folder of a checkout (e.g. a git worktree of the commit before the
change): the runs import sphale from it. Wall times and other clock fields are ignored.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

B = 0.03
#: name -> (ranks, case, overrides): each a few dozen steps of a validated configuration
RUNS = {
    "jet": (1, "jet-plate", ["time.t_end=0.004"]),
    "jet_dts": (1, "jet-plate", ["time.integrator=\"dts\"", "time.t_end=0.006"]),
    "hapr_rh": (1, "jet-plate", [f"discretisation.dx={B / 15}", f"jet.refine_below={1.7 * B}",
                                 "scheme.corrections=[\"motion\"]", "time.t_end=0.006"]),
    "hapr_tall_per_level": (1, "jet-plate", [f"discretisation.dx={B / 15}", f"jet.inlet_height={12 * B}",
                                             f"jet.refine_below={1.7 * B}", "refinement.time_stepping=\"per_level\"",
                                             "scheme.corrections=[\"motion\"]", "time.t_end=0.008"]),
    "hapr_dts": (1, "jet-plate", [f"discretisation.dx={B / 15}", f"jet.refine_below={1.7 * B}",
                                  "time.integrator=\"dts\"", "scheme.corrections=[\"motion\"]", "time.t_end=0.008"]),
    "vane_moving": (1, "jet-vane", ["vane.angle=165.0", f"vane.speed={10.0 / 3}", "time.t_end=0.004"]),
    "pelton": (1, "pelton-2d", ["time.t_end=0.004", "jet.average_from=0.002"]),
    "dam_break": (1, "dam-break", ["time.t_end=0.05"]),
    "tg_box": (1, "taylor-green", ["taylor_green.n=24", "time.t_end=0.1",
                                   "refinement.zones=[{shape=\"box\", min=[0.3, 0.3], max=[0.7, 0.7]}]"]),
    "mpi_hapr": (2, "jet-plate", [f"discretisation.dx={B / 15}", f"jet.refine_below={1.7 * B}", "time.t_end=0.004"]),
    "mpi_jet": (2, "jet-plate", [f"discretisation.dx={B / 15}", "time.t_end=0.004"]),
}
CLOCK = {"wall_seconds", "wall_time", "started", "finished", "threading_layer", "seconds", "version", "git",
         "commit", "elapsed", "steps_per_second", "particle_steps_per_s", "date", "host", "python"}


def run(args):
    out = Path(args.out)
    env = dict(os.environ, PYTHONPATH=str(Path(args.src).resolve()), NUMBA_NUM_THREADS="1",
               NUMBA_CACHE_DIR=str(Path(args.src).resolve().parent / "build" / "numba-cache-bits"))
    for name in args.only or RUNS:
        ranks, case, over = RUNS[name]
        cmd = [sys.executable, "-m", "sphale", "run", case, "--quiet", "--out", str(out / name), "--set",
               "output.vtk=false", *over]
        if ranks > 1:
            cmd = [str(Path(sys.executable).parent / "mpiexec"), "-n", str(ranks)] + cmd
        p = subprocess.run(cmd, env=env, capture_output=True, text=True)
        print(f"{name}: exit {p.returncode}", flush=True)
        if p.returncode not in (0, 4):
            print(p.stderr[-2000:])


def _drop_clock(d):
    if isinstance(d, dict):
        return {k: _drop_clock(v) for k, v in d.items() if k not in CLOCK and "wall" not in k.lower()
                or k.startswith("wall_crossings")}
    if isinstance(d, list):
        return [_drop_clock(v) for v in d]
    return d


def compare(a, b):
    import h5py
    bad = 0
    for run_a in sorted(Path(a).iterdir()):
        run_b = Path(b) / run_a.name
        diffs, notes = [], []
        for fa in sorted(run_a.rglob("*")):
            if fa.is_dir() or fa.suffix in (".log", ".png", ".vtu", ".pvd", ".vtk") or fa.name == "ranks.json":
                continue
            fb = run_b / fa.relative_to(run_a)
            if not fb.exists():
                diffs.append(f"{fa.name} missing")
                continue
            if fa.suffix == ".h5":
                with h5py.File(fa) as ha, h5py.File(fb) as hb:
                    def walk(name, obj):
                        if isinstance(obj, h5py.Dataset) and name.rsplit("/", 1)[-1] not in CLOCK:
                            if name not in hb:
                                diffs.append(f"{fa.name}:{name} missing")
                                return
                            x, y = np.asarray(obj[()]), np.asarray(hb[name][()])
                            if not (x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")):
                                diffs.append(f"{fa.name}:{name} differs")
                        for key, val in obj.attrs.items():
                            if key in CLOCK:
                                continue
                            other = hb[name].attrs.get(key) if name in hb else None
                            if not np.array_equal(np.asarray(val), np.asarray(other)):
                                diffs.append(f"{fa.name}:{name}@{key} differs")
                    walk("/", ha)
                    ha.visititems(walk)
            elif fa.suffix == ".json":
                ja, jb = (_drop_clock(json.loads(f.read_text())) for f in (fa, fb))
                keys = sorted(k for k in ja if ja[k] != jb.get(k, object()))
                if keys:
                    diffs.append(f"{fa.name}: {keys}")
                added = sorted(set(jb) - set(ja))
                if added:  # new figures of B: not a difference of the numerics
                    notes.append(f"{fa.name} adds {added}")
            elif fa.suffix == ".csv":
                la, lb = fa.read_text().splitlines(), fb.read_text().splitlines()
                if la != lb:
                    diffs.append(f"{fa.name}: {sum(x != y for x, y in zip(la, lb)) + abs(len(la) - len(lb))} rows")
        bad += bool(diffs)
        print(f"{run_a.name}: {'identical' if not diffs else '; '.join(diffs[:8])}"
              + (f" ({'; '.join(notes)})" if notes else ""))
    return bad


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--src", required=True)
    r.add_argument("--out", required=True)
    r.add_argument("--only", nargs="*")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    ns = ap.parse_args()
    if ns.cmd == "run":
        run(ns)
    else:
        sys.exit(1 if compare(ns.a, ns.b) else 0)
