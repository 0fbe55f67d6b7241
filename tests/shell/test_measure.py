"""The measuring tools of any run: probe and gauge input refused before compute, the CSV files
through a blow-up and a resume, the walls file, ``sphale plot`` on a generic case, load_run."""
import json

import meshio
import numpy as np
import pytest

import fake_solver
import sphale.api as sph
from conftest import ROOT, sphale
from sphale.boundaries.walls import MirrorWall, box_walls, segment_wall
from sphale.io.vtk import read_pvd, walls_mesh

FAKE = fake_solver.Solver
STILL = ROOT / "tests/data/still_water.toml"
TANK = [{"shape": "box", "min": [0.0, 0.0], "max": [1.0, 1.5]}]


def probe(name="a", point=(0.5, 0.5)):
    return {"name": name, "point": list(point)}


@pytest.mark.parametrize("over, key, words", [
    ({"probes": [probe("a b")]}, "probes.0.name", "letters, digits and '_'"),
    ({"probes": [probe("t")]}, "probes.0.name", "not 't'"),
    ({"probes": [probe("3d")]}, "probes.0.name", "not starting with a digit"),
    ({"probes": [probe(), probe("a", (0.2, 0.2))]}, "probes.1.name", "probes.0 has that name"),
    ({"probes": [probe()], "gauges": [{"name": "a", "start": [0.5, 0.0], "end": [0.5, 1.0]}]},
     "gauges.0.name", "must be unique"),
    ({"probes": [probe(point=(0.5, 0.5, 0.5))]}, "probes.0.point", "needs 2 finite components"),
    ({"walls": TANK, "probes": [probe(point=(1.2, 0.5))]}, "probes.0.point", "outside the tank walls.0"),
    ({"walls": TANK, "gauges": [{"name": "g", "start": [0.5, 0.0], "end": [0.5, 1.6]}]},
     "gauges.0.end", "outside the tank"),
    ({"walls": [{"shape": "plane", "point": [0.0, 0.0], "normal": [0.0, 1.0]}],
      "probes": [probe(point=(0.5, -0.1))]}, "probes.0.point", "behind the plane wall walls.0"),
    ({"domain": {"min": [-1.0, -1.0], "max": [2.0, 2.0]}, "probes": [probe(point=(0.5, 2.5))]},
     "probes.0.point", "outside [domain]"),
    ({"gauges": [{"name": "g", "start": [0.5, 0.0], "end": [0.5, 0.0]}]}, "gauges.0.end", "coincide"),
    ({"output.probe_every": 0.0}, "output.probe_every", "greater than 0"),
])
def test_bad_probes_and_gauges_are_refused_with_their_key(over, key, words):
    with pytest.raises(sph.ConfigError) as e:
        sph.load_case(STILL, over)
    assert e.value.key == key and words in str(e.value), str(e.value)


def test_a_probe_on_the_wall_of_a_builtin_tank_is_accepted_outside_refused():
    cfg = sph.load_case("hydrostatic", {"probes": [probe("bed", (0.5, 0.0))]})
    assert cfg.probes[0].point == (0.5, 0.0)
    with pytest.raises(sph.ConfigError, match="outside the tank walls.0") as e:
        sph.load_case("hydrostatic", {"probes": [probe("out", (0.5, 1.6))]})
    assert e.value.key == "probes.0.point"


def test_the_command_line_refuses_a_bad_probe_with_exit_2(tmp_path):
    r = sphale("run", STILL, "--out", tmp_path / "run", "--quiet", "--set", "probes.0.name=bed",
               "probes.0.point=[0.5]")
    assert r.returncode == 2, r.stderr
    assert "probes.0.point" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


def fake_run(out, overrides=(), **kw):
    cfg = sph.load_case("fake", ["probes.0.name=c", "probes.0.point=[0.2,0.15]", "gauges.0.name=g",
                                 "gauges.0.start=[0.2,0.0]", "gauges.0.end=[0.2,0.6]", *overrides])
    return sph.run(cfg, out_dir=out, solver_cls=FAKE, **kw)


FILES = ("history.csv", "probes.csv", "gauges.csv")


@pytest.mark.parametrize("every", [None, 0.01])
def test_csv_files_after_a_blowup_and_resume_are_those_of_the_run_that_never_stopped(tmp_path, fake_env, every):
    full, cut = tmp_path / "full", tmp_path / "cut"
    sets = ["output.checkpoint_every_steps=4"] + ([f"output.probe_every={every}"] if every else [])
    ref = fake_run(full, sets)
    n = ref.summary["steps"]
    rows = (full / "probes.csv").read_text().splitlines()
    assert rows[0] == "t,c_p,c_vx,c_vy" and (full / "gauges.csv").read_text().startswith("t,g_level\n")
    assert (full / "history.csv").read_text().startswith("t,kinetic_energy,max_speed,n_particles,mass,wall_crossings\n")
    if every is None:
        assert len(rows) == n + 2  # header, t = 0, every step
    else:
        t = np.array([float(r.split(",")[0]) for r in rows[1:]])
        assert t[0] == 0.0 and t[-1] == 0.1 and len(t) == 11
    fake_env.setenv("SPHALE_FAKE_BLOWUP_AT", "7")  # the rows of steps 5 and 6 pass the checkpoint at 4
    with pytest.raises(sph.BlowUp):
        fake_run(cut, sets)
    fake_env.delenv("SPHALE_FAKE_BLOWUP_AT")
    sph.resume(cut, solver_cls=FAKE)
    for name in FILES:
        assert (full / name).read_bytes() == (cut / name).read_bytes(), name


