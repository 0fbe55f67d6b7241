"""VTK export: one ``.vtu`` of vertex cells per snapshot (meshio), the walls in
``snapshots/walls.vtu``, and a ``.pvd`` time series holding both. A distributed run writes each
snapshot as a ``.pvtu`` with one ``.vtu`` piece per rank (``snap_NNNNN_pRRRR.vtu``).

Open ``snapshots.pvd`` in ParaView: each time step is a multiblock of two parts, part 0 the
particles (vertex cells), part 1 the walls (the same file at every time: line cells in 2D, quads
in 3D, or triangles where a plane cuts the clip box in another polygon; cell data ``normal``,
pointing into the fluid, and ``wall``, the wall's index). Infinite walls (the faces of a box
tank, plane walls) are clipped to the ``[domain]`` box if there is one, else to the bounding box
of the initial particles and the walls' points. Curved groups (arcs, polylines) are line
cells too: the fixed ones in walls.vtu, the moving ones drawn at each snapshot's time in
``snapshots/walls_NNNNN.vtu``, the last part of the pvd. Colour the particles by ``pressure``; use a
Threshold filter on ``kind`` (0 fluid, 1 inlet buffer, 4 HAPR guard, 5 dormant mother) to
separate the particle kinds, on ``level`` (0 coarse) and ``role`` (0 material SPH, 1 guard,
2 hybrid, 3 dormant) for the refinement; ``parent`` is the gid of a daughter's mother. Only real
particles are written (no ghosts). Vectors are ``(n, 3)`` in the files (meshio's layout, z = 0
in 2D), ``(dim, n)`` in sphale's arrays.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

# VTU point-data name -> ParticleArrays field
POINT_DATA = {
    "pressure": "p",
    "density": "rho",
    "velocity": "v",
    "volume": "w",
    "kind": "kind",
    "level": "level",
    "role": "role",
    "parent": "parent",
    "gid": "gid",
}


def snapshot_mesh(pa):
    """A meshio Mesh of the real particles (positions and velocity padded to 3 components)."""
    import meshio

    n = pa.n_real
    points = np.zeros((n, 3))
    points[:, : pa.dim] = pa.real("x").T
    data = {}
    for name, field in POINT_DATA.items():
        arr = pa.real(field)
        if arr.ndim == 2:  # vector (dim, n) -> (n, 3)
            out = np.zeros((n, 3), dtype=arr.dtype)
            out[:, : pa.dim] = arr.T
            arr = out
        data[name] = np.ascontiguousarray(arr)
    cells = [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))]
    return meshio.Mesh(points, cells, point_data=data)


def write_vtu(path: str | Path, pa) -> None:
    """Write the real particles of ``pa`` to ``path`` (written to a temp file, then renamed)."""
    import meshio

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.vtu")
    meshio.write(tmp, snapshot_mesh(pa), file_format="vtu", binary=True)
    os.replace(tmp, path)


#: VTK type names of the NumPy dtypes the snapshots hold
_VTK_TYPES = {"float64": "Float64", "float32": "Float32", "int8": "Int8", "int32": "Int32", "int64": "Int64"}


def piece_file(snapshot_file: str, rank: int) -> str:
    """The piece of rank r of a distributed snapshot: ``snap_00012.pvtu`` -> ``snap_00012_p0003.vtu``."""
    return snapshot_file[: -len(".pvtu")] + f"_p{rank:04d}.vtu"


def write_pvtu(path: str | Path, pieces: list[str], pa) -> None:
    """The parallel file of a distributed snapshot: one ``Piece`` per rank (their ``.vtu`` files,
    paths relative to this one, written by each rank with :func:`write_vtu`); ``pa`` gives the
    point-data arrays' types (any rank's particles)."""
    mesh = snapshot_mesh(pa)
    root = ET.Element("VTKFile", type="PUnstructuredGrid", version="0.1", byte_order="LittleEndian",
                      header_type="UInt64")
    grid = ET.SubElement(root, "PUnstructuredGrid", GhostLevel="0")
    pdata = ET.SubElement(grid, "PPointData")
    for name, arr in mesh.point_data.items():
        comps = arr.shape[1] if arr.ndim == 2 else 1
        ET.SubElement(pdata, "PDataArray", type=_VTK_TYPES[arr.dtype.name], Name=name, NumberOfComponents=str(comps))
    pts = ET.SubElement(grid, "PPoints")
    ET.SubElement(pts, "PDataArray", type="Float64", NumberOfComponents="3")
    for f in pieces:
        ET.SubElement(grid, "Piece", Source=f)
    ET.indent(root)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    os.replace(tmp, path)


def read_snapshot(path: str | Path):
    """A snapshot as one meshio Mesh: a ``.vtu``, or a ``.pvtu``'s pieces put together."""
    import meshio

    path = Path(path)
    if path.suffix != ".pvtu":
        return meshio.read(path)
    pieces = [meshio.read(path.parent / p.get("Source")) for p in ET.parse(path).getroot().iter("Piece")]
    points = np.concatenate([m.points for m in pieces])
    data = {k: np.concatenate([m.point_data[k] for m in pieces]) for k in pieces[0].point_data}
    cells = [("vertex", np.arange(points.shape[0], dtype=np.int64).reshape(-1, 1))]
    return meshio.Mesh(points, cells, point_data=data)


