r"""The size and cost of a run, before anything is allocated (``sphale run``, ``sphale show``).

A case module's ``estimate(cfg)`` counts its particles analytically from the geometry and
returns a :class:`Count`: the material particles at the flow's largest (a jet's inflow over
``time.t_end``, capped by its steady state; a tank's fluid blocks over dx^dim), the inlet
buffers' reserve, the ghosts (the fluid within the ghost band of a wall or a periodic face),
HAPR's levels (a mother's 2^dim daughters in a zone, with its guard and hybrid bands) and the
slots ``make_particles`` allocates. A template without one gets :func:`count_generic` (the case
file's ``[[fluid_blocks]]``, ``[[inlets]]``, walls and periodic box). Nothing here allocates more
than a few thousand sample points, so a spacing that would need billions of particles is refused
in milliseconds.

:func:`estimate` turns the count into

* **memory**: the process's base (the interpreter, NumPy, Numba and the cached compiled loops,
  :data:`BASE_BYTES`) plus, per particle slot, the bytes of the particle arrays' fields
  (:data:`sphale.particles.arrays.FIELDS`) and of the solver's scratch arrays
  (:class:`sphale.particles.work.Work`, read from the classes themselves), the neighbour list (the
  kernel support with the Verlet skin: about 66 neighbours a particle in 2D, 410 in 3D at
  h = 2 dx, half of them stored, 4 bytes each), the pair loops' block buffers (and the wall loads'
  own scratch arrays where a case samples them), the fields filled over the whole capacity
  ``make_particles`` allocates, and the share of the spare capacity the allocator makes resident
  (:data:`SLACK`, measured);
* **steps**: ``t_end / dt`` with dt = time.cfl h_min / c0 (dual time: K_CFL h / c0, and about
  :data:`DTS_EVALS_PER_CFL` residual evaluations per step and unit of K_CFL), the viscous limit
  0.125 h^2 / nu where it is smaller, ``time.max_steps`` where it comes first;
* **wall time**: a start-up time, then per step a fixed cost and the particle-steps (a thin
  jet's at the share of a support it fills, :func:`slab_fill`, :func:`rod_fill`; ghosts at
  :data:`GHOST_COST`) at the rate of this machine: the calibration constants below (one thread of
  a loaded 2-core machine: benchmarks/results/), or those of a calibration
  file (:func:`calibration_path`): ``sphale bench``'s RK3 rates, or :func:`calibrate`'s, measured
  at the machine's load of the moment;
* the machine's memory (``/proc/meminfo``, ``os.sysconf`` elsewhere, a cgroup limit when lower).

:func:`check` refuses (a :class:`~sphale.config.schema.ConfigError`, exit 2) a run that cannot fit
in memory, naming the keys that set its size; the CLI asks for ``--yes`` (or
``time.accept_long_runs = true``) before a run that would take more than :data:`LONG_RUN_S`.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config.schema import ConfigError
from .kernels import KAPPA

MB = 2.0**20

#: peak RSS of a run of a few hundred particles with the compiled loops in Numba's cache: the
#: interpreter, NumPy, SciPy, Numba, h5py, meshio and the loaded machine code (215 to 245 MB over
#: taylor-green, dam-break, the 2D and the 3D round jet)
BASE_BYTES = 210.0 * MB
#: matplotlib, imported by the cases whose outputs draw a figure (their ``plot``)
PLOT_BYTES = 25.0 * MB
#: what Numba's compiler adds on a run that compiles its loops (an empty cache: the first run of a
#: version); not part of the estimate, said beside it
COMPILE_BYTES = 150.0 * MB
#: the share of the particle arrays' and scratch arrays' spare capacity (the slots beyond the
#: particles: a jet allocates 8 times its first particles) that becomes resident: glibc's calloc
#: clears the chunks it reuses from the heap, whose threshold for fresh (lazily mapped) memory rises
#: to 32 MB as arrays are freed (fitted to the 2D jet's theory and soft starts at B/120)
SLACK = 0.25
#: a ghost's entries in the neighbour list, in particles' half rows: its pairs with the reals only
#: (a ghost in the band of a wall or face sees the reals on one side: about half a row)
GHOST_ENTRIES = 0.25
#: the pair loops' block buffers: rows per real particle (plan_blocks adds at most a quarter,
#: the buffer grows by another quarter)
BUFFER_ROWS = 1.25 * 1.25

#: the start of a run: imports and the compiled loops loaded from the cache [s], then the particles
#: made, the first neighbour build, the first snapshot and checkpoint: about as many RK3 steps of
#: the particles; and a case's figure at the end (matplotlib imported and drawing) [s]
STARTUP_S = 2.0
STARTUP_STEPS = 1.0
PLOT_S = 1.5
#: a step's fixed cost (the Python between the compiled loops, the case's sampling) [s], and the
#: particle-steps per second of an explicit RK3 step, by dimension: Taylor-Green on one thread of a
#: loaded 2-core machine (2D 1.6e5 at n = 25 and 100; 3D 1.8e4 at n = 12 and 30). A calibration
#: file replaces them (:func:`rates`)
STEP_S = 0.0015
RATE = {2: 1.5e5, 3: 1.8e4}
#: the particle-steps of a run without the motion correction cost this share of Taylor-Green's, which
#: has it (docs/validation.md: the jet's N-RK3 at 712 s, with the correction 853 s)
NO_MOTION_COST = 1.0 / 1.2
#: a neighbour rebuild (the cell sort, the ghosts, the list), in RK3 steps of the same particles;
#: one comes every skin / (2 U dt) steps, U the flow's speed (measured 0.24 of the jet's steps at B/10)
REBUILD_COST = 1.0
#: a ghost's share of a real particle's cost (its sync, its pairs with the reals; measured 0.05 in
#: 2D and 0.1 in 3D on Taylor-Green's periodic images)
GHOST_COST = 0.1
#: a HAPR run's interpolated particles (guards, hybrids, dormant mothers) cost this many times a
#: material particle's step (their gathers and fits)
HAPR_COST = 2.0
#: dual time: residual evaluations per physical step, per unit of K_CFL (docs/validation.md: 6.95
#: at K_CFL 1, 13.9 at 2, 59.5 at 5 with Newton-Krylov)
DTS_EVALS_PER_CFL = 7.0
#: a run above this wall time asks for --yes (or time.accept_long_runs) [s]
LONG_RUN_S = 86400.0


# ---------------------------------------------------------------------------
# Counts
# ---------------------------------------------------------------------------
@dataclass
class Count:
    """A case's particle count (a case module's ``estimate(cfg)``): real particles at the flow's
    largest and on average over the run, ghosts, slots allocated, HAPR's levels, and the keys
    that set them (named by a refusal)."""

    material: float  # material fluid particles at the largest (all levels)
    inlet: float = 0.0  # inlet buffer particles
    ghosts: float = 0.0  # wall mirrors and periodic images at the largest
    nonmaterial: float = 0.0  # HAPR's guards, hybrids and dormant mothers
    dormant: float = 0.0  # of those, the dormant mothers: memory, no work (no pairs, no ghosts)
    mean: float | None = None  # real particles averaged over the run (its cost); None: the largest
    initial: float | None = None  # particles make_particles creates
    capacity: float | None = None  # slots make_particles allocates (None: 1.3 x initial)
    by_level: tuple = ()  # material particles per level (HAPR), coarse first
    level_steps: tuple = ()  # per-level time stepping: each level's sub-steps per coarse step
    keys: tuple = ("discretisation.dx",)
    loads: bool = False  # the case samples wall loads every few steps (a second set of scratch arrays)
    fill: float = 1.0  # the mean share of a support the flow fills (a thin jet's fewer pairs: its cost)
    speed: float | None = None  # the flow's largest speed (how often the neighbour list is rebuilt);
    # None: fluid.c0 / 10

    @property
    def real(self) -> float:
        return self.material + self.inlet + self.nonmaterial


def power(x: float, d: int) -> float:
    """x^d without Python's OverflowError (inf instead)."""
    out = 1.0
    for _ in range(int(d)):
        out *= float(x)
    return out