def test_wall_crossings_file_and_column_through_a_blowup_and_resume(tmp_path, fake_env):
    """Each put-back is a row of wall_crossings.csv, history.csv's wall_crossings column counts
    them, summary.json says which wall; a blow-up and a resume give the files of the run that
    never stopped (the rows between the last sample and a checkpoint are not lost)."""
    full, cut = tmp_path / "full", tmp_path / "cut"
    fake_env.setenv("SPHALE_FAKE_CROSSINGS", "3")
    sets = ["output.checkpoint_every_steps=4", "output.probe_every=0.05"]  # samples rarer than the steps
    ref = fake_run(full, sets)
    n_steps = ref.summary["steps"]
    rows = (full / "wall_crossings.csv").read_text().splitlines()
    assert rows[0] == "t,wall,kind,depth,x,y" and len(rows) - 1 == n_steps // 3 > 3
    t = np.array([float(r.split(",")[0]) for r in rows[1:]])
    assert np.all(np.diff(t) > 0) and t[-1] <= 0.1
    hist = sph.load_run(full).history
    assert hist["wall_crossings"][0] == 0 and hist["wall_crossings"][-1] == n_steps // 3
    assert np.all(np.diff(hist["wall_crossings"]) >= 0)
    assert ref.summary["wall_crossings_by_wall"] == {"wall 0": n_steps // 3}
    fake_env.setenv("SPHALE_FAKE_BLOWUP_AT", "11")
    with pytest.raises(sph.BlowUp):
        fake_run(cut, sets)
    fake_env.delenv("SPHALE_FAKE_BLOWUP_AT")
    res = sph.resume(cut, solver_cls=FAKE)
    for name in ("wall_crossings.csv", "history.csv"):
        assert (full / name).read_bytes() == (cut / name).read_bytes(), name
    assert res.summary["wall_crossings_by_wall"] == ref.summary["wall_crossings_by_wall"]


def test_a_history_file_of_an_earlier_version_keeps_its_rows_on_resume(tmp_path):
    """truncate_rows: a header that is the first of the new columns keeps its rows (NaN in the
    columns added since); another header starts the file afresh."""
    from sphale.io.tables import read_table, truncate_rows

    path = tmp_path / "history.csv"
    path.write_text("t,mass\n0.0,1.0\n0.1,1.0\n0.2,1.0\n")
    assert truncate_rows(path, ["t", "mass", "wall_crossings"], 2) == 2
    assert path.read_text() == "t,mass,wall_crossings\n0.0,1.0,nan\n0.1,1.0,nan\n"
    assert np.isnan(read_table(path)["wall_crossings"]).all()
    path.write_text("t,energy\n0.0,1.0\n")
    assert truncate_rows(path, ["t", "mass"], 1) == 0 and path.read_text() == "t,mass\n"


def test_walls_file_in_the_snapshot_series(tmp_path):
    r = sphale("run", "hydrostatic", "--out", tmp_path, "--quiet", "--set", "time.max_steps=2",
               "output.snapshot_every=1e-4")
    assert r.returncode == 0, r.stderr
    mesh = meshio.read(tmp_path / "snapshots/walls.vtu")
    assert [c.type for c in mesh.cells] == ["line"] and len(mesh.cells[0].data) == 4
    # the tank [0, 1] x [0, 1.5]: its four sides, normals into the fluid
    assert mesh.points[:, 0].min() == 0.0 and mesh.points[:, 0].max() == 1.0
    assert mesh.points[:, 1].max() == 1.5 and np.all(mesh.points[:, 2] == 0)
    assert sorted(map(tuple, mesh.cell_data["normal"][0][:, :2])) == [(-1, 0), (0, -1), (0, 1), (1, 0)]
    particles, walls = read_pvd(tmp_path / "snapshots.pvd"), read_pvd(tmp_path / "snapshots.pvd", part=1)
    assert len(particles) >= 2 and walls == [(t, "snapshots/walls.vtu") for t, _ in particles]


def test_walls_mesh_cells():
    # 3D box tank: six quads on the box faces
    mesh = walls_mesh(box_walls([0, 0, 0], [1, 2, 3]), [0, 0, 0], [1, 2, 3])
    assert [c.type for c in mesh.cells] == ["quad"] and len(mesh.cells[0].data) == 6
    assert np.allclose(mesh.points.min(axis=0), 0) and np.allclose(mesh.points.max(axis=0), [1, 2, 3])
    # a two-sided 2D segment is one line; an infinite oblique plane is clipped to the box
    seg = segment_wall([0.2, 0.1], [0.8, 0.4])
    plane = MirrorWall(np.array([0.0, 0.5]), np.array([-1.0, 1.0]) / np.sqrt(2))
    mesh = walls_mesh(seg + [plane], [0, 0], [1, 1])
    assert len(mesh.cells[0].data) == 2
    assert np.allclose(mesh.points[:2, :2], [[0.2, 0.1], [0.8, 0.4]])
    assert np.allclose(sorted(map(tuple, mesh.points[2:, :2])), [(0.0, 0.5), (0.5, 1.0)])
    # a plane cutting a corner of a 3D box: a triangle
    corner = MirrorWall(np.array([0.5, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]) / np.sqrt(3))
    mesh = walls_mesh([corner], [0, 0, 0], [1, 1, 1])
    assert [c.type for c in mesh.cells] == ["triangle"] and len(mesh.cells[0].data) == 1
    # curved groups: cell data ``wall`` the numbers given (wall_crossings.csv's), else after index0
    from sphale.boundaries.curved import arc_wall
    from sphale.io.vtk import curved_walls_mesh

    arcs = [arc_wall([0.0, 0.0], 0.5, 0.0, 90.0), arc_wall([2.0, 0.0], 0.5, 0.0, 90.0)]
    assert set(curved_walls_mesh(arcs, numbers=[3, 5]).cell_data["wall"][0]) == {3, 5}
    assert set(curved_walls_mesh(arcs, index0=4).cell_data["wall"][0]) == {4, 5}


@pytest.fixture(scope="module")
def column(tmp_path_factory):
    """The water-column example, 30 steps, with a probe and a gauge."""
    out = tmp_path_factory.mktemp("column")
    cfg = sph.load_case(ROOT / "examples/water_column.toml",
                        ["time.max_steps=30", "output.snapshot_every=0.002", "probes.0.name=bed",
                         "probes.0.point=[0.1,0.02]", "gauges.0.name=col", "gauges.0.start=[0.1,0.0]",
                         "gauges.0.end=[0.1,0.7]"])
    return sph.run(cfg, out_dir=out), out


def test_plot_of_a_generic_case_draws_the_csv_files(column, tmp_path):
    res, out = column
    (out / "forces.csv").write_text("t,Fx,Fy\n0.0,0.0,1.0\n0.01,0.5,1.5\n")  # as a case may write
    r = sphale("plot", out)
    assert r.returncode == 0, r.stderr
    assert "history.png, probes.png, gauges.png, forces.png" in r.stderr
    for name in ("history.png", "probes.png", "gauges.png", "forces.png"):
        assert (out / name).stat().st_size > 1000, name
    # a run folder with its files gone (an interrupted run): says what is missing, no traceback
    part = tmp_path / "part"
    part.mkdir()
    (part / "config.toml").write_text((out / "config.toml").read_text())
    r = sphale("plot", part)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    for name in ("history.csv is missing", "probes.csv is missing", "gauges.csv is missing"):
        assert name in r.stderr, r.stderr
    (part / "history.csv").write_text((out / "history.csv").read_text().splitlines()[0] + "\n")
    r = sphale("plot", part)
    assert r.returncode == 1 and "history.csv has no rows yet" in r.stderr, r.stderr


def test_load_run_round_trip(column):
    res, out = column
    run = sph.load_run(out)
    assert run.summary == json.loads((out / "summary.json").read_text())
    assert run.config == res.config and run.summary["steps"] == 30
    assert [t for t, _ in run.snapshots] == sorted(t for t, _ in run.snapshots) and len(run.snapshots) >= 2
    last = run.snapshot(-1)
    assert last["x"].shape == res.fields["x"].shape == (2, res.fields["x"].shape[1])  # (dim, n)
    for name in ("x", "v", "p", "rho", "w", "kind", "gid"):
        assert np.array_equal(last[name], res.fields[name]), name
    assert run.walls is not None and meshio.read(run.walls).cells[0].type == "line"
    assert set(run.probes) == {"t", "bed_p", "bed_vx", "bed_vy"} and set(run.gauges) == {"t", "col_level"}
    assert run.probes["t"].size == run.history["t"].size == 31  # t = 0 and every step
    assert np.isfinite(run.probes["bed_p"]).all()
    assert abs(run.probes["bed_p"][0] / (1000.0 * 9.81 * 0.48) - 1.0) < 0.02  # hydrostatic at t = 0
    assert abs(run.gauges["col_level"][0] - 0.5) < 0.01  # the column's top
    assert np.all(run.history["n_particles"] == res.summary["n_particles"])
