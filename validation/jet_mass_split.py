"""Where a refined jet's material mass balance comes from: the phases of the step.

    python validation/jet_mass_split.py OUT [--set KEY=VALUE ...]

Runs ``jet-plate`` with the overrides (``sphale run --set`` syntax) into OUT and splits its
``mass_balance`` (summary.json: (inflow - outflow - dM) / inflow over the averaging window, M the
material mass) into what each phase of the steps in the window contributes, each over the
window's inflow, with the sign of ``mass_balance`` (negative: the material gained mass):

* ``begin``: inlets, outlets, (de-)refinement, roles and the rebuild at a step's start; of it,
  ``enter_l1`` the mass of the particles that became material on level 1 (daughters entering
  the zone) and ``leave_l0`` of those that left the material set on level 0 (mothers entering
  it; counts ``n_enter_l1``, ``n_leave_l0``); ``enter_l0`` is mostly the inlet's buffer turning
  fluid (counted as inflow);
* ``stages``: the Runge-Kutta stages (the rates' fluxes; between material particles they cancel
  pair by pair, so what is left is their exchange with guards, hybrids and the inlet buffer);
  ``stages_l0`` / ``stages_l1``: the material particles of each level, without the inflow;
* ``end``: the step's end (the guards' refresh: zero, no material particle changes there).

begin + stages + end = mass_balance. Writes OUT/mass_split.json. Wraps ``Solver.begin_step``
and ``Solver.end_step`` (no change to the numerics); two levels only.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import sphale.api as sph
import sphale.solver as solver_module
from sphale.cases.averaging import fluid_mass
from sphale.config.load import parse_overrides
from sphale.refinement.hapr import material_mask


def _balance(state) -> float:
    c = state.counters
    return fluid_mass(state.particles) - (c.get("mass_in", 0.0) - c.get("mass_out", 0.0))


def _material(state):
    """(gid, m, level, material) of the real particles, in gid order."""
    pa = state.particles
    n = pa.n_real
    o = np.argsort(pa.gid[:n])
    return pa.gid[:n][o], pa.m[:n][o], pa.level[:n][o], material_mask(pa)[o]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    cfg = sph.load_case("jet-plate", parse_overrides(args.set))
    t0 = float(cfg.jet.average_from)
    acc = dict.fromkeys(("begin", "stages", "end", "stages_l0", "stages_l1", "enter_l0", "enter_l1",
                         "leave_l0", "leave_l1"), 0.0)
    acc.update(n_enter_l1=0, n_leave_l0=0)
    mark: dict = {}
    begin_step, end_step = solver_module.Solver.begin_step, solver_module.Solver.end_step

    def begin(self, state):
        inside = state.t >= t0
        before = _material(state) if inside else None
        rebuilds = state.counters.get("rebuilds", 0.0)
        b0 = _balance(state)
        begin_step(self, state)
        b1 = _balance(state)
        if inside:
            acc["begin"] += b1 - b0
            mark.setdefault("mass_in", state.counters.get("mass_in", 0.0))
            if state.counters.get("rebuilds", 0.0) != rebuilds:  # roles change at rebuilds only
                after = _material(state)
                _, i0, i1 = np.intersect1d(before[0], after[0], assume_unique=True, return_indices=True)
                was, now, lv = before[3][i0], after[3][i1], after[2][i1]
                for lvl in range(2):
                    acc[f"enter_l{lvl}"] += float(after[1][i1][~was & now & (lv == lvl)].sum())
                    acc[f"leave_l{lvl}"] -= float(before[1][i0][was & ~now & (lv == lvl)].sum())
                acc["n_enter_l1"] += int((~was & now & (lv == 1)).sum())
                acc["n_leave_l0"] += int((was & ~now & (lv == 0)).sum())
        pa = state.particles
        n = pa.n_real
        mark.update(b=b1, mat=material_mask(pa).copy(), m=pa.m[:n].copy(), lv=pa.level[:n].copy())

    def end(self, state, dt):
        b1 = _balance(state)
        if state.t >= t0 and "mass_in" in mark:
            acc["stages"] += b1 - mark["b"]
            dm = state.particles.m[: state.particles.n_real] - mark["m"]
            for lvl in range(2):
                acc[f"stages_l{lvl}"] += float(dm[mark["mat"] & (mark["lv"] == lvl)].sum())
        end_step(self, state, dt)
        if state.t - dt >= t0 and "mass_in" in mark:
            acc["end"] += _balance(state) - b1

    solver_module.Solver.begin_step, solver_module.Solver.end_step = begin, end
    try:
        res = sph.run(cfg, out_dir=args.out, quiet=True)
    finally:
        solver_module.Solver.begin_step, solver_module.Solver.end_step = begin_step, end_step
    s = res.summary
    inflow = res.state.counters["mass_in"] - mark["mass_in"]
    rep = {k: (v if k.startswith("n_") else -v / inflow) for k, v in acc.items()}
    rep.update({k: s.get(k) for k in ("mass_balance", "e_cp", "cp0", "cp_fluct", "plate_force_n", "status",
                                      "wall_seconds")})
    text = json.dumps(rep, indent=1)
    print(text)
    (Path(args.out) / "mass_split.json").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
