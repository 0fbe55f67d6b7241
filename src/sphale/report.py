"""What a run says about itself: the health check, the conservation figures, summary.json's
solver part and the warnings that turn a run's status into ``completed_with_warnings``.

Functions of a solver and its state; the solver's :meth:`~sphale.solver.Solver.summary` and
:meth:`~sphale.solver.Solver.diagnose` call them.
"""
from __future__ import annotations

import numpy as np

from .particles.arrays import FLUID
from .refinement.levels import material_mask

#: summary.json entries that describe the machine and the launch, not the flow: a resumed run and
#: the uninterrupted one differ there only (the start's estimate is the one of the run as launched)
MACHINE_FIELDS = frozenset({"wall_seconds", "particle_steps_per_s", "threads", "threading_layer", "versions",
                            "cpu_model", "peak_rss_mb", "estimate"})
#: a refined run whose material mass balance or drift exceeds this reports a warning
REFINED_MASS_TOL = 1e-2

#: a closed run free of walls and gravity (periodic boxes) whose momentum drifts by more than this
#: (of M U) reports a warning: the scheme conserves it to round-off
MOMENTUM_TOL = 1e-4

#: a dual-time run with more than this share of its steps unconverged reports a warning
DTS_UNCONVERGED_SHARE = 0.01


