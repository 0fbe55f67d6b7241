"""Efficiency of the 2D Pelton-wheel analogue against the speed ratio V/U (pelton-2d case).

Runs the case at each V/U, one run at a time, and writes a CSV (one row per run) and a plot of the
efficiency against V/U with the theory of a wheel that catches the whole jet,
eta = 2 (V/U) (1 - V/U) (1 - cos theta), whose maximum (1 - cos theta)/2 lies at V/U = 1/2
(docs/cases.md, pelton-2d). Prints the table and where the measured maximum lies.

    python examples/pelton_sweep.py [--ratios 0.3 0.4 0.5 0.6 0.7] [--out runs/pelton_sweep]
                                    [--set KEY=VALUE ...]
"""
import argparse
import csv
import math
import time
import tomllib
from pathlib import Path

import numpy as np

import sphale.api as sph

FIELDS = ("speed_ratio", "efficiency", "efficiency_theory", "efficiency_bound", "efficiency_ideal", "mean_torque",
          "power", "omega", "torque_fluct", "jet_bypass_fraction", "fluid_behind_buckets", "mass_balance",
          "wall_crossings", "n_particles", "steps", "wall_seconds", "status")


def peak(ratios, eff):
    """The maximum of the parabola through the best point and its two neighbours (the best point itself
    at an end of the sweep): (V/U at the maximum, the maximum)."""
    ratios, eff = np.asarray(ratios, float), np.asarray(eff, float)
    k = int(np.argmax(eff))
    if 0 < k < len(eff) - 1:
        a, b, c = np.polyfit(ratios[k - 1: k + 2], eff[k - 1: k + 2], 2)
        if a < 0.0:
            x = -b / (2.0 * a)
            return float(x), float(np.polyval((a, b, c), x))
    return float(ratios[k]), float(eff[k])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ratios", type=float, nargs="+", default=[0.3, 0.4, 0.5, 0.6, 0.7], help="V/U values")
    ap.add_argument("--out", default="runs/pelton_sweep", help="folder for pelton_sweep.csv and .png")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="other case overrides (TOML values)")
    ap.add_argument("--plot-only", metavar="CSV", help="no runs: redraw the plot (next to CSV) from a sweep's CSV")
    args = ap.parse_args(argv)
    if args.plot_only:
        with open(args.plot_only) as f:
            rows = [{k: _number(v) for k, v in r.items()} for r in csv.DictReader(f)]
        x_max, e_max = peak([r["speed_ratio"] for r in rows], [r["efficiency"] for r in rows])
        _plot(rows, x_max, e_max, Path(args.plot_only).with_suffix(".png"), args.set)
        print(f"maximum: efficiency {e_max:.4f} at V/U = {x_max:.3f}; wrote {Path(args.plot_only).with_suffix('.png')}")
        return rows, (x_max, e_max)
    extra = _overrides(args.set)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    print(f"{'V/U':>5} {'efficiency':>10} {'theory':>8} {'torque N m/m':>12} {'bypass':>7} {'wall s':>7}  status")
    for ratio in args.ratios:
        cfg = sph.load_case("pelton-2d", {**extra, "runner.speed_ratio": ratio, "output.vtk": False})
        t0 = time.monotonic()
        s = sph.run(cfg).summary  # in memory: no files written
        row = {k: s.get(k) for k in FIELDS}
        row["wall_seconds"] = time.monotonic() - t0
        rows.append(row)
        print(f"{ratio:5.2f} {s.get('efficiency', math.nan):10.4f} {s['efficiency_theory']:8.4f} "
              f"{s.get('mean_torque', math.nan):12.4g} {s.get('jet_bypass_fraction', math.nan):7.3f} "
              f"{row['wall_seconds']:7.0f}  {s['status']}", flush=True)
        for w in s.get("warnings", []):
            print(f"      warning: {w}")
    with open(out / "pelton_sweep.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=FIELDS)
        wr.writeheader()
        wr.writerows(rows)
    ratios = [r["speed_ratio"] for r in rows]
    eff = [r["efficiency"] if r["efficiency"] is not None else math.nan for r in rows]
    x_max, e_max = peak(ratios, eff)
    bound = rows[0]["efficiency_bound"]
    print(f"maximum: efficiency {e_max:.4f} at V/U = {x_max:.3f} (parabola through the best three points; best "
          f"run V/U = {ratios[int(np.nanargmax(eff))]:.2f}); theory's bound (1 - cos theta)/2 = {bound:.4f} at "
          f"V/U = 0.5: {e_max / bound:.3f} of it")
    _plot(rows, x_max, e_max, out / "pelton_sweep.png", args.set)
    print(f"wrote {out / 'pelton_sweep.csv'} and {out / 'pelton_sweep.png'}")
    return rows, (x_max, e_max)


def _number(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return v if v != "" else None


def _overrides(items):
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        out[key] = tomllib.loads(f"v = {value}")["v"]
    return out


def _ideal_curve(extra, s):
    """The lossless efficiency of the runner's geometry at each V/U (None where the water cannot reach the
    exit), pelton_2d.ideal_efficiency."""
    from sphale.cases import get_case_module

    pm = get_case_module("pelton_2d")
    out = []
    for ratio in s:
        e = pm.ideal_efficiency(sph.load_case("pelton-2d", {**extra, "runner.speed_ratio": float(ratio)}))
        out.append(math.nan if e is None else e)
    return np.array(out)


def _plot(rows, x_max, e_max, path, sets=()):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bound = rows[0]["efficiency_bound"]
    s = np.linspace(0.0, 1.0, 201)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(s, 4.0 * bound * s * (1.0 - s), "k--", label=r"theory $2\,s(1-s)(1-\cos\theta)$")
    si = np.linspace(0.05, 0.95, 37)
    ax.plot(si, _ideal_curve(_overrides(sets), si), "k:", label="lossless, this geometry")
    ax.plot([r["speed_ratio"] for r in rows], [r["efficiency"] for r in rows], "o-", label="pelton-2d (SPH-ALE)")
    ax.plot([x_max], [e_max], "r*", ms=10, label=f"maximum {e_max:.3f} at V/U = {x_max:.2f}")
    ax.axvspan(0.42, 0.52, color="0.9", zorder=0, label="expected peak [0.42, 0.52]")
    ax.set_xlabel("speed ratio V/U")
    ax.set_ylabel(r"efficiency $P / (\rho U^3 B / 2)$")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.05)
    ax.legend(fontsize=8, loc="lower center")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
