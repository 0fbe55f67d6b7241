"""VTK export: one ``.vtu`` of vertex cells per snapshot (meshio) and a ``.pvd`` time series.

Open ``snapshots.pvd`` in ParaView; colour by ``pressure``; use a Threshold filter on
``kind`` (0 fluid, 1 inlet buffer, 4 HAPR guard, 5 dormant mother) to separate the particle
kinds, on ``level`` (0 coarse) and ``role`` (0 material SPH, 1 guard, 2 hybrid, 3 dormant) for
the refinement; ``parent`` is the gid of a daughter's mother. Only real particles are
written (no ghosts).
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


def write_pvd(path: str | Path, entries: list[tuple[float, str]]) -> None:
    """A ParaView collection: ``entries`` are (time, file path relative to the .pvd)."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, file in entries:
        ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part="0", file=file)
    ET.indent(root)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    os.replace(tmp, path)


def read_pvd(path: str | Path) -> list[tuple[float, str]]:
    """The (time, file) entries of a .pvd written by :func:`write_pvd`."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]
