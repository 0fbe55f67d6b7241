"""3D surface walls (boundaries/surfaces.py): nearest points against closed forms, the mesh's
patches and search grid, and refusals of bad input."""
import math

import meshio
import numpy as np
import pytest

import sphale.api as sph
from sphale.boundaries.surfaces import (EXTENDED, ROWS, cylinder_wall, mesh_walls, read_triangles, sphere_wall)
from sphale.config.schema import ConfigError

LO, HI = np.array([0.0, 0.0, 0.0]), np.array([0.4, 0.3, 0.5])


def box_triangles(lo=LO, hi=HI):
    """The 12 triangles of the box [lo, hi], their right-hand normals pointing out of it."""
    c = np.array([[hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]] for i in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tri = np.array([t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))])
    return c, tri


def box_sdf(x, lo=LO, hi=HI):
    """Signed distance to the box surface, > 0 outside."""
    q = np.abs(x - (lo + hi)[:, None] / 2) - (hi - lo)[:, None] / 2
    outside = np.sqrt((np.maximum(q, 0.0) ** 2).sum(axis=0))
    return outside + np.minimum(q.max(axis=0), 0.0)


def test_sphere_and_cylinder_nearest_points():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1.0, 1.0, (3, 200))
    c = np.array([0.1, -0.2, 0.3])
    for fluid, sign in (("inside", -1.0), ("outside", 1.0)):
        r = sphere_wall(c, 0.5, fluid).nearest(x)
        rad = np.linalg.norm(x - c[:, None], axis=0)
        e = (x - c[:, None]) / rad
        assert np.allclose(r[ROWS["q"]], c[:, None] + 0.5 * e, atol=1e-14)
        assert np.allclose(r[ROWS["n"]], sign * e, atol=1e-14)
        assert np.allclose(r[ROWS["d"]], sign * (rad - 0.5), atol=1e-14)
    axis = np.array([1.0, 2.0, -1.0]) / math.sqrt(6.0)
    r = cylinder_wall(c, [1.0, 2.0, -1.0], 0.4, "inside").nearest(x)
    y = x - c[:, None]
    radial = y - axis[:, None] * (axis @ y)
    rho = np.linalg.norm(radial, axis=0)
    assert np.allclose(r[ROWS["d"]], 0.4 - rho, atol=1e-14)
    assert np.allclose(r[ROWS["n"]], -radial / rho, atol=1e-14)
    assert np.allclose(r[ROWS["q"]], c[:, None] + 0.4 * radial / rho + axis[:, None] * (axis @ y), atol=1e-14)


def test_a_convex_mesh_is_one_patch_and_its_distance_is_the_box_distance():
    """Fluid outside a box body: its convex edges and corners stay in one patch, rounded; every
    point within the search reach gets the exact signed distance (the grid misses no triangle)."""
    verts, tri = box_triangles()
    walls = mesh_walls(verts, tri, reach=0.1, fluid="outside")
    assert len(walls) == 1
    rng = np.random.default_rng(1)
    x = rng.uniform(LO[:, None] - 0.1, HI[:, None] + 0.1, (3, 4000))
    sdf = box_sdf(x)
    near = np.abs(sdf) < 0.099  # (deeper behind the wall than the reach: no guarantee, not needed)
    r = walls[0].nearest(x[:, near])
    assert np.allclose(r[ROWS["d"]], sdf[near], atol=1e-12)
    # the mirror normal: the face normal on a face, (x - q)/|x - q| past an edge or a corner
    q, n, d = r[ROWS["q"]], r[ROWS["n"]], r[ROWS["d"]]
    assert np.allclose(x[:, near], q + d * n, atol=1e-12)


