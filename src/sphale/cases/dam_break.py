r"""Dam break: a water column of width a and height n^2 a released in a tank (2D).

Reference: the surge-front position on the dry bed measured by Martin & Moyce (1952),
Phil. Trans. R. Soc. A 244, 312-324 (doi:10.1098/rsta.1952.0006), for n^2 = 2,
in the dimensionless time T = t sqrt(2 g / a) and front Z = x_front / a
(``dam_break_front.csv`` next to this module). Built on the generic template: one
hydrostatic block against the left wall of a box tank, gravity (0, -9.81),
c0 = 10 sqrt(2 g H).
"""
import csv
import math
from pathlib import Path

import numpy as np

from ..config.schema import F, Section
from ..particles.arrays import FLUID
from . import generic

NAME = "dam-break"
DESCRIPTION = "water column collapsing in a tank: surge front vs Martin & Moyce (1952)"
SECTION = "dam_break"


class DamBreakSection(Section):
    """Template dam-break: a water column collapsing in a tank."""

    column_width: float = F(1.0, "m", "water column width a (the Martin & Moyce front is compared "
                            "for height / width = 2 only)", gt=0)
    column_height: float = F(2.0, "m", "water column height", gt=0)
    tank_width: float = F(4.0, "m", "tank width", gt=0)
    tank_height: float = F(4.0, "m", "tank height", gt=0)


SCHEMA = DamBreakSection

G = 9.81
REFERENCE = Path(__file__).with_name("dam_break_front.csv")


def resolve(cfg):
    d = cfg.dam_break
    dim = cfg.case.dim
    upd = {}
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0 * math.sqrt(2.0 * G * d.column_height)
    if cfg.discretisation.dx is None:
        upd["discretisation.dx"] = d.column_width / 40.0
    if cfg.time.t_end is None:
        upd["time.t_end"] = 3.0 / math.sqrt(2.0 * G / d.column_width)
    if not any(cfg.fluid.gravity):
        upd["fluid.gravity"] = [0.0, -G] if dim == 2 else [0.0, 0.0, -G]
    if not cfg.fluid_blocks:
        upd["fluid_blocks"] = [{"shape": "box", "min": [0.0] * dim,
                                "max": [d.column_width] + [d.column_width] * (dim - 2) + [d.column_height],
                                "hydrostatic": True}]
    if not cfg.walls:
        upd["walls"] = [{"shape": "box", "min": [0.0] * dim,
                         "max": [d.tank_width] + [d.column_width] * (dim - 2) + [d.tank_height]}]
    return generic.resolve(cfg.with_updates(upd))


make_particles = generic.make_particles
estimate = generic.estimate
boundaries = generic.boundaries


def read_reference():
    rows = [r for r in csv.reader(open(REFERENCE)) if r and not r[0].startswith("#")]
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    return data[:, 0], data[:, 1]


def front(pa, dx, allreduce=None):
    """Front position: the largest x of the fluid particles on the bed (lowest 3 particle layers).

    ``allreduce(value, op)``: over the ranks of a distributed run (``Solver.allreduce``)."""
    n = pa.n_real
    fluid = pa.kind[:n] == FLUID
    x = pa.x[0, :n][fluid]
    y = pa.x[-1, :n][fluid]
    y_bed = float(y.min(initial=np.inf))
    if allreduce is not None:
        y_bed = allreduce(y_bed, "min")
    x_front = float(x[y < y_bed + 3.0 * dx].max(initial=-np.inf))
    if allreduce is not None:
        x_front = allreduce(x_front, "max")
    return x_front if np.isfinite(x_front) else float("nan")


#: the files write_outputs makes (a new run in the same folder removes them first)
OUTPUTS = ("front.csv", "front.png")


def init_case_state(state, solver):
    return {"front_t": np.zeros(0), "front_x": np.zeros(0)}


def on_step(state, solver):
    # record about 200 points over the run
    cs = state.case_state
    t_end = solver.cfg.time.t_end
    if cs["front_t"].size and state.t - cs["front_t"][-1] < t_end / 200.0:
        return
    cs["front_t"] = np.append(cs["front_t"], state.t)
    cs["front_x"] = np.append(cs["front_x"], front(state.particles, float(solver.cfg.discretisation.dx),
                                                   solver.allreduce))


def _dimensionless(state, solver):
    a = solver.cfg.dam_break.column_width
    cs = state.case_state
    return cs["front_t"] * math.sqrt(2.0 * G / a), cs["front_x"] / a


#: the column's aspect ratio n^2 = height / width of the Martin & Moyce (1952) series we compare with
REFERENCE_N2 = 2.0


def has_reference(cfg) -> bool:
    """The measured front is for n^2 = 2: other columns get no reference values."""
    d = cfg.dam_break
    return abs(d.column_height / d.column_width - REFERENCE_N2) <= 1e-6 * REFERENCE_N2


def notes(cfg) -> list[str]:
    if has_reference(cfg):
        return []
    d = cfg.dam_break
    return [f"the Martin & Moyce (1952) front is for a column of n^2 = height/width = {REFERENCE_N2:g}; this one "
            f"has n^2 = {d.column_height / d.column_width:.4g}: the front is recorded, with no reference"]


def summary(state, solver):
    tt, zz = _dimensionless(state, solver)
    out = generic.summary(state, solver)
    ref = read_reference() if has_reference(solver.cfg) else None
    for t_probe in (1.0, 1.5, 2.0, 2.5):
        if tt.size and tt[-1] >= t_probe:
            out[f"front_Z_at_T{t_probe}"] = float(np.interp(t_probe, tt, zz))
            if ref is not None:
                out[f"front_Z_ref_at_T{t_probe}"] = float(np.interp(t_probe, *ref))
    return out


def live_metric(state, solver):
    a = solver.cfg.dam_break.column_width
    return ("front/a", front(state.particles, float(solver.cfg.discretisation.dx)) / a)


def write_outputs(state, solver, out_dir):
    tt, zz = _dimensionless(state, solver)
    with open(Path(out_dir) / "front.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["T", "Z"])
        for row in zip(tt, zz):
            wr.writerow([f"{v:.6g}" for v in row])
    plot(out_dir, reference=has_reference(solver.cfg))


def plot(out_dir, reference=None):
    """front.png: surge front against Martin & Moyce (1952) (for a column of n^2 = 2 only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(out_dir) / "front.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is written when the run ends: this run has not finished "
                                f"(sphale resume {out_dir})")
    if reference is None:
        from .loading import config_from_toml

        reference = has_reference(config_from_toml((Path(out_dir) / "config.toml").read_text()))
    data = np.genfromtxt(path, delimiter=",", names=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(np.atleast_1d(data["T"]), np.atleast_1d(data["Z"]), label="sphale")
    if reference:
        t_ref, z_ref = read_reference()
        ax.plot(t_ref, z_ref, "ko", mfc="none", label="Martin & Moyce (1952)")
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = front / a")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(Path(out_dir) / "front.png", dpi=120)
    plt.close(fig)
