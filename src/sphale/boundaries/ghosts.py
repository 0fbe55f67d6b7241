r"""Ghost particles: periodic images and mirror walls.

Each ghost g is an affine image of a real particle s = src[g]:

.. math:: x_g = A_g x_s + b_g,\quad v_g = A_g v_s,\quad
          \nabla\rho_g = A_g \nabla\rho_s,\quad \nabla v_g = A_g (\nabla v_s) A_g^T

with A_g = I for a periodic image and a reflection ``I - 2 n n^T`` for a mirror
wall. Images of images give the corners of boxes (both periodic and walled).
A mirror ghost under gravity carries the hydrostatic offset
:math:`p_g = p_s + \rho_s\, g\cdot(x_g - x_s)`, so that a still fluid stays still.

For the viscous term (``fluxes/viscous.py``) a ghost carries the velocity
:math:`v^\nu_g = B_g v_s`, with B_g composed as A_g but with ``-I`` in place of the
reflection for a no-slip wall (a wall at rest: tangential and normal velocity reversed, so
that v interpolates to 0 on the wall); B_g = A_g where every wall on the way is free-slip.

Which particles get ghosts is decided from ``x_ref`` (positions at the last
neighbour build), which makes the ghost set, like the neighbour list, a
deterministic function of the stored state.
"""
from __future__ import annotations

import numpy as np

from .._numba import pnjit, prange
from ..particles.arrays import DORMANT, GHOST_PERIODIC, GHOST_WALL, INLET
from ..physics.eos import tait_c, tait_rho


class PeriodicTooShort(ValueError):
    """A periodic box shorter than the ghost band: one image per side would truncate supports."""


