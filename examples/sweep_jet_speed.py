"""Pressure coefficient on the plate against jet speed (jet-plate case).

Cp = p / (rho U^2 / 2) should not depend on U (the sound speed follows, c0 = 10 U):
the stagnation value cp0 stays near 1 and the force ratio F / (rho U^2 B) near 1.

    python examples/sweep_jet_speed.py [--speeds 5 10 20] [--dx 0.003] [--t-end T]
"""
import argparse

import sphale.api as sph

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--speeds", type=float, nargs="+", default=[5.0, 10.0, 20.0], help="m/s")
ap.add_argument("--dx", type=float, default=0.003, help="particle spacing, m")
ap.add_argument("--t-end", type=float, help="end time, s (default: 30 B/U, from the case)")
ap.add_argument("--average-from", type=float, help="start of the Cp average, s (default: 10 B/U)")
args = ap.parse_args()

print(f"{'U [m/s]':>8} {'cp0':>8} {'force_ratio':>12} {'e_cp':>8}")
for speed in args.speeds:
    overrides = {"jet.speed": speed, "discretisation.dx": args.dx,
                 "time.t_end": args.t_end, "jet.average_from": args.average_from}
    cfg = sph.load_case("jet-plate", {k: v for k, v in overrides.items() if v is not None})
    s = sph.run(cfg).summary  # in memory: no files written
    print(f"{speed:8.3g} " + " ".join(f"{s.get(k, float('nan')):{w}.4g}"
                                      for k, w in (("cp0", 8), ("force_ratio", 12), ("e_cp", 8))))
