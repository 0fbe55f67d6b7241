"""Helpers shared by the case modules: lattices of particles and initial states."""
import numpy as np

from ..particles.arrays import FLUID, ParticleArrays
from ..physics.eos import tait_rho_array


def lattice(lo, hi, dx):
    """Cell-centred Cartesian lattice filling the box [lo, hi]: (dim, n) positions."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    axes = [lo[k] + dx * (np.arange(max(int(round((hi[k] - lo[k]) / dx)), 1)) + 0.5) for k in range(lo.size)]
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids])


def particles_from_pressure(cfg, x, v, p, kind=FLUID, capacity=None) -> ParticleArrays:
    """Real particles at positions x with velocity v and pressure p (density from the EOS)."""
    dim = x.shape[0]
    dx = float(cfg.discretisation.dx)
    fl = cfg.fluid
    rho = tait_rho_array(p, float(fl.rho0), float(fl.c0), float(fl.gamma), float(fl.p0))
    n = x.shape[1]
    pa = ParticleArrays.empty(dim, capacity or int(1.3 * n) + 64)
    pa.add(x, v, dx**dim, rho, p, float(cfg.discretisation.h_over_dx) * dx, kind=kind)
    return pa


def read_profile_csv(path):
    """A case profile CSV (a header line, the column names, the rows): (header, {name: column})."""
    with open(path) as f:
        head = f.readline()
        names = f.readline().strip().split(",")
        data = np.loadtxt(f, delimiter=",", ndmin=2)
    return head, {c: data[:, k] for k, c in enumerate(names)}
