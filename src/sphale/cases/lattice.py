"""Helpers shared by the case modules: lattices of particles and initial states."""
import numpy as np

from ..config.schema import ConfigError
from ..particles.arrays import FLUID, ParticleArrays
from ..physics.eos import tait_rho_array


def lattice(lo, hi, dx):
    """Cell-centred Cartesian lattice filling the box [lo, hi]: (dim, n) positions."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    counts = [max(int(round((hi[k] - lo[k]) / dx)), 1) for k in range(lo.size)]
    return cell_lattice(lo, counts, [dx] * lo.size)


def cell_lattice(lo, counts, spacing):
    """The cell centres lo_k + s_k (i + 1/2), i < n_k, of a Cartesian lattice with a count and a
    spacing per axis: (dim, n) positions."""
    axes = [lo[k] + spacing[k] * (np.arange(counts[k]) + 0.5) for k in range(len(counts))]
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids])


#: how far side/dx may be from a whole number (relative) for an explicit dx to be accepted
WHOLE_TOL = 1e-6


def lattice_count(cfg, length, n, n_key, default):
    r"""Particles along a side of ``length``: the one rule of the lattice templates.

    The resolution is given by either ``discretisation.dx`` or the template's count ``n``
    (the key ``n_key``, e.g. ``taylor_green.n``):

    * neither: ``n = default``;
    * ``n`` only: that ``n``;
    * ``dx`` only: :math:`n = L/\Delta x`, which must be a whole number within
      ``WHOLE_TOL`` relative (the lattice must tile the periodic box), else a ConfigError;
    * both: they must agree (:math:`n = L/\Delta x` as above), else a ConfigError naming both.

    The caller then sets ``discretisation.dx = length / n``, so that a resolved configuration
    (``sphale show``, a run's config.toml) holds both, consistent, and loads again.
    """
    dx = cfg.discretisation.dx
    if dx is None:
        return default if n is None else int(n)
    ratio = length / dx
    whole = round(ratio)
    if abs(ratio - whole) > WHOLE_TOL * ratio or whole < 2:
        raise ConfigError(f"bad value for discretisation.dx = {dx!r}: {length!r} / dx = {ratio:.9g} "
                          f"must be a whole number of particles (at least 2) for template "
                          f"'{cfg.case.template}'; use dx = {length!r}/N, or set {n_key} instead",
                          "discretisation.dx")
    if n is not None and int(n) != whole:
        raise ConfigError(f"discretisation.dx = {dx!r} and {n_key} = {n} disagree ({length!r} / dx = "
                          f"{whole}): give only one of them (unset the other with --set KEY=none)",
                          "discretisation.dx")
    return whole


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
