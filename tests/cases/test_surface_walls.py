"""3D surface walls on whole runs (issue 14): an STL tank is its box of mirror walls, still water in
a sphere and a cylinder, the surfaces in walls.vtu."""
from pathlib import Path

import meshio
import numpy as np
import pytest

import sphale.api as sph
from sphale.io.tables import read_table

G = 9.81
STILL = str(Path(__file__).resolve().parents[1] / "data" / "still_water.toml")
TANK = {"case.dim": 3, "fluid.c0": 20.0, "fluid.gravity": [0.0, 0.0, -G], "discretisation.dx": 0.05,
        "time.t_end": 0.4, "output.vtk": False,
        "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.4, 0.3, 0.2], "hydrostatic": True}]}


def _box_stl(path, lo=(0.0, 0.0, 0.0), hi=(0.4, 0.3, 0.5)):
    """An STL of the box [lo, hi] (12 triangles, normals out of it)."""
    c = np.array([[hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]] for i in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tri = np.array([t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))])
    meshio.write(path, meshio.Mesh(c, [("triangle", tri)]), binary=False)
    return path


def test_an_stl_tank_is_its_box_of_mirror_walls(tmp_path):
    """The box tank read from an STL (fluid inside): its faces are six patches (the fluid sees
    every edge as an inside corner), each mirroring the ghosts of the ones before it, as the box's
    mirror walls do: the same run (measured: positions, velocities and the bottom load equal to
    13 digits after 267 steps)."""
    stl = _box_stl(tmp_path / "tank.stl")
    runs = {}
    for kind, walls in (("box", [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.4, 0.3, 0.5], "name": "tank"}]),
                        ("mesh", [{"shape": "mesh", "file": str(stl), "side": "inside", "name": "tank"}])):
        out = tmp_path / kind
        runs[kind] = (sph.run(sph.load_case(STILL, {**TANK, "walls": walls}), out_dir=out), read_table(out / "forces.csv"))
    (box, fb), (mesh, fm) = runs["box"], runs["mesh"]
    assert mesh.summary["status"] == "completed" and mesh.summary["wall_crossings"] == 0
    assert mesh.summary["n_particles"] == box.summary["n_particles"] == 192
    for k in ("x", "v", "p"):
        scale = np.abs(box.fields[k]).max()
        assert np.abs(mesh.fields[k] - box.fields[k]).max() <= 1e-9 * scale, k
    assert np.allclose(fm["tank_fz"], fb["tank_fz"], rtol=1e-9)


def _tank_run(tmp_path, walls, t_end):
    over = {**TANK, "discretisation.dx": 0.25 / 6, "time.t_end": t_end,
            "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.5, 0.5, 0.25], "hydrostatic": True}], "walls": walls}
    res = sph.run(sph.load_case(STILL, over), out_dir=tmp_path)
    return res, read_table(tmp_path / "forces.csv"), read_table(tmp_path / "history.csv")


@pytest.mark.parametrize("shape", ["sphere", "cylinder"])
def test_still_water_in_a_round_tank(tmp_path, shape):
    """Water filling a sphere (R = 0.25 m, dx = R/6) or a horizontal cylinder closed by two planes
    to its centre, 0.4 s: particles only on the fluid side (the block trimmed), none through the
    wall, the wall carries the weight (measured 0.9991 and 1.0005 x over the second half; R/8:
    1.0012, 1.0007), the settling of the lattice cut by the round wall dies out (kinetic energy at
    the end 0.32 and 0.22 of its peak, the largest speed 0.011 and 0.0055 sqrt(gR), measured). The
    cylinder's images of the end planes' ghosts close the corner where the two meet: without them
    the largest speed was 0.12 sqrt(gR) (R/10, 0.5 s)."""
    c = [0.25, 0.25, 0.25]
    if shape == "sphere":
        walls = [{"shape": "sphere", "center": c, "radius": 0.25, "side": "inside", "name": "tank"}]
    else:
        walls = [{"shape": "cylinder", "point": c, "axis": [0.0, 1.0, 0.0], "radius": 0.25, "side": "inside",
                  "name": "tank"},
                 {"shape": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0]},
                 {"shape": "plane", "point": [0.0, 0.5, 0.0], "normal": [0.0, -1.0, 0.0]}]
    res, forces, hist = _tank_run(tmp_path, walls, 0.4)
    s = res.summary
    assert s["status"] == "completed" and s["wall_crossings"] == 0 and abs(s["mass_drift"]) < 1e-12
    x = res.fields["x"]
    r = np.linalg.norm(x - np.array(c)[:, None], axis=0) if shape == "sphere" else np.hypot(x[0] - c[0], x[2] - c[2])
    assert r.max() < 0.25
    late = forces["t"] > 0.5 * forces["t"][-1]
    weight = float(res.fields["m"].sum()) * G
    assert abs(-forces["tank_fz"][late].mean() / weight - 1.0) < 0.005
    speed = np.sqrt((res.fields["v"] ** 2).sum(axis=0)).max()
    assert speed < 0.04 * np.sqrt(G * 0.25)
    ke = hist["kinetic_energy"]
    assert ke[-1] < 0.5 * ke.max()