def diagnose(state, rho0: float) -> str | None:
    """A blow-up's message (NaN, non-positive volume or mass, density ratio outside [0.5, 1.5]),
    None when the state is healthy."""
    pa = state.particles
    n = pa.n_real
    fluid = pa.kind[:n] == FLUID
    bad = ~np.isfinite(pa.x[:, :n]).all(axis=0) | ~np.isfinite(pa.m[:n]) | ~np.isfinite(pa.mv[:, :n]).all(axis=0)
    bad |= fluid & ((pa.w[:n] <= 0) | (pa.m[:n] <= 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return (f"blow-up at step {state.step}, t = {state.t:.6g} s: {int(bad.sum())} particle(s) with "
                f"NaN or non-positive volume/mass, first gid {int(pa.gid[i])} at x = {pa.x[:, i].tolist()}")
    ratio = pa.rho[:n][fluid] / rho0
    if ratio.size and (ratio.min() < 0.5 or ratio.max() > 1.5):
        k = int(np.argmax(np.abs(ratio - 1.0)))
        i = int(np.flatnonzero(fluid)[k])
        return (f"blow-up at step {state.step}, t = {state.t:.6g} s: density ratio {ratio[k]:.3g} "
                f"(weak compressibility lost) at gid {int(pa.gid[i])}, x = {pa.x[:, i].tolist()}")
    return None


def material(pa) -> np.ndarray:
    """Mask of the material particles: all real ones but HAPR's guards, hybrids and dormant."""
    return material_mask(pa, inlet=True)


def conservation(state) -> dict:
    """Mass and momentum of the material particles against their initial values."""
    pa = state.particles
    mat = material(pa)
    m = float(pa.real("m")[mat].sum())
    mv = pa.real("mv")[:, mat].sum(axis=1)
    m0 = state.counters.get("mass0", m) or 1.0
    # momentum drift relative to M U with U the initial peak speed (not the current one,
    # which goes to zero as a flow dies out)
    u_ref = state.counters.get("speed0") or float(np.abs(pa.real("v")[:, mat]).max(initial=0.0))
    u_ref = max(u_ref, 1e-300)
    mom0 = np.asarray(state.counters.get("momentum0", mv))
    return {"mass": m, "mass_drift": (m - m0) / m0,
            "momentum_drift": float(np.abs(mv - mom0).max() / (m0 * u_ref))}


def summary(solver, state) -> dict:
    """The solver's part of summary.json: counts, refinement and dual time's figures, the
    conservation figures that apply, the case's own figures, then the warnings."""
    pa = state.particles
    out = {"n_particles": int(material(pa).sum()), "n_ghosts": int(pa.n_ghost),
           "steps": int(state.step), "t": float(state.t)}
    cons = conservation(state)
    c = state.counters
    out.update(solver.levels.summary(pa, c, state.step))
    if solver.dual is not None and state.step:
        out.update(solver.dual.summary(c, state.step))
    out["rebuilds"] = int(c.get("rebuilds", 0.0))
    bnd = solver.bnd
    open_system = bool(bnd.inlets or bnd.outlets or bnd.half_spaces or bnd.domain)
    if not open_system:
        out["mass_drift"] = cons["mass_drift"]
        if not bnd.walls and not solver.curved and not solver.gravity.any():
            out["momentum_drift"] = cons["momentum_drift"]
    elif solver.levels.refined:
        out["material_mass"] = cons["mass"]
    fn = getattr(solver.case, "summary", None)
    if fn is not None:
        out.update(fn(state, solver))
    out["wall_crossings"] = int(c.get("wall_crossings", 0.0))
    # a case's own warnings (its summary's "warnings") first, then the run's
    out["warnings"] = list(out.get("warnings", [])) + run_warnings(out)
    return out


def run_warnings(out) -> list:
    """What a run must not report as a plain success (README, "Warnings"): the status then
    says ``completed_with_warnings`` and the terminal lists these at the end."""
    warn = []
    for key in ("mass_balance", "mass_drift"):
        v = out.get(key)
        if v is not None and abs(v) > REFINED_MASS_TOL:
            warn.append(f"{key} = {v:.3g}: refinement lost or made more than {REFINED_MASS_TOL:g} of the "
                        "material mass (refinement is not conservative; see docs/validation.md)"
                        if "n_particles_by_level" in out else
                        f"{key} = {v:.3g}: the fluid's mass changed by more than {REFINED_MASS_TOL:g} of it, "
                        "which the scheme conserves to round-off (particles lost, or, with dual time at a "
                        "large time.cfl in a periodic box, particles crossing the box within one step)")
    drift = out.get("momentum_drift")
    if drift is not None and abs(drift) > MOMENTUM_TOL:
        warn.append(f"momentum_drift = {drift:.3g}: the momentum changed by more than {MOMENTUM_TOL:g} of M U, "
                    "which the scheme conserves to round-off in a box without walls or gravity"
                    + (" (refinement is not conservative there; see docs/validation.md)"
                       if "n_particles_by_level" in out else " (particles lost or crossing the box)"))
    if out.get("interpolation_misses", 0) > 1e-3 * max(out.get("interpolations", 0), 1):
        warn.append(f"{out['interpolation_misses']} guard updates found no donor (kept their fields)")
    if out.get("wall_crossings", 0) or out.get("guard_wall_crossings", 0):
        warn.append(f"{out.get('wall_crossings', 0)} fluid particles and {out.get('guard_wall_crossings', 0)} "
                    "guards were put back from behind a wall (where and when: wall_crossings.csv)")
    warn += nan_warnings(out)
    bad = out.get("dts_steps_not_converged", 0)
    if bad > DTS_UNCONVERGED_SHARE * max(out.get("steps", 0), 1):
        warn.append(f"{bad} of {out.get('steps', 0)} dual-time steps ended without reaching "
                    f"dual_time.tol (more than {DTS_UNCONVERGED_SHARE:.0%}): their states are not the "
                    "implicit step's solution (lower time.cfl, or raise dual_time.max_iter)")
    return warn


def nan_warnings(out, prefix: str = "") -> list:
    """A warning for every figure of the summary that is NaN (or inf), naming its key (``a.0`` inside
    a list, ``a.b`` inside a table): a figure that means nothing is not reported as a success."""
    warn = []
    items = out.items() if isinstance(out, dict) else enumerate(out)
    for k, v in items:
        key = f"{prefix}{k}"
        if k == "warnings" and not prefix:
            continue
        if isinstance(v, (dict, list, tuple)):
            warn += nan_warnings(v, key + ".")
        elif isinstance(v, (float, np.floating)) and not np.isfinite(v):
            warn.append(f"{key} = {float(v)}: the run gave no value for this figure (a division by nothing: no "
                        "sample, no fluid where it is measured, or a blow-up of that quantity)")
    return warn


#: the weakly compressible scheme's Mach limit; a blow-up whose flow exceeds it (by this margin)
#: is said to come from too low a sound speed
MACH_MAX = 0.1
MACH_MARGIN = 1.1


def blowup_causes(state, rho0: float, c0: float, p0: float = 0.0) -> list[str]:
    """The likely causes of a blow-up that the state shows, each with what to change: a flow
    faster than Mach 0.1, or pressures above 1 % of rho0 c0^2 (:func:`sound_speed_cause`);
    particles that had crossed a wall (:func:`wall_crossing_cause`). Empty when neither shows.
    The run adds :func:`time_step_cause` (a time.cfl above the validated one)."""
    return sound_speed_cause(state, rho0, c0, p0) + wall_crossing_cause(state)


def sound_speed_cause(state, rho0: float, c0: float, p0: float = 0.0) -> list[str]:
    """[the cause] when the flow is faster than Mach 0.1, or its pressures above 1 % of rho0 c0^2
    (hydrostatic or dynamic; the speed scale sqrt(2 |p - p0| / rho0) counts as a flow speed), taken
    over 95 % of the fluid particles so that the few that blew up do not count; else []. The run
    loop asks it of the last good checkpoint's state, where there is one: a step too long for the
    scheme wrecks the pressures of the whole flow, which would read as too low a sound speed."""
    pa = state.particles
    n = pa.n_real
    fluid = pa.kind[:n] == FLUID
    speed = np.sqrt((pa.v[:, :n][:, fluid] ** 2).sum(axis=0)) if fluid.any() else np.zeros(0)
    speed = speed[np.isfinite(speed)]
    dp = np.abs(pa.p[:n][fluid] - p0) if fluid.any() else np.zeros(0)
    dp = dp[np.isfinite(dp)]
    u_flow = max(float(np.percentile(speed, 95)) if speed.size else 0.0, float(state.counters.get("speed0", 0.0)))
    u_head = float(np.sqrt(2.0 * np.percentile(dp, 95) / rho0)) if dp.size and rho0 > 0.0 else 0.0
    u = max(u_flow, u_head)
    if not (c0 > 0.0 and u > MACH_MARGIN * MACH_MAX * c0):
        return []
    what = (f"the flow reaches Mach {u / c0:.2g} (95 % of the fluid particles at up to {u_flow:.3g} m/s"
            if u_flow >= u_head else
            f"the pressure reaches {u_head ** 2 / c0 ** 2 * 50:.2g} % of rho0 c0^2 (95 % of the fluid "
            f"particles within |p - p0| = {0.5 * rho0 * u_head ** 2:.3g} Pa, a head of {u_head:.3g} m/s")
    return [f"{what}, against fluid.c0 = {c0:g} m/s): the weakly compressible scheme needs Mach "
            f"<= {MACH_MAX:g}; set fluid.c0 >= {10.0 * u:.3g} (a smaller time step does not help)"]


def time_step_cause(integrator: str, cfl: float) -> list[str]:
    """[the cause] when ``time.cfl`` is above the validated K_CFL of its integrator (explicit
    Runge-Kutta 0.3, dual time 1; on the dam break, RK3 blew up within 14 steps at 1.5 and ran at
    1.0), else []: the step, not the flow, is then the first thing to change."""
    from .config.load import DTS_CFL, RK_CFL

    validated = DTS_CFL if integrator == "dts" else RK_CFL
    if not cfl > validated:
        return []
    kind = "dual time" if integrator == "dts" else f"the explicit {integrator}"
    return [f"time.cfl = {cfl:g} is above the validated K_CFL = {validated:g} of {kind}: "
            f"set time.cfl = {validated:g}"]


def retry_cfl(integrator: str, cfl: float) -> float:
    """The time.cfl a retry after a blow-up should take: the validated one when ``cfl`` is above
    it, else half of ``cfl``."""
    from .config.load import DTS_CFL, RK_CFL

    validated = DTS_CFL if integrator == "dts" else RK_CFL
    return validated if cfl > validated else cfl / 2


def wall_crossing_cause(state) -> list[str]:
    """[the cause] when fluid particles had crossed a wall (the safety net's count), else []."""
    crossed = int(state.counters.get("wall_crossings", 0.0))
    if not crossed:
        return []
    return [f"{crossed} fluid particles had crossed a wall before the blow-up (where and when: "
            "wall_crossings.csv): a wall too thin or a joint too open for this dx; a finer "
            "discretisation.dx, or closed walls (a box or a polygon)"]