def moving_walls_file(snapshot_file: str) -> str:
    """The moving walls' file of a snapshot: ``snapshots/snap_00012.vtu`` -> ``snapshots/walls_00012.vtu``."""
    head, _, name = snapshot_file.rpartition("/")
    return (head + "/" if head else "") + name.replace("snap_", "walls_", 1)


def write_pvd(path: str | Path, entries: list[tuple[float, str]], statics: list[str] = (),
              moving: bool = False) -> None:
    """A ParaView collection: ``entries`` are (time, file path relative to the .pvd), part 0;
    each file of ``statics`` (the walls) is part 1, 2, ... at every time; ``moving``: the moving
    walls of each snapshot (:func:`moving_walls_file`) as the last part."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, file in entries:
        ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part="0", file=file)
        for k, static in enumerate(statics, start=1):
            ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part=str(k), file=static)
        if moving:
            ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part=str(len(statics) + 1),
                          file=moving_walls_file(file))
    ET.indent(root)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    os.replace(tmp, path)


def read_pvd(path: str | Path, part: int = 0) -> list[tuple[float, str]]:
    """The (time, file) entries of one part of a .pvd written by :func:`write_pvd` (0: the
    particles)."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")
            if int(d.get("part", "0") or 0) == part]


# ---------------------------------------------------------------------------
# Walls
# ---------------------------------------------------------------------------
def wall_clip_box(walls, x, domain=None):
    """(lo, hi) to clip infinite walls to: the domain box, else the bounding box of the points
    ``x`` (dim, n) and the walls' points and finite ends."""
    if domain is not None:
        return np.asarray(domain[0], float), np.asarray(domain[1], float)
    pts = [np.asarray(x, float)]
    for wl in walls:
        pts.append(wl.point[:, None])
        if wl.tangent is not None and np.isfinite(wl.length):
            pts.append((wl.point + wl.length * wl.tangent)[:, None])
    allp = np.concatenate(pts, axis=1)
    return allp.min(axis=1), allp.max(axis=1)


def _clip_line(wl, lo, hi):
    """2D: the wall's segment, or its infinite line cut to the box (Liang-Barsky); None if outside."""
    t = wl.tangent if wl.tangent is not None else np.array([-wl.normal[1], wl.normal[0]])
    s0, s1 = (0.0, float(wl.length)) if (wl.tangent is not None and np.isfinite(wl.length)) else (-np.inf, np.inf)
    for a in range(2):
        if abs(t[a]) < 1e-14:
            if not lo[a] - 1e-12 <= wl.point[a] <= hi[a] + 1e-12:
                return None
            continue
        u0, u1 = sorted(((lo[a] - wl.point[a]) / t[a], (hi[a] - wl.point[a]) / t[a]))
        s0, s1 = max(s0, u0), min(s1, u1)
    if not s1 > s0:
        return None
    return np.stack([wl.point + s0 * t, wl.point + s1 * t])


def _clip_polygon(poly, nrm, off):
    """Sutherland-Hodgman: the part of a convex polygon (k, 3) where nrm . x <= off."""
    out = []
    k = len(poly)
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        da, db = nrm @ a - off, nrm @ b - off
        if da <= 0:
            out.append(a)
        if (da < 0 < db) or (db < 0 < da):
            out.append(a + (b - a) * (da / (da - db)))
    return np.array(out) if out else np.zeros((0, 3))


