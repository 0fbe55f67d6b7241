"""Validation of the 3D jets on a plate (issue 14): the plane jet, periodic along z, against the
2D run at the same dx; the round jet's normal force and stagnation pressure.

    python validation/jet_3d.py                 # the 2D and 3D plane jets at B/8, the round jet at D/8, D/10, D/12
    python validation/jet_3d.py --only round_d8
    python validation/jet_3d.py --only round_d16 round_d20 --threads 2   # the finer round jets
    python validation/jet_3d.py --report        # the table from the runs already there
    python validation/jet_3d.py --plot          # the round jets' Cp(r), docs/figures/jet3d_round_cp.png

Each run goes to runs/validation/jet3d_<name>/ (a complete run is not repeated: delete its folder
to redo it); the table (metrics, particles, steps, wall time) is printed and written to
validation/results/jet_3d.json. Figures quoted in docs/validation.md ("3D jets").
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs" / "validation"
RESULTS = ROOT / "validation" / "results" / "jet_3d.json"
FIGURE = ROOT / "docs" / "figures" / "jet3d_round_cp.png"
B, U = 0.03, 10.0

#: the plane jets start from the free-streamline solution: steady from the start, averaged over
#: [6, 20] B/U; the round jet starts soft (ramped over 3 B/U), averaged over [8, 20] B/U
PLANE = {"jet.start": "theory", "time.t_end": 20 * B / U, "jet.average_from": 6 * B / U, "output.vtk": False}
ROUND = {"case.dim": 3, "jet.shape": "round", "time.t_end": 20 * B / U, "jet.average_from": 8 * B / U,
         "output.vtk": False}

RUNSET = {
    "plane2d_b8": ("2D plane jet, dx = B/8", {**PLANE, "discretisation.dx": B / 8}),
    "plane3d_b8": ("3D plane jet, dx = B/8, span 6 dx", {**PLANE, "case.dim": 3, "discretisation.dx": B / 8}),
    "round_d8": ("3D round jet, dx = D/8, inlet at 3 D, plate 6 D x 6 D",
                 {**ROUND, "discretisation.dx": B / 8, "jet.inlet_height": 3 * B, "jet.plate_half_length": 3 * B}),
    # finer, on a smaller domain (inlet at 1.5 D, plate 4 D x 4 D) and a later window, for the cost
    **{f"round_d{k}": (f"3D round jet, dx = D/{k}, inlet at 1.5 D, plate 4 D x 4 D, window [10, 18] D/U",
                       {**ROUND, "discretisation.dx": B / k, "jet.inlet_height": 1.5 * B,
                        "jet.plate_half_length": 2 * B, "time.t_end": 18 * B / U, "jet.average_from": 10 * B / U})
       for k in (10, 12, 16, 20)},
}

KEYS = ("e_cp", "cp0", "cp_fluct", "probe_force_ratio", "plate_force_n", "normal_force_N", "normal_force_theory_N",
        "mass_balance", "disorder", "wall_crossings", "n_particles", "steps", "wall_seconds", "status")


def run(name, threads=1):
    import sphale.api as sph

    out = RUNS / f"jet3d_{name}"
    if (out / "summary.json").is_file() and json.loads((out / "summary.json").read_text())["status"] != "max_steps":
        return
    desc, over = RUNSET[name]
    print(f"{name}: {desc}", file=sys.stderr, flush=True)
    t = time.time()
    sph.run(sph.load_case("jet-plate", over), out_dir=out, threads=threads)
    print(f"{name}: {time.time() - t:.0f} s", file=sys.stderr, flush=True)


def report():
    """The table of the runs present; a run whose folder is absent keeps its row from the last table."""
    old = json.loads(RESULTS.read_text()) if RESULTS.is_file() else {}
    rows = {}
    for name, (desc, over) in RUNSET.items():
        f = RUNS / f"jet3d_{name}" / "summary.json"
        if not f.is_file():
            if name in old:
                rows[name] = old[name]
            continue
        s = json.loads(f.read_text())
        rows[name] = {"description": desc, "overrides": over, **{k: s.get(k) for k in KEYS}}
    if "plane2d_b8" in rows and "plane3d_b8" in rows:
        rows["plane3d_b8"]["e_cp_over_2d"] = rows["plane3d_b8"]["e_cp"] / rows["plane2d_b8"]["e_cp"]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(rows, indent=1) + "\n")
    print(json.dumps(rows, indent=1))


def plot():
    """The round jets' ring-averaged time-mean Cp(r), every resolution present, on one figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 4))
    for name in RUNSET:
        f = RUNS / f"jet3d_{name}" / "plate_cp.csv"
        if not name.startswith("round") or not f.is_file():
            continue
        d = np.genfromtxt(f, delimiter=",", names=True)
        cp0 = json.loads((f.parent / "summary.json").read_text())["cp0"]
        ax.plot(d["r_over_D"], d["cp_mean"], marker=".", lw=1.2, label=f"D/{name.split('_d')[1]}: cp0 {cp0:.3f}")
    ax.axhline(1.0, color="k", ls=":", lw=1.0, label="stagnation: Cp = 1")
    ax.set_xlabel("r / D")
    ax.set_ylabel("Cp = p / (ρ U² / 2), time mean, ring average")
    ax.set_xlim(0.0, 2.0)
    ax.set_title("jet-plate, round jet on a plate: plate pressure against resolution", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=120)
    plt.close(fig)
    print(f"wrote {FIGURE}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=list(RUNSET))
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--plot", action="store_true", help="only the figure of the round jets' Cp(r)")
    args = ap.parse_args(argv)
    if args.plot:
        plot()
        return 0
    if not args.report:
        for name in args.only or RUNSET:
            run(name, args.threads)
    report()
    return 0


if __name__ == "__main__":
    sys.exit(main())
