"""The same case with an earlier commit and with the working tree, alternately, in one invocation.

::

    python benchmarks/versus.py --base REF CASE [--set KEY=VALUE ...] [--rounds K] [--threads N]
                                [--json FILE] [--work DIR]

``REF`` (a commit, tag or branch) is exported once into ``build/versus/<sha>/tree`` and installed
with its own pinned dependencies into a virtual environment of its own,
``build/versus/<sha>/venv`` (cached: the next invocation with the same commit reuses both). The
working tree runs with this interpreter and ``src/`` first on the path. Each side first runs
once untimed (Numba compiles into a cache of its own side), then the timed runs alternate
A B A B ... (``--rounds`` each), so that a slow spell of a shared machine falls on both sides.

Printed: each side's median wall time (the process's, and summary.json's ``wall_seconds``, which
leaves out start-up and compilation) with its minimum and maximum, the ratio work / base of the
medians, and every number of the two summary.json files side by side (e_cp, cp0, force ratios,
fronts, mass balance: whatever the case reports), with the CPU model. ``--json`` keeps it all.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: summary.json entries that are about the run, not the flow
NOT_FIGURES = {"steps_per_second", "particle_steps_per_s", "wall_seconds", "threads", "cpu_model", "t"}


def _git(*args) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True).stdout.strip()


def prepare_base(ref: str, work: Path) -> tuple[Path, str]:
    """The python of REF's own virtual environment (created and installed on first use), and
    the full commit id."""
    sha = _git("rev-parse", "--verify", f"{ref}^{{commit}}")
    home = work / sha[:12]
    py = home / "venv" / "bin" / "python"
    stamp = home / "venv" / ".installed"
    if stamp.is_file():
        return py, sha
    tree = home / "tree"
    if not tree.is_dir():
        tree.mkdir(parents=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    if not py.is_file():
        subprocess.run([sys.executable, "-m", "venv", str(home / "venv")], check=True)
    print(f"installing {sha[:12]} into {home / 'venv'} (once)", file=sys.stderr, flush=True)
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(tree)], check=True)
    stamp.write_text(sha + "\n")
    return py, sha


def run_once(python: Path, side: str, case: str, sets: list[str], out: Path, threads: int | None,
             src: Path | None) -> tuple[float, dict]:
    """One run of the case: (process wall seconds, its summary.json)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(out.parent / f"numba-cache-{side}"))
    env.pop("PYTHONPATH", None)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    cmd = [str(python), "-m", "sphale", "run", case, "--quiet", "--out", str(out),
           "--set", "output.vtk=false", *sets]
    if threads:
        cmd += ["--threads", str(threads)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 4):  # 4: stopped at time.max_steps
        raise SystemExit(f"{side} run failed (exit {p.returncode}):\n{p.stderr[-3000:]}")
    return wall, json.loads((out / "summary.json").read_text())


def figures(summary: dict) -> dict:
    """The numbers of a summary that describe the flow (lists of numbers kept as lists)."""
    out = {}
    for k, v in summary.items():
        if k in NOT_FIGURES:
            continue
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)) or (isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v)):
            out[k] = v
    return out


def _stats(xs):
    return {"median": statistics.median(xs), "min": min(xs), "max": max(xs), "all": xs}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("--base", required=True, help="the commit to compare with (e.g. 779a2c9)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="overrides, both sides")
    ap.add_argument("--rounds", type=int, default=3, help="timed runs per side (default 3)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--work", type=Path, default=ROOT / "build" / "versus")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    base_py, sha = prepare_base(args.base, args.work)
    sides = {"base": (base_py, None), "work": (Path(sys.executable), ROOT / "src")}
    runs = args.work / "runs" / args.case
    walls = {s: [] for s in sides}
    inner = {s: [] for s in sides}
    last = {}
    for side, (py, src) in sides.items():  # compile and load each side's cache: untimed
        run_once(py, side, args.case, args.set, runs / f"{side}_warm", args.threads, src)
    for k in range(args.rounds):
        for side, (py, src) in sides.items():
            w, summ = run_once(py, side, args.case, args.set, runs / f"{side}_{k}", args.threads, src)
            walls[side].append(w)
            inner[side].append(float(summ.get("wall_seconds", float("nan"))))
            last[side] = summ
            print(f"round {k + 1}/{args.rounds} {side}: {w:.2f} s", file=sys.stderr, flush=True)
    sys.path.insert(0, str(ROOT / "src"))
    from sphale.machine import cpu_model

    res = {"case": args.case, "set": args.set, "base": sha, "work": _git("rev-parse", "HEAD"),
           "work_dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
           "cpu_model": cpu_model(), "threads": args.threads, "rounds": args.rounds,
           "date": time.strftime("%Y-%m-%d"),
           "wall": {s: _stats(v) for s, v in walls.items()},
           "wall_seconds": {s: _stats(v) for s, v in inner.items()},
           "figures": {s: figures(last[s]) for s in sides}}
    res["ratio"] = res["wall"]["work"]["median"] / res["wall"]["base"]["median"]
    res["ratio_wall_seconds"] = res["wall_seconds"]["work"]["median"] / res["wall_seconds"]["base"]["median"]
    print(f"{args.case} {' '.join(args.set)} on {res['cpu_model']}, {args.rounds} rounds A B A B")
    for s in sides:
        w, i = res["wall"][s], res["wall_seconds"][s]
        print(f"  {s:4s} {sha[:10] if s == 'base' else 'work tree'}: process {w['median']:.2f} s "
              f"[{w['min']:.2f}, {w['max']:.2f}], steps {i['median']:.2f} s [{i['min']:.2f}, {i['max']:.2f}]")
    print(f"  work / base (medians): process {res['ratio']:.3f}, steps {res['ratio_wall_seconds']:.3f}")
    fb, fw = res["figures"]["base"], res["figures"]["work"]
    for key in sorted(set(fb) | set(fw)):
        a, b = fb.get(key, "-"), fw.get(key, "-")
        print(f"  {key:32s} {a!s:>24.24s} {b!s:>24.24s}")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