def per_volume(volume: float, dx: float, dim: int) -> float:
    """Particles of spacing dx in ``volume`` (inf where dx^dim underflows)."""
    cell = power(dx, dim)
    return float(volume) / cell if cell > 0.0 else math.inf


def ghost_band(cfg, level: int = 0) -> float:
    """The ghost band of level ``level``: support radius plus Verlet skin (solver._build)."""
    h = float(cfg.discretisation.h_over_dx) * float(cfg.discretisation.dx) / 2**level
    return KAPPA * h * (1.0 + float(cfg.neighbours.skin))


def time_step(cfg) -> float:
    """The run's time step dt = time.cfl h_min / c0 (h_min the finest level's; per-level stepping: the
    coarse level's, the finer ones sub-cycled), the viscous limit 0.125 h^2 / nu where smaller."""
    from .fluxes.viscous import viscous_dt

    ref = cfg.refinement
    levels = int(ref.levels) if ref is not None and ref.zones and ref.time_stepping != "per_level" else 0
    h = float(cfg.discretisation.h_over_dx) * float(cfg.discretisation.dx) / 2**levels
    c0 = float(cfg.fluid.c0)
    dt = float(cfg.time.cfl) * h / c0 if c0 > 0 else math.inf
    nu = float(getattr(cfg.fluid, "viscosity", 0.0) or 0.0)
    if nu > 0.0:
        dt = min(dt, viscous_dt(h, nu))
    return dt


def run_time(cfg) -> float:
    """The simulated time the run covers: time.t_end, or time.max_steps steps where fewer."""
    t_end = float(cfg.time.t_end)
    if cfg.time.max_steps is not None:
        t_end = min(t_end, int(cfg.time.max_steps) * time_step(cfg))
    return t_end


def growth(initial: float, inflow_rate: float, t_end: float, steady: float, ramp: float = 0.0) -> tuple[float, float]:
    """(largest, mean) particle count of a flow filled from ``initial`` at ``inflow_rate`` particles
    per second (reached over a linear ``ramp`` of that many seconds) up to its ``steady`` count
    (never below ``initial``)."""
    initial = float(initial)
    top = max(float(steady), initial)
    if not (inflow_rate > 0.0 and math.isfinite(inflow_rate) and t_end > 0.0 and math.isfinite(t_end)):
        return initial, initial
    t = np.linspace(0.0, t_end, 401)
    ramp = max(float(ramp), 0.0)
    if ramp > 0.0:
        moved = np.where(t < ramp, 0.5 * t * t / ramp, t - 0.5 * ramp)
    else:
        moved = t
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.minimum(initial + inflow_rate * moved, top)
    n = np.nan_to_num(n, nan=top, posinf=top)
    return float(n[-1]), float(n.mean())


# ---------------------------------------------------------------------------
# Thin flows: the share of a kernel support that a jet fills (its pairs, its cost)
# ---------------------------------------------------------------------------
def slab_fill(thickness: float, reach: float, dim: int) -> float:
    """The mean share of a particle's support (radius ``reach``: support plus skin) inside a slab of
    ``thickness`` that it lies in (a jet of that width between free surfaces, or a wall jet of half
    that thickness on a mirror wall): 1 for a slab much thicker than the support."""
    if not (thickness > 0.0 and reach > 0.0) or not math.isfinite(thickness / reach):
        return 1.0 if thickness > 0.0 else 0.0
    t = thickness / reach
    if t > 50.0:
        return 1.0 - (0.42 if dim == 2 else 0.375) / t  # the mean of the chord fraction for a thick slab
    z = np.linspace(-1.0, 1.0, 801)
    dens = np.sqrt(np.maximum(1.0 - z * z, 0.0)) if dim == 2 else np.maximum(1.0 - z * z, 0.0)
    if dim == 1:
        dens = np.ones_like(z)
    dens = dens / dens.sum()
    u = (np.arange(200) + 0.5) / 200.0 * t  # positions across the slab
    inside = (u[:, None] + z[None, :] > 0.0) & (u[:, None] + z[None, :] < t)
    return float((inside * dens[None, :]).sum(axis=1).mean())