def test_surfaces_are_drawn_in_walls_vtu(tmp_path):
    stl = _box_stl(tmp_path / "body.stl", (0.1, 0.1, 0.0), (0.2, 0.2, 0.1))
    over = {**TANK, "time.max_steps": 2, "output.vtk": True,
            "walls": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.4, 0.3, 0.5]},
                      {"shape": "mesh", "file": str(stl), "side": "outside"},
                      {"shape": "sphere", "center": [0.3, 0.2, 0.1], "radius": 0.05, "side": "outside"}]}
    sph.run(sph.load_case(STILL, over), out_dir=tmp_path / "run")
    m = meshio.read(tmp_path / "run" / "snapshots" / "walls.vtu")
    tri = [i for i, b in enumerate(m.cells) if b.type == "triangle"]
    assert tri
    walls = np.concatenate([m.cell_data["wall"][i] for i in tri])
    assert len(set(walls.tolist())) >= 2  # the mesh's patch and the sphere, after the box's six planes


def test_a_moving_spherical_bowl_gives_the_water_the_impulse_of_its_load(tmp_path):
    """The water of a half-full sphere (R/8) that translates sideways, ramped from rest: the water's
    momentum along x is the time integral of the force of the sphere on it (minus its sampled load,
    every step): measured 1.000005; nothing leaves the sphere, which is drawn at its pose."""
    c = [0.25, 0.25, 0.25]
    over = {**TANK, "discretisation.dx": 0.03125, "time.t_end": 0.25, "output.probe_every": None,
            "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.5, 0.5, 0.25], "hydrostatic": True}],
            "walls": [{"shape": "sphere", "center": c, "radius": 0.25, "side": "inside", "name": "tank",
                       "velocity": [0.3, 0.0, 0.0], "ramp_time": 0.2}]}
    res = sph.run(sph.load_case(STILL, over), out_dir=tmp_path)
    tab = read_table(tmp_path / "forces.csv")
    f = res.fields
    px = float((f["m"] * f["v"][0]).sum())
    impulse = -np.trapezoid(tab["tank_fx"], tab["t"])
    assert px > 0.5 * float(f["m"].sum()) * 0.3 and abs(impulse / px - 1.0) < 1e-4, (impulse, px)
    shift = 0.3 * (0.25 - 0.1)  # s(t) = U (t - t_r/2) past the ramp
    centre = np.array([c[0] + shift, c[1], c[2]])
    assert np.linalg.norm(f["x"] - centre[:, None], axis=0).max() < 0.25
    assert res.summary["status"] == "completed" and res.summary["wall_crossings"] == 0