def make_ghosts(pa, bnd, r_g, t=0.0, info=None):
    """(Re)build the ghost block ``[n_real, n_real + n_ghost)`` of ``pa``.

    Selection uses ``x_ref``; the ghost ``x_ref`` is the image of the source ``x_ref``.
    ``r_g``: the ghost band (support radius plus skin), one value or one per real particle
    (refined levels have narrower bands). Dormant particles get no ghost.

    Returns the viscous velocity matrices B_g of the ghosts, ``(dim, dim, n_ghost)``, when a
    wall is no-slip (module docstring), else None (the viscous term then reads ``v``).

    Curved wall groups (``bnd.curved``, :mod:`.curved`) come last: one local mirror per real
    particle or periodic image within the band (not of other walls' mirrors), the body at its
    pose at time ``t``. ``info`` (a dict), if given, receives ``wall`` (per ghost: the index of
    the wall that made its last reflection, ``len(bnd.walls) + j`` for curved group j, -1 for a
    periodic image), ``curved`` (per curved group: (j, first ghost, end, A_0, b_0), the maps of
    the mirrored entries, for :func:`.curved.refresh_local_mirrors`) and ``gu`` (the ghosts'
    wall-velocity offsets, zero but for moving curved walls).
    """
    dim = pa.dim
    n = pa.n_real
    rad = np.broadcast_to(np.asarray(r_g, float), (n,))
    r_max = float(rad.max(initial=0.0))
    src = np.flatnonzero(pa.kind[:n] != DORMANT) if (pa.kind[:n] == DORMANT).any() else np.arange(n)
    n = src.size  # entries before this index are the reals themselves
    pos = pa.x_ref[:, src].copy()
    a_mat = np.broadcast_to(np.eye(dim)[:, :, None], (dim, dim, n)).copy()
    b_vec = np.zeros((dim, n))
    is_wall = np.zeros(n, dtype=bool)
    no_slip = any(getattr(wl, "no_slip", False) for wl in bnd.walls)
    v_mat = a_mat.copy() if no_slip else None
    wall_of = np.full(n, -1, dtype=np.int64)
    n_first = n
    n = pa.n_real

    def append(sel, a_new, b_new, pos_new, wall, v_new=None, which=None):
        nonlocal src, pos, a_mat, b_vec, is_wall, v_mat, wall_of
        wall_of = np.concatenate([wall_of, wall_of[sel] if which is None else np.full(sel.size, which)])
        if v_mat is not None:
            v_mat = np.concatenate([v_mat, a_new if v_new is None else v_new], axis=2)
        src = np.concatenate([src, src[sel]])
        pos = np.concatenate([pos, pos_new], axis=1)
        a_mat = np.concatenate([a_mat, a_new], axis=2)
        b_vec = np.concatenate([b_vec, b_new], axis=1)
        is_wall = np.concatenate([is_wall, wall])

    if bnd.periodic is not None:
        lo, hi, length = bnd.periodic.lo, bnd.periodic.hi, bnd.periodic.length
        for k, per in enumerate(bnd.periodic.axes):
            if not per:
                continue
            if length[k] < r_max:
                # one image per side would leave kernel supports truncated
                raise PeriodicTooShort(f"periodic box too short along axis {k}: length {length[k]:.4g} m is below "
                                       f"the ghost band {r_max:.4g} m (support radius plus skin); make the box "
                                       "longer, dx smaller or discretisation.h_over_dx smaller")
            r_e = rad[src]
            for side, shift in ((pos[k] < lo[k] + r_e, length[k]), (pos[k] > hi[k] - r_e, -length[k])):
                sel = np.flatnonzero(side)
                shift_vec = np.zeros((dim, 1))
                shift_vec[k] = shift
                append(sel, a_mat[:, :, sel], b_vec[:, sel] + shift_vec, pos[:, sel] + shift_vec, is_wall[sel],
                       None if v_mat is None else v_mat[:, :, sel])

    for wall_k, wall in enumerate(bnd.walls):
        d = wall.signed_distance(pos)
        r_e = rad[src]
        sel = np.flatnonzero((d >= 0.0) & (d < r_e) & wall.covers(pos, r_e))
        nrm = wall.normal
        refl = np.eye(dim) - 2.0 * np.outer(nrm, nrm)
        off = 2.0 * np.dot(wall.point, nrm) * nrm
        a_new = np.einsum("ab,bcn->acn", refl, a_mat[:, :, sel])
        b_new = refl @ b_vec[:, sel] + off[:, None]
        pos_new = refl @ pos[:, sel] + off[:, None]
        v_new = None
        if v_mat is not None:
            v_new = -v_mat[:, :, sel] if wall.no_slip else np.einsum("ab,bcn->acn", refl, v_mat[:, :, sel])
        append(sel, a_new, b_new, pos_new, np.ones(sel.size, dtype=bool), v_new, which=wall_k)

    curved = []
    curved_walls = list(getattr(bnd, "curved", ()))
    for j, cw in enumerate(curved_walls):
        # reals and periodic images; a 3D surface also the plane walls' ghosts and, a mesh's patch,
        # those of its patches before it (the images at an inside corner, as box walls make them:
        # boundaries/surfaces.py)
        cand = ~is_wall
        grp = getattr(cw, "group", None)  # (a 3D surface has one: -1 but for a mesh's patches)
        if grp is not None:
            same = [len(bnd.walls) + i for i in range(j) if getattr(curved_walls[i], "group", -1) == grp] \
                if grp >= 0 else []
            cand |= is_wall & ((wall_of < len(bnd.walls)) | np.isin(wall_of, same))
        cand = np.flatnonzero(cand)
        r = cw.nearest(pos[:, cand], t)
        rows = cw.ROWS  # (2D chains and 3D surfaces lay their rows out differently)
        r_e = rad[src[cand]]
        keep = (r[rows["d"]] >= 0.0) & (r[rows["d"]] < r_e) & (r[rows["beyond"]] <= r_e)
        sel = cand[keep]
        nrm, q = r[rows["n"]][:, keep], r[rows["q"]][:, keep]
        refl = np.eye(dim)[:, :, None] - 2.0 * nrm[:, None, :] * nrm[None, :, :]
        off = 2.0 * (q * nrm).sum(axis=0) * nrm
        a_new = np.einsum("abn,bcn->acn", refl, a_mat[:, :, sel])
        b_new = np.einsum("abn,bn->an", refl, b_vec[:, sel]) + off
        pos_new = np.einsum("abn,bn->an", refl, pos[:, sel]) + off
        v_new = None if v_mat is None else np.einsum("abn,bcn->acn", refl, v_mat[:, :, sel])
        first = src.size
        curved.append((j, first, a_mat[:, :, sel].copy(), b_vec[:, sel].copy(),
                       2.0 * (r[rows["u"]][:, keep] * nrm).sum(axis=0) * nrm))
        append(sel, a_new, b_new, pos_new, np.ones(sel.size, dtype=bool), v_new, which=len(bnd.walls) + j)

    n_ghost = src.size - n_first
    pa.n_ghost = pa.n_halo = 0
    pa.ensure_capacity(n + n_ghost)
    pa.n_ghost = n_ghost
    g = slice(n, n + n_ghost)
    pa.src[g] = src[n_first:]
    pa.ga[:, :, g] = a_mat[:, :, n_first:]
    pa.gb[:, g] = b_vec[:, n_first:]
    pa.x_ref[:, g] = pos[:, n_first:]
    # a periodic image of an inlet buffer particle keeps the kind INLET: the flux loops count the
    # mass it gives the fluid in the inflow (mass_in), as they do for the buffer particle itself
    src_kind = pa.kind[src[n_first:]]
    pa.kind[g] = np.where(is_wall[n_first:], GHOST_WALL, np.where(src_kind == INLET, INLET, GHOST_PERIODIC))
    pa.gid[g] = pa.gid[pa.src[g]]
    pa.level[g] = pa.level[pa.src[g]]
    if info is not None:
        info["wall"] = wall_of[n_first:].copy()
        gu = np.zeros((dim, n_ghost))
        info["curved"] = []
        for j, first, a0, b0, u in curved:
            g0 = n + first - n_first
            gu[:, first - n_first: first - n_first + u.shape[1]] = u
            info["curved"].append((j, g0, g0 + u.shape[1], np.ascontiguousarray(a0), np.ascontiguousarray(b0)))
        info["gu"] = gu
    return None if v_mat is None else np.ascontiguousarray(v_mat[:, :, n_first:])