def rod_fill(diameter: float, reach: float) -> float:
    """The mean share of a particle's 3D support (radius ``reach``) inside a circular column of
    ``diameter`` that it lies in (a round jet)."""
    if not (diameter > 0.0 and reach > 0.0) or not math.isfinite(diameter / reach):
        return 1.0 if diameter > 0.0 else 0.0
    rho = 0.5 * diameter / reach
    if rho > 25.0:
        return 1.0 - 0.6 / rho
    g = (np.arange(61) + 0.5) / 61.0 * 2.0 - 1.0
    qx, qy = np.meshgrid(g, g, indexing="ij")
    q2 = qx * qx + qy * qy
    wq = np.where(q2 < 1.0, np.sqrt(np.maximum(1.0 - q2, 0.0)), 0.0).ravel()
    qx, qy = qx.ravel()[wq > 0], qy.ravel()[wq > 0]
    wq = wq[wq > 0] / wq[wq > 0].sum()
    r = np.sqrt((np.arange(40) + 0.5) / 40.0) * rho  # positions over the disc, area-uniform
    inside = (r[:, None] + qx[None, :]) ** 2 + qy[None, :] ** 2 < rho * rho
    return float((inside * wq[None, :]).sum(axis=1).mean())


# ---------------------------------------------------------------------------
# Sampled volumes: refinement levels and ghost bands over a case's fluid pieces
# ---------------------------------------------------------------------------
#: sample points per axis of a fluid piece (at most): the volumes of the bands and zones
SAMPLES = {1: 4096, 2: 256, 3: 40}


def sample_pieces(pieces, dx_min: float, dim: int, frame=None, origin=None):
    """Points (dim, n) and their volumes (n,) on a cell-centred grid over each box ``(lo, hi)`` of
    ``pieces`` (spacing about dx_min, at most :data:`SAMPLES` per axis); ``frame`` (columns: the
    local axes) and ``origin`` place them (a rotated jet)."""
    xs, ws = [], []
    for lo, hi in pieces:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        size = np.maximum(hi - lo, 0.0)
        if not np.all(np.isfinite(size)) or not size.all():
            continue
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            want = np.ceil(size / dx_min)
        counts = np.clip(np.nan_to_num(want, nan=1.0, posinf=SAMPLES[dim]), 1, SAMPLES[dim]).astype(np.int64)
        axes = [lo[k] + size[k] * (np.arange(counts[k]) + 0.5) / counts[k] for k in range(dim)]
        g = np.meshgrid(*axes, indexing="ij")
        x = np.stack([a.ravel() for a in g])
        xs.append(x)
        ws.append(np.full(x.shape[1], float(np.prod(size)) / x.shape[1]))
    if not xs:
        return np.zeros((dim, 0)), np.zeros(0)
    x = np.concatenate(xs, axis=1)
    if frame is not None:
        x = np.asarray(frame, float) @ x
    if origin is not None:
        x = x + np.asarray(origin, float)[:, None]
    return x, np.concatenate(ws)


def refined(cfg, x, w, volume: float) -> dict:
    """HAPR's particles over the fluid sampled at ``x`` (volumes ``w``, scaled to ``volume``):
    level l's particles fill where d_l < (hybrid_width + guard_width) R_l + dx_{l-1}/2 (the
    creation zone: its mothers have daughters), its material ones Z_l less Z_{l+1}; every coarser
    particle stays (guards, dormant mothers). ``{"real", "material", "by_level", "level_volume"}``."""
    from .refinement.zones import Zone, level_distance

    dim = int(cfg.case.dim)
    dx = float(cfg.discretisation.dx)
    scale = volume / float(w.sum()) if w.size and w.sum() > 0 else 0.0
    ref = cfg.refinement
    levels = int(ref.levels)
    zones = [Zone.from_section(z) for z in ref.zones]
    inside, creation, deep = [np.ones(w.size, bool)], [np.ones(w.size, bool)], []
    for lv in range(1, levels + 1):
        d = level_distance(zones, lv, x)
        reach = ghost_band(cfg, lv)
        inside.append(d < 0.0)
        creation.append(d < (ref.hybrid_width + ref.guard_width) * reach + 0.5 * dx / 2 ** (lv - 1))
        deep.append(d < -ref.guard_width * ghost_band(cfg, lv - 1))  # level lv-1's mothers below their guards
    inside.append(np.zeros(w.size, bool))
    deep.append(np.zeros(w.size, bool))
    real = material = dormant = 0.0
    by_level, level_volume = [], []
    for lv in range(levels + 1):
        n_all = per_volume(scale * float(w[creation[lv]].sum()), dx / 2**lv, dim)
        mat = inside[lv] & ~inside[lv + 1]
        n_mat = per_volume(scale * float(w[mat].sum()), dx / 2**lv, dim)
        real += n_all
        material += n_mat
        dormant += per_volume(scale * float(w[creation[lv] & deep[lv]].sum()), dx / 2**lv, dim)
        by_level.append(n_mat)
        level_volume.append(n_all)
    return {"real": real, "material": material, "dormant": dormant, "by_level": tuple(by_level),
            "level_particles": tuple(level_volume)}


