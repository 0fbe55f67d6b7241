"""Validation of the jet-vane case against the momentum theorem (issue 14).

Runs the configurations of docs/validation.md ("Jet on a curved vane"), one at a time, into
runs/validation/jet_vane/<name>/ and prints the table:

    python validation/jet_vane.py                 # every run (about 30 min on one thread)
    python validation/jet_vane.py --threads 2     # on 2 threads
    python validation/jet_vane.py --only t165_b10 t90_b15
    python validation/jet_vane.py --report        # the table from the runs already there

A run already complete there is not repeated (delete its folder to redo it).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs" / "validation" / "jet_vane"
B, U = 0.03, 10.0

#: name -> overrides of the built-in jet-vane (B = 0.03 m, U = 10 m/s, R = 4 B, c0 = 10 U)
RUNSET = {
    "t165_b10": {"vane.angle": 165.0, "discretisation.dx": B / 10},
    "t165_b15": {"vane.angle": 165.0, "discretisation.dx": B / 15},
    "t165_b20": {"vane.angle": 165.0, "discretisation.dx": B / 20},
    "t165_b30": {"vane.angle": 165.0, "discretisation.dx": B / 30},
    "t90_b15": {"vane.angle": 90.0, "discretisation.dx": B / 15},
    "t150_b15": {"vane.angle": 150.0, "discretisation.dx": B / 15},
    "t150_b30": {"vane.angle": 150.0, "discretisation.dx": B / 30},
    "t165_v3_b15": {"vane.angle": 165.0, "vane.speed": U / 3, "discretisation.dx": B / 15},
    "t165_b10_bare": {"vane.angle": 165.0, "discretisation.dx": B / 10, "vane.lead_out": 0.0},
}
KEYS = ("n_particles", "steps", "force_along_ratio", "force_across_ratio", "force_along_fluct", "mass_balance",
        "wall_crossings", "wall_seconds")


def run(name, threads=1):
    import sphale.api as sph

    out = RUNS / name
    if (out / "summary.json").exists() and json.loads((out / "summary.json").read_text()).get("status", "").startswith(
            "completed"):
        return
    cfg = sph.load_case("jet-vane", {**RUNSET[name], "output.vtk": False})
    sph.run(cfg, out_dir=out, threads=threads)


def report():
    print("| run | " + " | ".join(KEYS) + " |")
    print("|---" * (len(KEYS) + 1) + "|")
    for name in RUNSET:
        f = RUNS / name / "summary.json"
        if not f.exists():
            continue
        s = json.loads(f.read_text())
        cells = [f"{s.get(k):.4g}" if isinstance(s.get(k), float) else str(s.get(k)) for k in KEYS]
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    if not a.report:
        for name in a.only or RUNSET:
            run(name, a.threads)
    report()