@pnjit(size_arg="n_ghost")
def update_ghosts(n_real, n_ghost, src, ga, gb, kind, x, v, v0, w, rho, p, h, gravity,
                   rho0, c0, gamma, p0):
    """Copy fields from the sources (positions and velocities transformed)."""
    dim = x.shape[0]
    has_g = False
    for a in range(dim):
        if gravity[a] != 0.0:
            has_g = True
    for g in prange(n_real, n_real + n_ghost):
        s = src[g]
        for a in range(dim):
            xa = gb[a, g]
            va = 0.0
            v0a = 0.0
            for b in range(dim):
                xa += ga[a, b, g] * x[b, s]
                va += ga[a, b, g] * v[b, s]
                v0a += ga[a, b, g] * v0[b, s]
            x[a, g] = xa
            v[a, g] = va
            v0[a, g] = v0a
        w[g] = w[s]
        h[g] = h[s]
        if has_g and kind[g] == GHOST_WALL:
            dp = 0.0
            for a in range(dim):
                dp += gravity[a] * (x[a, g] - x[a, s])
            p[g] = p[s] + rho[s] * dp
            rho[g] = tait_rho(p[g], rho0, c0, gamma, p0)
        else:
            rho[g] = rho[s]
            p[g] = p[s]


@pnjit(size_arg="n_ghost")
def update_ghost_gradients(n_real, n_ghost, src, ga, kind, rho, gravity, rho0, c0, gamma, grad_rho, grad_v):
    r"""Ghost gradients: :math:`A\nabla\rho_s`, :math:`A\nabla v_s A^T`.

    Under gravity a wall mirror keeps the hydrostatic part :math:`\nabla\rho_h = \rho g / c^2`
    unreflected, :math:`\nabla\rho_g = A\nabla\rho_s + (I - A)\nabla\rho_h`, so that a still
    fluid reconstructs the same density on both sides of the wall.
    """
    dim = ga.shape[0]
    for g in prange(n_real, n_real + n_ghost):
        s = src[g]
        hydro = kind[g] == GHOST_WALL
        c2 = tait_c(rho[s], rho0, c0, gamma) ** 2
        for a in range(dim):
            acc = 0.0
            for b in range(dim):
                acc += ga[a, b, g] * grad_rho[b, s]
                if hydro:
                    ident = 1.0 if a == b else 0.0
                    acc += (ident - ga[a, b, g]) * rho[s] * gravity[b] / c2
            grad_rho[a, g] = acc
        # A G A^T
        for a in range(dim):
            for b in range(dim):
                acc = 0.0
                for c in range(dim):
                    for d in range(dim):
                        acc += ga[a, c, g] * grad_v[c, d, s] * ga[b, d, g]
                grad_v[a, b, g] = acc


@pnjit(size_arg="n_ghost")
def update_ghost_v0(n_real, n_ghost, src, ga, v0):
    """Ghost transport velocities only, :math:`v_{0,g} = A_g v_{0,s}` (after the motion
    correction or the wall limiter changed the sources' v0; the other fields are current)."""
    dim = v0.shape[0]
    for g in prange(n_real, n_real + n_ghost):
        s = src[g]
        for a in range(dim):
            acc = 0.0
            for b in range(dim):
                acc += ga[a, b, g] * v0[b, s]
            v0[a, g] = acc