def _clip_plane(wl, lo, hi):
    """3D: the wall's plane (or strip, with a tangent) cut to the box: a convex polygon (k, 3)."""
    nrm = wl.normal / np.linalg.norm(wl.normal)
    e1 = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(nrm, e1)
    centre = 0.5 * (lo + hi)
    c = centre - nrm * (nrm @ (centre - wl.point))  # the box centre projected on the plane
    big = 2.0 * float(np.linalg.norm(hi - lo)) + 1.0
    poly = np.array([c + big * (sa * e1 + sb * e2) for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    for a in range(3):
        e = np.zeros(3)
        e[a] = 1.0
        poly = _clip_polygon(poly, e, hi[a])
        poly = _clip_polygon(poly, -e, -lo[a])
    if wl.tangent is not None and np.isfinite(wl.length) and len(poly):
        poly = _clip_polygon(poly, -wl.tangent, -(wl.tangent @ wl.point))
        poly = _clip_polygon(poly, wl.tangent, wl.tangent @ wl.point + wl.length)
    return poly if len(poly) >= 3 else None


def walls_mesh(walls, lo, hi):
    """A meshio Mesh of the walls clipped to the box [lo, hi]: line cells (2D), quads or
    triangles (3D); a two-sided segment (two mirror walls) is one cell. None if no wall shows."""
    import meshio

    points, cells, normals, index, seen = [], {}, {}, {}, set()
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    for k, wl in enumerate(walls):
        dim = wl.point.size
        verts = _clip_line(wl, lo, hi) if dim == 2 else _clip_plane(wl, lo, hi)
        if verts is None:
            continue
        key = tuple(sorted(tuple(np.round(v, 12)) for v in verts))
        if key in seen:  # the second mirror of a two-sided segment
            continue
        seen.add(key)
        v3 = np.zeros((len(verts), 3))
        v3[:, :dim] = verts
        base = sum(len(p) for p in points)
        points.append(v3)
        n3 = np.zeros(3)
        n3[:dim] = wl.normal
        if dim == 2:
            groups = [("line", [base, base + 1])]
        elif len(verts) == 4:
            groups = [("quad", [base + i for i in range(4)])]
        else:  # a fan of triangles
            groups = [("triangle", [base, base + i, base + i + 1]) for i in range(1, len(verts) - 1)]
        for typ, conn in groups:
            cells.setdefault(typ, []).append(conn)
            normals.setdefault(typ, []).append(n3)
            index.setdefault(typ, []).append(k)
    if not points:
        return None
    types = list(cells)
    return meshio.Mesh(np.concatenate(points), [(t, np.array(cells[t], dtype=np.int64)) for t in types],
                       cell_data={"normal": [np.array(normals[t]) for t in types],
                                  "wall": [np.array(index[t], dtype=np.int64) for t in types]})


def curved_walls_mesh(curved, t=0.0, index0=0, numbers=None):
    """A meshio Mesh of curved 2D wall groups (``CurvedWall``: arcs sampled, polylines) at time t:
    line cells, and of 3D surfaces (``SurfaceWall``): triangles; cell data ``normal`` (into the
    fluid) and ``wall`` (``numbers[k]`` for the k-th group, by default ``index0`` + k). None if
    there is none."""
    import meshio

    points, conn, normals, index = [], [], [], []
    tri, tri_n, tri_i = [], [], []
    base = 0
    numbers = [index0 + k for k in range(len(curved))] if numbers is None else list(numbers)
    for k, cw in enumerate(curved):
        if hasattr(cw, "faces"):  # a 3D surface (boundaries/surfaces.py): its triangles
            pts, faces, nrm = cw.faces(t)
            points.append(np.asarray(pts, float))
            tri.append(faces + base)
            tri_n.append(nrm)
            tri_i.append(np.full(faces.shape[0], numbers[k]))
            base += pts.shape[0]
            continue
        for world, nrm in cw.drawing(t):
            m = world.shape[1]
            v3 = np.zeros((m, 3))
            v3[:, :2] = world.T
            points.append(v3)
            for i in range(m - 1):
                conn.append([base + i, base + i + 1])
                normals.append([nrm[0, i], nrm[1, i], 0.0])
                index.append(numbers[k])
            base += m
    if not conn and not tri:
        return None
    cells, cn, cw_ = [], [], []
    if conn:
        cells.append(("line", np.array(conn, dtype=np.int64)))
        cn.append(np.array(normals))
        cw_.append(np.array(index, dtype=np.int64))
    if tri:
        cells.append(("triangle", np.concatenate(tri).astype(np.int64)))
        cn.append(np.concatenate(tri_n))
        cw_.append(np.concatenate(tri_i).astype(np.int64))
    return meshio.Mesh(np.concatenate(points), cells, cell_data={"normal": cn, "wall": cw_})


def _merge(a, b):
    """Two meshio line/face meshes as one (either may be None)."""
    import meshio

    if a is None or b is None:
        return a if b is None else b
    n = a.points.shape[0]
    cells, normal, wall = [], [], []
    for mesh, shift in ((a, 0), (b, n)):
        for blk, nr, wl in zip(mesh.cells, mesh.cell_data["normal"], mesh.cell_data["wall"]):
            cells.append((blk.type, blk.data + shift))
            normal.append(nr)
            wall.append(wl)
    return meshio.Mesh(np.concatenate([a.points, b.points]), cells, cell_data={"normal": normal, "wall": wall})


def write_mesh(path: str | Path, mesh) -> bool:
    """Write a meshio Mesh to ``path`` as VTU (temp file, then renamed); False if ``mesh`` is None."""
    import meshio

    if mesh is None:
        return False
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.vtu")
    meshio.write(tmp, mesh, file_format="vtu", binary=True)
    os.replace(tmp, path)
    return True


def write_walls(path: str | Path, walls, lo, hi, curved=(), t=0.0, numbers=None) -> bool:
    """Write :func:`walls_mesh` (and the curved groups ``curved`` at time t, :func:`curved_walls_mesh`,
    numbered ``numbers``, by default after the plane walls) to ``path`` (temp file, then renamed);
    False if no wall shows."""
    return write_mesh(path, _merge(walls_mesh(walls, lo, hi) if walls else None,
                                   curved_walls_mesh(curved, t, len(walls), numbers)))