def refine_count(cfg, count: Count, x, w, volume: float) -> Count:
    """``count`` (a uniform run's) with the levels of ``cfg.refinement`` over the fluid sampled at
    ``x``, ``w``: the material and mean scaled by the refined over the uniform particles."""
    if cfg.refinement is None or not cfg.refinement.zones:
        return count
    r = refined(cfg, x, w, volume)
    uniform = per_volume(volume, float(cfg.discretisation.dx), int(cfg.case.dim))
    f_mat = r["material"] / uniform if uniform > 0 else 1.0
    f_all = r["real"] / uniform if uniform > 0 else 1.0
    f_dormant = r["dormant"] / uniform if uniform > 0 else 0.0
    mean = count.material if count.mean is None else count.mean
    steps = ()
    if cfg.refinement.time_stepping == "per_level":
        steps = tuple(2**lv for lv in range(len(r["by_level"])))
    ghosts = count.ghosts * f_all
    return Count(material=count.material * f_mat, inlet=count.inlet, ghosts=ghosts,
                 nonmaterial=count.material * (f_all - f_mat), dormant=count.material * f_dormant,
                 mean=mean * (f_all - f_dormant), initial=count.initial,
                 capacity=count.capacity, by_level=tuple(count.material / uniform * b for b in r["by_level"])
                 if uniform > 0 else r["by_level"], level_steps=steps,
                 keys=tuple(dict.fromkeys(count.keys + ("refinement.zones",))), loads=count.loads, fill=count.fill,
                 speed=count.speed)


def within(x, w, distances, band: float) -> float:
    """The volume of the samples within ``band`` of any of ``distances`` (arrays over the samples:
    the distance of each sample to a wall or periodic face, inf where none)."""
    if not distances or not w.size:
        return 0.0
    near = np.zeros(w.size, bool)
    for d in distances:
        near |= np.abs(d) < band
    return float(w[near].sum())


# ---------------------------------------------------------------------------
# The generic fallback: a case file's blocks, inlets, walls and periodic box
# ---------------------------------------------------------------------------
def _wall_distances(cfg, x):
    """The distance of the samples ``x`` to each wall of the case file ([[walls]]): box faces,
    planes, segments, arcs, polylines, spheres, cylinders (a mesh is read only when the case is
    built: left out)."""
    out = []
    for w in cfg.walls:
        if w.shape == "box":
            lo, hi = np.asarray(w.min, float), np.asarray(w.max, float)
            for k in range(lo.size):
                out += [x[k] - lo[k], hi[k] - x[k]]
        elif w.shape == "plane":
            n = np.asarray(w.normal, float)
            out.append((n / np.linalg.norm(n)) @ (x - np.asarray(w.point, float)[:, None]))
        elif w.shape == "segment":
            out.append(_segment_distance(x, w.start, w.end))
        elif w.shape == "polyline":
            for a, b in zip(w.points[:-1], w.points[1:]):
                out.append(_segment_distance(x, a, b))
        elif w.shape in ("arc", "sphere"):
            out.append(np.sqrt(((x - np.asarray(w.center, float)[:, None]) ** 2).sum(axis=0)) - float(w.radius))
        elif w.shape == "cylinder":
            a = np.asarray(w.axis, float) / np.linalg.norm(np.asarray(w.axis, float))
            r = x - np.asarray(w.point, float)[:, None]
            r = r - np.outer(a, a @ r)
            out.append(np.sqrt((r**2).sum(axis=0)) - float(w.radius))
    return out


