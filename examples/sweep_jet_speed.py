"""Pressure coefficient on the plate against jet speed (jet-plate case).

    python examples/sweep_jet_speed.py [--speeds 5 10 20] [--dx 0.003] [--t-end T]
"""
import argparse

import sphale.api as sph

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--speeds", type=float, nargs="+", default=[5.0, 10.0, 20.0])
ap.add_argument("--dx", type=float, default=0.003)
ap.add_argument("--t-end", type=float, default=None, help="default: derived by the case")
args = ap.parse_args()

print(f"{'U [m/s]':>8}  metrics")
for speed in args.speeds:
    overrides = {"jet.speed": speed, "discretisation.dx": args.dx}
    if args.t_end is not None:
        overrides["time.t_end"] = args.t_end
    res = sph.run(sph.load_case("jet-plate", overrides))  # in memory: no files written
    cp = {k: v for k, v in res.summary.items() if k.lower().startswith("cp")}
    print(f"{speed:8.3g}  " + "  ".join(f"{k} = {v:.4g}" for k, v in cp.items()))