def test_an_inside_mesh_is_cut_at_its_inside_corners():
    """Fluid inside a box tank: the fluid sees the 12 edges as inside corners, so each face is a
    patch; past a patch's border its plane goes on (code EXTENDED, distance beyond it)."""
    verts, tri = box_triangles()
    walls = mesh_walls(verts, tri, reach=0.1, fluid="inside")
    assert len(walls) == 6 and len({w.group for w in walls}) == 1
    bottom = next(w for w in walls if np.allclose(w.fnrm, [0.0, 0.0, -1.0]))
    p = np.array([[-0.05], [0.1], [0.03]])  # behind the x = 0 side, above the bottom
    r = bottom.nearest(p)
    assert r[ROWS["code"]][0] == EXTENDED
    assert r[ROWS["d"]][0] == pytest.approx(0.03) and r[ROWS["beyond"]][0] == pytest.approx(0.05)
    assert np.allclose(r[ROWS["n"]][:, 0], [0.0, 0.0, 1.0])


def test_read_triangles_splits_quads(tmp_path):
    verts, tri = box_triangles()
    quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6]])
    f = tmp_path / "q.obj"
    meshio.write(f, meshio.Mesh(verts, [("quad", quads)]))
    pts, tris = read_triangles(f, scale=2.0, offset=(1.0, 0.0, 0.0))
    assert tris.shape == (4, 3) and np.allclose(pts[:, 0].min(), 1.0) and np.allclose(pts[:, 0].max(), 1.8)


STILL = {"case.dim": 3, "fluid.c0": 20.0, "discretisation.dx": 0.05, "time.max_steps": 1, "output.vtk": False,
         "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.4, 0.3, 0.2]}]}


def _still():
    from pathlib import Path
    return str(Path(__file__).resolve().parents[1] / "data" / "still_water.toml")


@pytest.mark.parametrize("wall, key, words", [
    ({"shape": "sphere", "center": [0.0, 0.0], "radius": 1.0}, "walls.0.shape", "3D only"),
    ({"shape": "cylinder", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 0.0], "radius": 1.0}, "walls.0.axis",
     "non-zero"),
    ({"shape": "mesh", "file": "/no/such/file.stl"}, "walls.0.file", "no such file"),
])
def test_bad_surfaces_are_refused_naming_the_key(wall, key, words):
    over = dict(STILL)
    if wall["shape"] == "sphere":
        over = {"discretisation.dx": 0.05}
    with pytest.raises(ConfigError) as e:
        res = sph.load_case(_still(), {**over, "walls": [wall]})
        sph.run(res)
    assert e.value.key == key and words in str(e.value)


def test_a_file_without_faces_is_refused(tmp_path):
    f = tmp_path / "lines.vtu"
    meshio.write(f, meshio.Mesh(np.eye(3), [("line", np.array([[0, 1], [1, 2]]))]))
    with pytest.raises(ConfigError) as e:
        sph.run(sph.load_case(_still(), {**STILL, "walls": [{"shape": "mesh", "file": str(f)}]}))
    assert e.value.key == "walls.0.file" and "no triangle" in str(e.value)


def test_the_run_says_what_the_surfaces_changed(tmp_path):
    """notes: the blocks' particles left out behind a surface, and a closed mesh whose triangles face
    into it (here the box written with its faces' winding reversed)."""
    verts, tri = box_triangles()
    f = tmp_path / "inward.stl"
    meshio.write(f, meshio.Mesh(verts, [("triangle", tri[:, ::-1])]), binary=False)
    over = {**STILL, "walls": [{"shape": "mesh", "file": str(f), "side": "inside"},
                               {"shape": "sphere", "center": [0.2, 0.15, 0.1], "radius": 0.06, "side": "outside"}]}
    from sphale.cases import generic
    notes = generic.notes(sph.load_case(_still(), over))
    assert any("face into it" in n and "side = 'outside'" in n for n in notes), notes
    assert any(n.startswith("fluid_blocks.0:") and "left out" in n for n in notes), notes


def test_blocks_entirely_behind_the_walls_are_refused():
    over = {**STILL, "walls": [{"shape": "sphere", "center": [0.2, 0.15, 0.1], "radius": 1.0, "side": "outside"}]}
    with pytest.raises(ConfigError) as e:
        sph.run(sph.load_case(_still(), over))
    assert e.value.key == "fluid_blocks"