def _segment_distance(x, a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = b - a
    s = np.clip(t @ (x - a[:, None]) / max(float(t @ t), 1e-300), 0.0, 1.0)
    return np.sqrt(((x - (a[:, None] + t[:, None] * s)) ** 2).sum(axis=0))


def _periodic_distances(cfg, x, lo, hi, axes):
    out = []
    for k, per in enumerate(axes):
        if per:
            out += [x[k] - lo[k], hi[k] - x[k]]
    return out


def ghosts_of(cfg, pieces, material: float, periodic=None) -> float:
    """Ghosts of the fluid ``pieces`` (boxes): its particles within the ghost band of a wall of the
    case file or of a periodic face (``periodic`` = (lo, hi, axes), or the case file's), at the
    fluid's density (``material`` particles over the pieces' volume)."""
    dim = int(cfg.case.dim)
    x, w = sample_pieces(pieces, float(cfg.discretisation.dx), dim)
    vol = float(w.sum())
    if vol <= 0.0:
        return 0.0
    band = ghost_band(cfg)
    dists = _wall_distances(cfg, x)
    if periodic is None and cfg.periodic is not None:
        periodic = (cfg.periodic.min, cfg.periodic.max, cfg.periodic.axes)
    if periodic is not None:
        dists += _periodic_distances(cfg, x, *periodic)
    return material * within(x, w, dists, band) / vol


def _wider(cfg, tank) -> bool:
    """A box tank wider than the fluid blocks in it (a column that will fall: a dam break)."""
    lo, hi = np.asarray(tank.min, float), np.asarray(tank.max, float)
    return any(np.any(np.asarray(b.max, float)[:-1] - np.asarray(b.min, float)[:-1] < 0.99 * (hi - lo)[:-1])
               for b in cfg.fluid_blocks)


def count_generic(cfg) -> Count:
    """The count of a case built from the case file's sections (templates without an
    ``estimate``): the fluid blocks' particles (their lattice counts), the inlets' buffer rows and
    inflow over ``time.t_end`` (up to the volume of the domain or the box tank, where there is
    one), the ghosts of the blocks near the walls and periodic faces, HAPR's zones."""
    dim = int(cfg.case.dim)
    dx = float(cfg.discretisation.dx)
    keys = ["discretisation.dx"]
    pieces = []
    n_blocks = 0.0
    for i, b in enumerate(cfg.fluid_blocks):
        lo, hi = np.asarray(b.min, float), np.asarray(b.max, float)
        n = 1.0
        for k in range(dim):
            n *= max(math.floor((hi[k] - lo[k]) / dx + 0.5), 1.0) if math.isfinite((hi[k] - lo[k]) / dx) else math.inf
        n_blocks += n
        pieces.append((lo, hi))
        keys.append(f"fluid_blocks.{i}")
    inlet = flow = 0.0
    t_end = run_time(cfg)
    for i, s in enumerate(cfg.inlets):
        lo, hi = np.asarray(s.min, float), np.asarray(s.max, float)
        vel = np.asarray(s.velocity, float)
        ax = int(np.flatnonzero(vel)[0]) if vel.any() else 0
        area = float(np.prod(np.delete(hi - lo, ax)))
        inlet += per_volume(float(np.prod(hi - lo)), dx, dim)
        flow += per_volume(area * abs(float(vel[ax])), dx, dim)
        keys.append(f"inlets.{i}")
    container = None
    if cfg.domain is not None:
        container = float(np.prod(np.asarray(cfg.domain.max, float) - np.asarray(cfg.domain.min, float)))
    for w in cfg.walls:
        if w.shape == "box":
            v = float(np.prod(np.asarray(w.max, float) - np.asarray(w.min, float)))
            container = v if container is None else min(container, v)
    steady = math.inf if container is None else max(per_volume(container, dx, dim), n_blocks)
    peak, mean = growth(n_blocks, flow, t_end, steady)
    ghosts = ghosts_of(cfg, pieces, n_blocks) if pieces else 0.0
    if n_blocks > 0.0 and peak > n_blocks:
        ghosts *= peak / n_blocks
    # the flow's speed: the blocks' and inlets' velocities, a fall under gravity over the blocks'
    # height (a dam break's front, 2 sqrt(g H)), the walls' motion
    speeds = [0.0] + [float(np.linalg.norm(b.velocity)) for b in cfg.fluid_blocks]
    speeds += [float(np.linalg.norm(s.velocity)) for s in cfg.inlets]
    g = float(np.linalg.norm(cfg.fluid.gravity)) if cfg.fluid.gravity is not None else 0.0
    if g > 0.0 and pieces:
        tall = max(float(np.max(np.asarray(hi) - np.asarray(lo))) for lo, hi in pieces)
        speeds.append(2.0 * math.sqrt(g * tall) if not all(b.hydrostatic for b in cfg.fluid_blocks)
                      or any(w.shape == "box" and _wider(cfg, w) for w in cfg.walls) else 0.0)
    for w in cfg.walls:
        v = getattr(w, "velocity", None)
        if v is not None:
            speeds.append(float(np.linalg.norm(v)))
    count = Count(material=peak, inlet=inlet, ghosts=ghosts, mean=mean, initial=n_blocks + inlet,
                  capacity=1.5 * (n_blocks + inlet) + 256, keys=tuple(keys),
                  loads=any(getattr(w, "name", None) for w in cfg.walls), speed=max(speeds))
    if cfg.refinement is not None and cfg.refinement.zones and pieces:
        x, w = sample_pieces(pieces, dx / 2**int(cfg.refinement.levels), dim)
        count = refine_count(cfg, count, x, w, float(w.sum()))
    return count


# ---------------------------------------------------------------------------
# Bytes, steps, seconds
# ---------------------------------------------------------------------------
def field_bytes(dim: int) -> tuple[float, float]:
    """(bytes of one particle slot over every field, bytes of the fields filled over the whole
    capacity at allocation: the ghost maps and the parents)."""
    from .particles.arrays import FIELDS

    total = filled = 0.0
    for name, (nc, dt, _) in FIELDS.items():
        b = np.dtype(dt).itemsize * (1 if nc == 0 else dim if nc == 1 else dim * dim)
        total += b
        if name in ("ga", "parent"):
            filled += b
    return total, filled


def work_bytes(dim: int, stages: int, dual: bool = False) -> float:
    """Bytes of one slot of the solver's scratch arrays (:class:`~sphale.particles.work.Work`, and
    dual time's own)."""
    from .particles.work import Work

    wk = Work.allocate(dim, 1, stages)
    if dual:
        from .time.dual import allocate_dual

        allocate_dual(wk, dim, 1)
    total = 0.0
    for name, val in vars(wk).items():
        if name == "pair_buf" or val is None:
            continue
        for arr in (val.values() if isinstance(val, dict) else (val,)):
            if isinstance(arr, np.ndarray):
                total += arr.nbytes
    return total


def list_entries(cfg) -> float:
    """Entries of the half Verlet list per particle: half the particles within the support
    radius plus the skin (the pair loops keep each pair once)."""
    dim = int(cfg.case.dim)
    r = KAPPA * float(cfg.discretisation.h_over_dx) * (1.0 + float(cfg.neighbours.skin))
    ball = math.pi * r * r if dim == 2 else 4.0 / 3.0 * math.pi * power(r, 3) if dim == 3 else 2.0 * r
    return 0.5 * ball


def support_neighbours(cfg) -> float:
    """Neighbours inside the kernel support (50 in 2D, 268 in 3D at h = 2 dx)."""
    dim = int(cfg.case.dim)
    r = KAPPA * float(cfg.discretisation.h_over_dx)
    return math.pi * r * r if dim == 2 else 4.0 / 3.0 * math.pi * power(r, 3)


def _stages(cfg) -> int:
    from .time.explicit import SCHEMES

    return int(SCHEMES["euler" if cfg.time.integrator == "dts" else cfg.time.integrator].stages)


def step_count(cfg, count: Count) -> tuple[float, float, float]:
    """(steps, step cost in explicit RK3 steps of all particles, dt) of a run: dt = time.cfl h_min /
    c0 with h_min the finest level's (per-level stepping: the coarse level's, the finer levels
    sub-cycled), the viscous limit where smaller, ``time.max_steps`` where it comes first."""
    cfl = float(cfg.time.cfl)
    dt = time_step(cfg)
    t_end = float(cfg.time.t_end)
    steps = math.ceil(t_end / dt) if dt > 0 and math.isfinite(t_end / dt) else math.inf
    if cfg.time.max_steps is not None:
        steps = min(steps, int(cfg.time.max_steps))
    cost = _stages(cfg) / 3.0
    if cfg.time.integrator == "dts":
        dual = cfg.dual_time
        evals = float(dual.fixed_iterations) if dual.fixed_iterations else max(DTS_EVALS_PER_CFL * cfl,
                                                                               float(dual.min_iter), 2.0)
        if dual.max_iter is not None:
            evals = min(evals, float(dual.max_iter))
        cost = evals / 3.0
    return float(steps), cost, dt


def machine_memory() -> tuple[float, float]:
    """(total, available) bytes of memory for this process: /proc/meminfo's MemTotal and
    MemAvailable (os.sysconf elsewhere), a cgroup limit where lower."""
    total = avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                total = float(line.split()[1]) * 1024.0
            elif line.startswith("MemAvailable:"):
                avail = float(line.split()[1]) * 1024.0
    except OSError:
        pass
    if total is None:
        try:
            total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
        except (ValueError, OSError, AttributeError):
            total = math.inf
    for p in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(p).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and float(text) < total:
            total = float(text)
    if avail is None or avail > total:
        avail = total
    return total, avail


def calibration_path() -> Path:
    """Where ``sphale bench`` leaves this machine's rates (``SPHALE_CALIBRATION`` overrides):
    ``$XDG_CACHE_HOME/sphale/calibration.json`` (``~/.cache`` by default)."""
    env = os.environ.get("SPHALE_CALIBRATION")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sphale" / "calibration.json"


def rates(threads: int | None = None) -> tuple[dict, float, str]:
    """({dim: particle-steps per second of an RK3 step}, a step's fixed seconds, where they come
    from): the calibration file of ``sphale bench`` (or a test's) when it was measured on this CPU
    (the thread count nearest the run's), else this module's constants."""
    from .machine import cpu_model

    path = calibration_path()
    try:
        data = json.loads(path.read_text())
        if data.get("cpu_model") == cpu_model():
            want = threads or _default_threads()
            out = {}
            for dim in (2, 3):
                rows = [r for r in data.get("rk3", []) if int(r.get("dim", 0)) == dim and r.get("rate", 0) > 0]
                if rows:
                    best = min(rows, key=lambda r: (abs(int(r["threads"]) - want), -int(r["threads"])))
                    out[dim] = float(best["rate"])
            if out:
                step_s = float(data.get("step_s", STEP_S))
                return {**RATE, **out}, step_s, f"the rates measured in {path}"
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        pass
    return dict(RATE), STEP_S, "the calibration constants of sphale.estimate"


def _default_threads() -> int:
    try:
        import numba

        return int(numba.get_num_threads())
    except Exception:  # pragma: no cover
        return os.cpu_count() or 1


def write_calibration(records: list, path: Path | None = None) -> Path | None:
    """Keep the RK3 rates of a ``sphale bench`` run (its records) for :func:`rates`: per dimension
    and thread count the rate of the largest Taylor-Green size measured. None if none."""
    from .machine import cpu_model

    best: dict = {}
    for r in records:
        case = str(r.get("case", ""))
        if not case.endswith("/rk3") or not case.startswith("taylor-green"):
            continue
        key = (int(r["dim"]), int(r["threads"]))
        if key not in best or int(r["n_particles"]) > best[key]["n_particles"]:
            best[key] = {"dim": key[0], "threads": key[1], "n_particles": int(r["n_particles"]),
                         "rate": float(r["particle_steps_per_s"])}
    if not best:
        return None
    path = path or calibration_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"cpu_model": cpu_model(), "rk3": list(best.values())}, indent=1) + "\n")
    except OSError:
        return None
    return path


