r"""What a run measures for any case: history.csv, probes.csv ([[probes]]) and gauges.csv
([[gauges]]), sampled every ``output.probe_every`` seconds of simulated time (unset: every step).

**history.csv** (every case): ``t``, ``kinetic_energy`` :math:`\sum_i \tfrac12 m_i |v_i|^2`,
``max_speed`` :math:`\max_i |v_i|`, ``n_particles`` and ``mass`` :math:`\sum_i m_i`, over the
material particles (those of summary.json's ``n_particles``: HAPR's guards, hybrids and dormant
mothers left out, the inlet buffers in), and ``wall_crossings``: the fluid particles the walls'
safety net has put back from behind a wall since the start (summary.json's ``wall_crossings``;
0 all along in a healthy run).

**wall_crossings.csv** (a case with walls): one row per particle the safety net put back, ``t``,
``wall`` (the wall's number: plane and segment walls first, in the order of the case, then the
curved ones), ``kind`` (0 fluid, 1 HAPR guard, 2 dormant mother), ``depth`` (how far behind the
wall it was, m), ``x``, ``y`` (``z``): where it was. At most ``MAX_CROSSING_ROWS`` rows a run
(and 256 a wall a step); summary.json's ``wall_crossings_by_wall`` counts the rows per wall
(by name where the wall has one).

**probes.csv**: ``t``, then ``NAME_p``, ``NAME_vx``, ``NAME_vy`` (``NAME_vz`` in 3D) per probe,
the kernel-Shepard interpolation of the material fluid particles (all refinement levels),

.. math:: \phi(x_k) = \frac{\sum_j \omega_j \phi_j W(x_k - x_j, h_j)}{\sum_j \omega_j W(x_k - x_j, h_j)},

NaN where no fluid particle is within a support radius (counted: a run with such samples ends
with a warning). In a periodic box the sums run over the periodic images of the point too
(the fluid continues across the box's faces): numerators and denominators are summed over the
point shifted by -L, 0, +L along each periodic axis.

**gauges.csv**: ``t``, then ``NAME_level`` per gauge: the free-surface position along the
segment, in metres from ``start``. The Shepard sum :math:`S(x) = \sum_j \omega_j W(x - x_j, h_j)`
(the kernel-weighted fluid fraction: 1 in the fluid, 1/2 on a flat free surface, 0 in the air)
is sampled at points every dx/4 (of the finest level) along the segment; the level is the last
point from ``start`` where S > 1/2, interpolated linearly to where S crosses 1/2 before the next
point. No such point: 0 (dry); the end point itself above 1/2: the segment's length (submerged:
counted, and the run warns). A solid wall at ``start`` does not matter (S = 1/2 there, above it
inside the fluid): the rule looks for the last crossing, not the first.

**forces.csv** (a case with named wall groups, ``[[walls]] name``): ``t``, then ``NAME_fx``,
``NAME_fy``, ``NAME_torque`` per group: the force (N per m of span) and the torque about the
group's ``torque_point`` (N m per m) that the fluid exerts on it (:mod:`sphale.loads`); in 3D
``NAME_fx``, ``NAME_fy``, ``NAME_fz`` (N) and the torque vector ``NAME_tx``, ``NAME_ty``,
``NAME_tz`` (N m).

The rows are kept in memory and appended to the files at each checkpoint (and at the end of
the run, or at a blow-up); a checkpoint stores how many rows each file had, and a resumed run cuts the files back to those
rows before it continues, so the files have neither duplicated nor missing rows and are byte
for byte those of a run that never stopped. The sampling only reads the state.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._numba import njit
from .boundaries import numbered_walls
from .boundaries.sampling import sample_points, shepard_over_ranks
from .io.tables import append_rows, format_row, start_table, truncate_rows
from .kernels import KERNEL_NAMES
from .loads import force_columns, wall_groups, wall_loads
from .refinement.hapr import material_mask

HISTORY_FILE = "history.csv"
PROBES_FILE = "probes.csv"
GAUGES_FILE = "gauges.csv"
FORCES_FILE = "forces.csv"
CROSSINGS_FILE = "wall_crossings.csv"
FILES = (HISTORY_FILE, PROBES_FILE, GAUGES_FILE, FORCES_FILE, CROSSINGS_FILE)
HISTORY_COLUMNS = ["t", "kinetic_energy", "max_speed", "n_particles", "mass", "wall_crossings"]

#: rows wall_crossings.csv takes at most in one run (a leaking run's sample of where)
MAX_CROSSING_ROWS = 100_000

#: Shepard sum above which a gauge point counts as inside the fluid (1/2 on a flat surface)
WET = 0.5
_EPS = 1e-9


@njit
def _history_sums(n, mask, m, v):
    """Kinetic energy, maximum speed, count and mass of the particles ``mask`` selects.

    Serial on purpose: the sums then do not depend on the thread count, and a run resumed
    with other ``--threads`` writes the same rows."""
    dim = v.shape[0]
    ke = 0.0
    v2max = 0.0
    mass = 0.0
    count = 0
    for i in range(n):
        if not mask[i]:
            continue
        v2 = 0.0
        for a in range(dim):
            v2 += v[a, i] * v[a, i]
        ke += 0.5 * m[i] * v2
        mass += m[i]
        count += 1
        if v2 > v2max:
            v2max = v2
    return ke, math.sqrt(v2max), count, mass


def gauge_level(s, frac) -> tuple[float, int]:
    """The level (m from start) of one gauge from its Shepard sums ``frac`` at the distances ``s``
    (module docstring), and 0 (surface found), 1 (dry) or 2 (submerged to its end)."""
    wet = np.flatnonzero(frac > WET)
    if wet.size == 0:
        return 0.0, 1
    i = int(wet[-1])
    if i == s.size - 1:
        return float(s[-1]), 2
    f0, f1 = float(frac[i]), float(frac[i + 1])
    return float(s[i] + (f0 - WET) / (f0 - f1) * (s[i + 1] - s[i])), 0


class Measurements:
    """The sampling of one run (module docstring): what is due, the rows, the files."""

    def __init__(self, cfg, solver):
        dim = int(cfg.case.dim)
        self.dim = dim
        self.every = cfg.output.probe_every
        self.kid = int(getattr(solver, "kid", KERNEL_NAMES[cfg.discretisation.kernel]))
        self._material = getattr(solver, "material", None)
        self.probe_names = [p.name for p in cfg.probes]
        self.gauge_names = [g.name for g in cfg.gauges]
        pts = [np.asarray(p.point, float).reshape(dim, 1) for p in cfg.probes]
        levels = int(cfg.refinement.levels) if cfg.refinement is not None else 0
        ds = float(cfg.discretisation.dx) / 2**levels / 4.0
        self.gauge_s = []
        for g in cfg.gauges:
            a, b = np.asarray(g.start, float), np.asarray(g.end, float)
            length = float(np.linalg.norm(b - a))
            s = np.linspace(0.0, length, max(int(math.ceil(length / ds)), 2) + 1)
            self.gauge_s.append(s)
            pts.append(a[:, None] + (b - a)[:, None] * (s / length)[None, :])
        self.points = np.concatenate(pts, axis=1) if pts else np.zeros((dim, 0))
        # periodic images of the points: shifts (dim, n_image), the unshifted one first
        # (the case's periodic box: [periodic] or a template's own, e.g. taylor-green)
        shifts = [np.zeros(dim)]
        periodic = getattr(getattr(solver, "bnd", None), "periodic", None)
        if periodic is not None:
            for a, per in enumerate(periodic.axes):
                if per:
                    e = np.zeros(dim)
                    e[a] = float(periodic.length[a])
                    shifts = [s + k * e for s in shifts for k in (0.0, -1.0, 1.0)]
        self.shifts = np.array(shifts).T
        comps = ("vx", "vy", "vz")[:dim]
        self.columns = {HISTORY_FILE: list(HISTORY_COLUMNS)}
        if self.probe_names:
            self.columns[PROBES_FILE] = ["t"] + [f"{n}_{c}" for n in self.probe_names for c in ("p",) + comps]
        if self.gauge_names:
            self.columns[GAUGES_FILE] = ["t"] + [f"{n}_level" for n in self.gauge_names]
        bnd = getattr(solver, "bnd", None)
        self.wall_groups = wall_groups(bnd, dim) if bnd is not None else []
        self._solver = solver
        # a distributed run: each rank sums its own particles, the sums are reduced over the ranks
        self._reduce = solver.allreduce if getattr(solver, "comm", None) is not None else None
        if self.wall_groups:
            self.columns[FORCES_FILE] = ["t"] + force_columns(self.wall_groups, dim)
        walls = numbered_walls(bnd) if bnd is not None else []
        if walls:
            self.columns[CROSSINGS_FILE] = ["t", "wall", "kind", "depth"] + ["x", "y", "z"][:dim]
            solver.crossing_events = []  # the solver records put-backs from now on
        # wall number -> its label in summary.json (its name, else "wall K")
        self.wall_labels = [getattr(wl, "name", None) or f"wall {k}" for k, wl in enumerate(walls)]
        self.crossings_by_wall = [0] * len(walls)
        self.pending = {f: [] for f in self.columns}
        # stored in checkpoints (state()/load())
        self.written = {f: 0 for f in self.columns}
        self.k = 0  # next sample at k * every
        self.last_t = None
        self.samples = 0
        self.probe_dry = [0] * len(self.probe_names)
        self.gauge_dry = [0] * len(self.gauge_names)
        self.gauge_full = [0] * len(self.gauge_names)

    # -- cadence ----------------------------------------------------------------
    def due(self, t: float, t_end: float) -> bool:
        if self.last_t is not None and t == self.last_t:
            return False
        return self.every is None or t >= (self.k - _EPS) * self.every or t >= t_end

    def sample(self, state) -> None:
        """One row of each file from the state at ``state.t`` (the state is only read)."""
        self.collect()
        pa = state.particles
        n = pa.n_real
        t = float(state.t)
        mat = self._material(pa) if self._material is not None else material_mask(pa, inlet=True)
        ke, vmax, count, mass = _history_sums(n, np.ascontiguousarray(mat), pa.m, pa.v)
        if self._reduce is not None:
            ke, count, mass = self._reduce(np.array([ke, count, mass]))
            vmax = self._reduce(vmax, "max")
        crossings = int(state.counters.get("wall_crossings", 0))  # (summed over the ranks each step)
        self.pending[HISTORY_FILE].append(format_row([t, ke, vmax, int(count), mass, crossings]))
        if self.points.shape[1]:
            p, v, frac = self._sample_fluid(pa)
            np_ = len(self.probe_names)
            if np_:
                row = [t]
                for k in range(np_):
                    row += [p[k]] + [v[a, k] for a in range(self.dim)]
                    self.probe_dry[k] += int(not frac[k] > 0.0)
                self.pending[PROBES_FILE].append(format_row(row))
            if self.gauge_names:
                row = [t]
                start = np_
                for k, s in enumerate(self.gauge_s):
                    level, flag = gauge_level(s, frac[start: start + s.size])
                    start += s.size
                    row.append(level)
                    self.gauge_dry[k] += int(flag == 1)
                    self.gauge_full[k] += int(flag == 2)
                self.pending[GAUGES_FILE].append(format_row(row))
        if self.wall_groups:
            loads = wall_loads(state, self._solver, self.wall_groups)
            self.pending[FORCES_FILE].append(format_row([t] + [float(v) for v in loads.ravel()]))
        self.samples += 1
        self.last_t = t
        if self.every is not None:
            self.k = int(math.floor(t / self.every + _EPS)) + 1

    def collect(self, collective: bool = True) -> None:
        """The safety net's put-backs since the last call (``solver.crossing_events``) as rows of
        wall_crossings.csv, in time order; a distributed run gathers every rank's on the writing
        rank (``collective``: every rank calls; else this rank's only, as at a blow-up)."""
        events = getattr(self._solver, "crossing_events", None)
        if events is None or CROSSINGS_FILE not in self.columns:
            return
        rows = np.concatenate(events) if events else np.zeros((0, 4 + self.dim))
        events.clear()
        comm = getattr(self._solver, "comm", None)
        if comm is not None and collective:
            parts = comm.gather(rows)
            if parts is None:
                return
            rows = np.concatenate(parts)
        if not rows.shape[0]:
            return
        rows = rows[np.argsort(rows[:, 0], kind="stable")]
        for k in rows[:, 1].astype(np.int64):
            self.crossings_by_wall[k] += 1
        room = MAX_CROSSING_ROWS - self.written[CROSSINGS_FILE] - len(self.pending[CROSSINGS_FILE])
        self.pending[CROSSINGS_FILE] += [format_row([r[0], int(r[1]), int(r[2])] + list(r[3:])) for r in rows[:max(room, 0)]]

    def _sample_fluid(self, pa):
        """Shepard p, v and sum S at the points from the material fluid particles (all levels),
        summed over the points' periodic images."""
        fluid = np.flatnonzero(material_mask(pa))
        n_pt, n_im = self.points.shape[1], self.shifts.shape[1]
        if not fluid.size and self._reduce is None:
            return np.full(n_pt, np.nan), np.full(self.points.shape, np.nan), np.zeros(n_pt)
        if n_im == 1:
            return self._points(self.points, pa, fluid)
        pts = (self.points[:, :, None] + self.shifts[:, None, :]).reshape(self.dim, n_pt * n_im)
        p_i, v_i, s_i = self._points(pts, pa, fluid)
        s_i = s_i.reshape(n_pt, n_im)
        wet = s_i > 0.0
        frac = s_i.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            p = np.where(wet, p_i.reshape(n_pt, n_im) * s_i, 0.0).sum(axis=1) / frac
            v = np.where(wet[None], v_i.reshape(self.dim, n_pt, n_im) * s_i[None], 0.0).sum(axis=2) / frac[None]
        return p, v, frac

    def _points(self, pts, pa, fluid):
        """Shepard p, v and S at the points; in a distributed run from the sums of all ranks:
        sum_j w_j phi_j W_j (= phi S) and S = sum_j w_j W_j, each summed over the ranks."""
        if self._reduce is None:
            return sample_points(pts, pa.x, pa.w, pa.h, pa.p, pa.v, fluid, self.kid)
        n = pts.shape[1]
        if fluid.size:
            p, v, s = sample_points(pts, pa.x, pa.w, pa.h, pa.p, pa.v, fluid, self.kid)
        else:
            p, v, s = np.zeros(n), np.zeros((self.dim, n)), np.zeros(n)
        (p, v), s = shepard_over_ranks([p, v], s, self._reduce)
        return p, v, s

    # -- files --------------------------------------------------------------------
    def start(self, out_dir, fresh: bool) -> None:
        """New files with their headers, or (resuming) the files cut back to the checkpoint's rows."""
        out_dir = Path(out_dir)
        for f, cols in self.columns.items():
            if fresh:
                start_table(out_dir / f, cols)
                self.written[f] = 0
            else:
                self.written[f] = truncate_rows(out_dir / f, cols, self.written.get(f, 0))

    def flush(self, out_dir) -> None:
        """Append the rows sampled since the last flush."""
        out_dir = Path(out_dir)
        for f, lines in self.pending.items():
            if lines:
                append_rows(out_dir / f, lines)
                self.written[f] += len(lines)
                lines.clear()

    # -- checkpoint state ---------------------------------------------------------------
    def state(self) -> dict:
        return {"k": self.k, "every": self.every, "last_t": self.last_t, "written": dict(self.written),
                "samples": self.samples, "probe_dry": list(self.probe_dry), "gauge_dry": list(self.gauge_dry),
                "gauge_full": list(self.gauge_full), "crossings_by_wall": list(self.crossings_by_wall)}

    def load(self, d: dict | None, t: float) -> None:
        """The state a checkpoint stored (none in checkpoints older than the measurements: the
        files then start again from the checkpoint's time)."""
        if not d:
            self.k = 0 if self.every is None else int(math.floor(t / self.every + _EPS)) + 1
            self.last_t = t
            return
        self.last_t = d.get("last_t")
        self.samples = int(d.get("samples", 0))
        self.written.update({f: int(v) for f, v in d.get("written", {}).items() if f in self.written})
        for name in ("probe_dry", "gauge_dry", "gauge_full", "crossings_by_wall"):
            old = d.get(name, [])
            if len(old) == len(getattr(self, name)):
                setattr(self, name, [int(v) for v in old])
        if d.get("every") == self.every:
            self.k = int(d.get("k", 0))
        elif self.every is not None:  # output.probe_every changed on resume: the new cadence from now
            self.k = int(math.floor(t / self.every + _EPS)) + 1

    # -- report ---------------------------------------------------------------------------
    def summary(self) -> dict:
        """summary.json's fields from the samples: ``wall_crossings_by_wall`` (put-backs of any
        kind per wall label, walls with none left out; only when there were some)."""
        by = {}
        for label, count in zip(self.wall_labels, self.crossings_by_wall):
            if count:
                by[label] = by.get(label, 0) + count
        return {"wall_crossings_by_wall": by} if by else {}

    def warnings(self) -> list[str]:
        """What the samples say a user must know (summary.json ``warnings``)."""
        out = []
        for name, dry in zip(self.probe_names, self.probe_dry):
            if dry and dry == self.samples:
                out.append(f"probe '{name}' was never wet: no fluid in reach in any of its {self.samples} samples "
                           "(its columns of probes.csv are all NaN): move it into the flow")
            elif dry:
                out.append(f"probe '{name}' had no fluid in reach in {dry} of {self.samples} samples "
                           f"(NaN in probes.csv there)")
        for name, dry, full in zip(self.gauge_names, self.gauge_dry, self.gauge_full):
            if full:
                out.append(f"gauge '{name}' was submerged to its end in {full} of {self.samples} samples "
                           "(level = its length there): move its end above the surface")
            if dry == self.samples and self.samples:
                out.append(f"gauge '{name}' found no fluid along its segment in any of {self.samples} samples "
                           "(level 0)")
        return out