@dataclass
class Estimate:
    """The size and cost of a run (:func:`estimate`)."""

    count: Count
    dim: int
    bytes: float  # peak memory of the run (each rank's, in a distributed run)
    base_bytes: float
    particle_bytes: float  # per real particle, all included
    steps: float
    dt: float
    wall_s: float
    total_bytes: float  # the machine's
    available_bytes: float
    rate_source: str
    ranks: int = 1
    notes: list = field(default_factory=list)

    @property
    def particles(self) -> float:
        return self.count.real

    def fits(self) -> bool:
        return math.isfinite(self.bytes) and self.bytes <= self.total_bytes

    def long(self) -> bool:
        return not math.isfinite(self.wall_s) or self.wall_s > LONG_RUN_S

    def as_dict(self) -> dict:
        """summary.json's ``estimate``: what was expected before the run (compare with
        ``peak_rss_mb``, ``wall_seconds``, ``n_particles``, ``steps``)."""
        c = self.count
        out = {"particles": _num(c.real), "material": _num(c.material), "inlet": _num(c.inlet),
               "ghosts": _num(c.ghosts), "memory_mb": _num(self.bytes / MB), "steps": _num(self.steps),
               "wall_s": _num(self.wall_s)}
        if c.nonmaterial:
            out["nonmaterial"] = _num(c.nonmaterial)
        if c.by_level:
            out["material_by_level"] = [_num(v) for v in c.by_level]
        return out

    def line(self) -> str:
        """One line: particles, memory, steps, wall time."""
        c = self.count
        parts = f"{count_text(c.material)} fluid"
        if c.by_level and len(c.by_level) > 1:
            parts = "+".join(count_text(v) for v in c.by_level) + " fluid (levels)"
        if c.nonmaterial >= 1:
            parts += f" + {count_text(c.nonmaterial)} guards/hybrids/dormant"
        if c.inlet >= 1:
            parts += f" + {count_text(c.inlet)} inlet"
        parts += f" + {count_text(c.ghosts)} ghosts"
        per = f" per rank ({self.ranks} ranks)" if self.ranks > 1 else ""
        return (f"about {parts}, {bytes_text(self.bytes)}{per} of {bytes_text(self.total_bytes)}, "
                f"{count_text(self.steps)} steps, {wall_text(self.wall_s)}")


def _num(v):
    v = float(v)
    if not math.isfinite(v):
        return None
    return int(round(v)) if abs(v) >= 100 else round(v, 4)


def count_text(v: float) -> str:
    v = float(v)
    if not math.isfinite(v):
        return "more than 1e308"
    if v >= 1e7:
        return f"{v:.2g}"
    return f"{int(round(v)):,}"


def bytes_text(b: float) -> str:
    if not math.isfinite(b):
        return "more than 1e308 bytes"
    for unit, size in (("TB", 2.0**40), ("GB", 2.0**30), ("MB", MB), ("kB", 1024.0)):
        if b >= size or unit == "kB":
            v = b / size
            if v >= 1e6:
                return f"{v:.2g} {unit}"
            return f"{v:.3g} {unit}" if v < 100 else f"{v:,.0f} {unit}"
    return f"{b:.0f} B"  # pragma: no cover


def wall_text(s: float) -> str:
    from .terminal import duration

    if not math.isfinite(s) or s > 1e12:
        return "a wall time beyond reckoning"
    if s > 365 * 86400:
        return f"about {s / (365 * 86400):.2g} years of wall time"
    return f"about {duration(s)} wall"


def data_bytes(cfg, count: Count, stages: int) -> float:
    """The bytes of a run's arrays at its peak (module docstring): per real particle the fields
    (less the ghost-only ones), the scratch arrays, its row of the neighbour list and of the pair
    buffers (and the wall loads' own where the case samples them); per ghost its fields, its
    gradients and its pairs with the reals; the fields filled over the whole capacity; the
    allocator's share of the capacity-sized arrays beyond the particles (:data:`SLACK`)."""
    from .fluxes.sph_ale import flux_columns
    from .reconstruction.gradients import gradient_columns

    dim = int(cfg.case.dim)
    slot, filled = field_bytes(dim)
    ghost_only = 8.0 + 8.0 * dim  # src, gb
    motion = "motion" in (cfg.scheme.corrections or ())
    work = work_bytes(dim, stages, cfg.time.integrator == "dts") - (0.0 if motion else 8.0 * dim)
    cols = max(gradient_columns(dim), flux_columns(dim))
    buffer = BUFFER_ROWS * cols * 8.0
    entries = list_entries(cfg)
    real, ghosts = count.real, count.ghosts
    per_real = (slot - ghost_only) + work + entries * 4.0 + 8.0 + buffer
    if count.loads or cfg.probes or cfg.gauges:
        per_real += work_bytes(dim, 1) + buffer  # the wall loads' scratch arrays and buffers (sphale.loads)
    per_ghost = slot + 8.0 * (dim + dim * dim) + GHOST_ENTRIES * 2.0 * entries * 4.0
    slots = real + ghosts
    initial = count.initial if count.initial is not None else real
    capacity = count.capacity if count.capacity is not None else 1.3 * initial + 64
    if not all(math.isfinite(v) for v in (slots, capacity, per_real, per_ghost)):
        return math.inf
    capacity = max(capacity, 1.25 * slots if capacity < slots else capacity)
    spare = max(capacity - slots, 0.0)
    return real * per_real + ghosts * per_ghost + capacity * filled + SLACK * spare * (slot + work)


def estimate(cfg, ranks: int = 1, threads: int | None = None) -> Estimate:
    """The size and cost of the run of the resolved configuration ``cfg`` (module docstring)."""
    from .cases import get_case_module

    module = get_case_module(cfg.case.template)
    fn = getattr(module, "estimate", None)
    with np.errstate(all="ignore"):
        count = fn(cfg) if fn is not None else count_generic(cfg)
    for name in ("material", "inlet", "ghosts", "nonmaterial", "dormant", "mean", "initial", "capacity"):
        v = getattr(count, name)
        if v is not None and not math.isfinite(v) or v is not None and v < 0.0:  # past the float range: beyond any machine
            setattr(count, name, math.inf)
    if not (count.fill > 0.0 and math.isfinite(count.fill)):
        count.fill = 1.0
    dim = int(cfg.case.dim)
    ranks = max(int(ranks), 1)
    stages = _stages(cfg)
    data = data_bytes(cfg, count, stages)
    base = BASE_BYTES + (PLOT_BYTES if hasattr(module, "plot") else 0.0)
    data /= ranks
    total = base + data
    total_mem, avail = machine_memory()
    steps, cost, dt = step_count(cfg, count)
    table, step_s, source = rates(threads)
    rate = table.get(dim, table[3]) * ranks
    mean = count.mean if count.mean is not None else count.material
    # the mean's inlet particles (a refined count's mean holds its HAPR particles already: refine_count)
    scale = (count.material + count.inlet) / count.material if count.material > 0 else 1.0
    if count.level_steps:  # per-level stepping: level l's particles step 2^l times per coarse step
        frac = [b / count.material if count.material > 0 else 0.0 for b in count.by_level]
        per_step = sum(mean * f * s for f, s in zip(frac, count.level_steps)) + count.inlet \
            + (count.nonmaterial - count.dormant) * HAPR_COST * max(count.level_steps)
        calls = max(count.level_steps)
    else:
        per_step = mean * scale + (count.nonmaterial - count.dormant) * (HAPR_COST - 1.0) * (
            mean / count.material if count.material > 0 else 1.0)
        calls = 1
    if "motion" not in (cfg.scheme.corrections or ()):
        cost *= NO_MOTION_COST
    work = (per_step * count.fill + GHOST_COST * count.ghosts) * cost
    # neighbour rebuilds: a particle at the flow's speed crosses half the skin in 1 / share steps
    speed = count.speed if count.speed is not None else 0.1 * float(cfg.fluid.c0)
    skin = float(cfg.neighbours.skin) * KAPPA * float(cfg.discretisation.h_over_dx) * float(cfg.discretisation.dx)
    share = min(1.0, 2.0 * speed * dt / skin) if skin > 0 and math.isfinite(dt) else 1.0
    work += share * REBUILD_COST * (per_step * count.fill + GHOST_COST * count.ghosts)
    fixed = step_s * calls * max(cost, 1.0 / 3.0)
    wall = (STARTUP_S + (PLOT_S if hasattr(module, "plot") else 0.0) + STARTUP_STEPS * work / rate
            + (steps * (fixed + work / rate) if steps > 0 else 0.0))
    if math.isnan(wall):  # a count past the float range
        wall = math.inf
    per_particle = (total - base) / count.real if count.real > 0 else 0.0
    return Estimate(count=count, dim=dim, bytes=total, base_bytes=base, particle_bytes=per_particle, steps=steps,
                    dt=dt, wall_s=wall, total_bytes=total_mem, available_bytes=avail, rate_source=source,
                    ranks=ranks)


def key_text(keys) -> str:
    return ", ".join(keys)


def check(cfg, est: Estimate | None = None, ranks: int = 1, threads: int | None = None) -> Estimate:
    """The estimate of ``cfg``; a :class:`ConfigError` (naming the keys that set the size and the
    machine's memory) when the run cannot fit in memory."""
    if est is None:
        est = estimate(cfg, ranks, threads)
    if not est.fits():
        c = est.count
        dx = float(cfg.discretisation.dx)
        hint = ""
        if est.base_bytes < est.total_bytes and math.isfinite(c.real) and c.real > 0:
            room = (est.total_bytes * 0.8 - est.base_bytes) / max(est.bytes - est.base_bytes, 1.0)
            if room > 0 and math.isfinite(room):
                grow = room ** (1.0 / est.dim)
                hint = (f"; a spacing of about discretisation.dx = {dx / grow:.3g} m would fit (the count goes as "
                        f"dx^-{est.dim})")
        raise ConfigError(f"bad value for discretisation.dx = {dx!r}: the run cannot fit in memory: {est.line()} "
                          f"(about {bytes_text(est.particle_bytes)} per particle); this machine has "
                          f"{bytes_text(est.total_bytes)} ({bytes_text(est.available_bytes)} available). The size is "
                          f"set by {key_text(c.keys)}{hint}", c.keys[0] if c.keys else "discretisation.dx")
    return est


def describe_estimate(cfg) -> str:
    """``sphale show``'s last lines (TOML comments): the estimate and what ``sphale run`` will do
    with it."""
    est = estimate(cfg)
    lines = ["", "# estimate (before anything is allocated; sphale.estimate): " + est.line(),
             f"#   about {bytes_text(est.particle_bytes)} per particle over a base of {bytes_text(est.base_bytes)}; "
             f"dt = {est.dt:.3g} s; wall time at {est.rate_source}; a first run (Numba's cache empty) also "
             f"compiles: minutes more and about {bytes_text(COMPILE_BYTES)}"]
    if not est.fits():
        lines.append(f"#   it cannot fit in this machine's {bytes_text(est.total_bytes)}: sphale run refuses it "
                     f"(set by {key_text(est.count.keys)})")
    elif est.bytes > est.available_bytes:
        lines.append(f"#   more than the {bytes_text(est.available_bytes)} available now")
    if est.long():
        lines.append("#   more than a day: sphale run asks for --yes (time.accept_long_runs = true in a batch job)")
    return "\n".join(lines) + "\n"


def count_lattice(cfg, counts, keys, periodic=True, speed=None) -> Count:
    """A lattice of ``counts`` particles per axis filling a periodic box (taylor-green, gresho,
    riemann-tube): the images of the particles within the ghost band of each face."""
    dx = float(cfg.discretisation.dx)
    b = ghost_band(cfg) / dx
    n = 1.0
    ext = 1.0
    for c in counts:
        c = float(c)
        n *= c
        ext *= c + 2.0 * min(math.ceil(b - 1e-9), c) if periodic else c
    initial = n
    return Count(material=n, ghosts=ext - n, initial=initial, capacity=1.3 * initial + 64, keys=tuple(keys),
                 speed=speed)


def calibrate(path: Path | None = None, threads: int | None = None, steps: int = 12) -> dict:
    """Measure this machine's rates now (its load included) and write them where :func:`rates`
    reads them: Taylor-Green's RK3 step (the case file's numerics), the median of ``steps`` steps:
    at 36 particles (the step's fixed cost), then at 12,100 in 2D and 10,648 in 3D (the rate of the
    particle-steps beyond it, ghosts at :data:`GHOST_COST`). About 30 s. Returns the calibration."""
    import time

    from .cases import get_case_module
    from .cases.loading import load_case
    from .machine import cpu_model
    from .solver import Solver

    if threads is not None:
        import numba

        numba.set_num_threads(int(threads))
    want = threads or _default_threads()

    def timed(case, n):
        """(cost in particles, median seconds of a step) of Taylor-Green with n particles a side."""
        cfg = load_case(case, {"taylor_green.n": n})
        solver = Solver(cfg, get_case_module(case))
        state = solver.initial_state()
        times = []
        for k in range(steps + 3):
            dt = solver.stable_dt(state)
            t0 = time.perf_counter()
            solver.step(state, dt)
            if k >= 3:
                times.append(time.perf_counter() - t0)
        pa = state.particles
        return pa.n_real + GHOST_COST * pa.n_ghost, float(np.median(times))

    small = timed("taylor-green", 6)  # 36 particles: the step's fixed cost
    points = {"fixed": small}
    rows = []
    for dim, case, n in ((2, "taylor-green", 110), (3, "taylor-green-3d", 22)):
        c1, t1 = timed(case, n)
        points[dim] = (c1, t1)
        rows.append({"dim": dim, "threads": want, "rate": c1 / max(t1 - small[1], 1e-9)})
    data = {"cpu_model": cpu_model(), "step_s": small[1], "rk3": rows, "points": points,
            "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}
    path = Path(path) if path is not None else calibration_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1) + "\n")
    return data
