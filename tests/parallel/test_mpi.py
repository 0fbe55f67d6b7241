"""Distributed runs (mpiexec -n 2 and -n 3) against one process: the same flow to round-off.

Each run is a separate `mpiexec ... python -m sphale run` (the optional extra ``mpi``: mpi4py and
MPICH); the checkpoints (the whole flow, gathered by rank 0) are compared particle by particle,
matched by id. Skipped where mpi4py or mpiexec is missing (install: pip install -e '.[mpi]').
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sphale.config.schema import ConfigError
from sphale.io.hdf5 import read_checkpoint
from sphale.parallel.decomposition import rcb

MPIEXEC = shutil.which("mpiexec", path=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))
try:
    import mpi4py  # noqa: F401
    HAVE_MPI = MPIEXEC is not None
except ImportError:
    HAVE_MPI = False
needs_mpi = pytest.mark.skipif(not HAVE_MPI, reason="mpi4py / mpiexec not installed (pip install -e '.[mpi]')")


def _run(ranks, out, *args, command="run", timeout=600):
    cmd = [sys.executable, "-m", "sphale", command, *args]
    if ranks > 1:
        cmd = [MPIEXEC, "-n", str(ranks)] + cmd
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    # its own process group: a hang is killed whole (ranks spin in MPICH's wait), not left behind
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         start_new_session=True)
    try:
        _, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        raise AssertionError(f"hung: no exit within {timeout} s: {' '.join(cmd)}") from None
    assert p.returncode == 0, err[-3000:]
    return json.loads((Path(out) / "summary.json").read_text())


def _compare(a_dir, b_dir):
    """(max relative difference per field over the particles, relative difference of the totals)."""
    a, b = (read_checkpoint(Path(d) / "checkpoint.h5") for d in (a_dir, b_dir))
    pa, pb = a.particles, b.particles
    oa, ob = np.argsort(pa["gid"]), np.argsort(pb["gid"])
    assert np.array_equal(pa["gid"][oa], pb["gid"][ob]), "not the same particles"
    assert a.step == b.step and a.t == b.t
    per = {}
    for f in ("x", "v", "rho", "p", "w", "m", "mv"):
        xa, xb = pa[f][..., oa], pb[f][..., ob]
        per[f] = float(np.abs(xa - xb).max() / max(np.abs(xa).max(), 1e-300))
    mass = float(pa["m"].sum())
    speed = float(np.sqrt((pa["v"] ** 2).sum(axis=0)).max())
    tot = {"mass": abs(float(pa["m"].sum() - pb["m"].sum())) / mass,
           # momentum against M U (its total is near zero in a closed box)
           "momentum": float(np.abs(pa["mv"].sum(axis=1) - pb["mv"].sum(axis=1)).max()) / (mass * speed)}
    return per, tot, a.counters, b.counters


@pytest.fixture(scope="module")
def tg_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("mpi_tg")
    args = ["--quiet", "--set", "taylor_green.n=20", "time.max_steps=200", "output.vtk=false"]
    for n in (1, 2, 3):
        _run(n, base / f"r{n}", "taylor-green", "--out", str(base / f"r{n}"), *args)
    return base


@needs_mpi
@pytest.mark.parametrize("ranks", [2, 3])
def test_taylor_green_distributed_matches_one_rank(tg_runs, ranks):
    per, tot, ca, cb = _compare(tg_runs / "r1", tg_runs / f"r{ranks}")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12 and tot["momentum"] <= 1e-12, tot
    assert ca["rebuilds"] == cb["rebuilds"]
    s = json.loads((tg_runs / f"r{ranks}" / "summary.json").read_text())
    assert s["ranks"] == ranks and s["status"] == "max_steps" and s["n_particles"] == 400


JET = ["--quiet", "--set", "discretisation.dx=0.003", "time.t_end=0.012", "jet.average_from=0.006", "output.vtk=false"]


@pytest.fixture(scope="module")
def jet_runs(tmp_path_factory):
    """The jet at B/10 (walls, inlet, outlets, plate probes): 200 steps, and to 0.012 s (667 steps)."""
    base = tmp_path_factory.mktemp("mpi_jet")
    for n in (1, 2, 3):
        _run(n, base / f"s{n}", "jet-plate", "--out", str(base / f"s{n}"), *JET, "time.max_steps=200")
    full = {n: _run(n, base / f"f{n}", "jet-plate", "--out", str(base / f"f{n}"), *JET) for n in (1, 2)}
    return base, full


@needs_mpi
@pytest.mark.parametrize("ranks", [2, 3])
def test_jet_distributed_matches_one_rank(jet_runs, ranks):
    base, _ = jet_runs
    per, tot, ca, cb = _compare(base / "s1", base / f"s{ranks}")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12 and tot["momentum"] <= 1e-12, tot
    for k in ("mass_in", "mass_out"):  # summed over the ranks
        assert abs(ca[k] - cb[k]) <= 1e-12 * ca[k], k
    assert ca["n_removed"] == cb["n_removed"] > 0


@needs_mpi
def test_jet_distributed_metrics(jet_runs):
    _, full = jet_runs
    one, two = full[1], full[2]
    assert two["status"] == "completed" and two["ranks"] == 2
    assert abs(two["e_cp"] - one["e_cp"]) <= 0.02 * one["e_cp"]
    assert abs(two["cp0"] - one["cp0"]) <= 1e-6
    assert abs(two["mass_balance"]) <= 1e-12  # the counters summed before the window records them
    assert two["wall_crossings"] == 0 and two["n_particles"] == one["n_particles"]


@needs_mpi
@pytest.mark.parametrize("case,args", [
    ("taylor-green", ["--quiet", "--set", "taylor_green.n=20", "output.vtk=false"]),  # particles cross the cuts
    ("jet-plate", JET),  # walls, inlet, outlets
])
def test_dual_time_distributed_matches_one_rank(tmp_path, case, args):
    """Dual time (pseudo-time iterations with norms summed over the ranks, the BDF2 history by
    particle id migrating with the particles): the same iterations per step and the same flow
    as one process. Without the history's migration a particle that changes rank takes one BDF1
    step: the Taylor-Green states then differ by far more than the bound below. (Round-off seeds
    grow: Taylor-Green's pressure differs by 1e-13, 1.4e-12, 5.9e-11 and 4.7e-8 of its maximum
    after 10, 30, 60 and 100 steps; hence 50 steps.)"""
    args = [*args, "time.integrator=dts", "dual_time.solver=pseudo_time", "time.max_steps=50"]
    one = _run(1, tmp_path / "d1", case, "--out", str(tmp_path / "d1"), *args)
    two = _run(2, tmp_path / "d2", case, "--out", str(tmp_path / "d2"), *args)
    per, tot, ca, cb = _compare(tmp_path / "d1", tmp_path / "d2")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12 and tot["momentum"] <= 1e-12, tot
    for k in ("pseudo_iterations_per_step", "dts_bdf2_steps", "dts_steps_not_converged", "dts_solver"):
        assert two[k] == one[k], k


@needs_mpi
def test_newton_krylov_distributed(tmp_path):
    """Dual time by Newton-Krylov: GMRES on the whole vectors on every rank. The finite-difference
    Jacobian products amplify the round-off of the residual by 1/eps (1e7), so the two runs are
    two solutions of each implicit step within its tolerance, not the same to round-off. (K_CFL 2:
    above it this box loses mass on one process too, particles crossing the periodic box within a
    step.) Measured after 40 steps: velocity within 3.7e-5 of its maximum, the same evaluations."""
    args = ["--quiet", "--set", "taylor_green.n=20", "output.vtk=false", "time.integrator=dts", "time.cfl=2",
            "dual_time.solver=newton_krylov", "time.max_steps=40"]
    one = _run(1, tmp_path / "a", "taylor-green", "--out", str(tmp_path / "a"), *args)
    two = _run(2, tmp_path / "b", "taylor-green", "--out", str(tmp_path / "b"), *args)
    per, tot, _, _ = _compare(tmp_path / "a", tmp_path / "b")
    assert two["dts_solver"] == one["dts_solver"] == "newton_krylov"
    assert two["dts_steps_not_converged"] == one["dts_steps_not_converged"] == 0
    assert tot["mass"] <= 1e-12 and tot["momentum"] <= 1e-12, tot
    assert per["v"] <= 1e-3 and per["x"] <= 1e-4, per  # measured 3.7e-5 and 6.0e-6
    assert two["pseudo_iterations_per_step"] == pytest.approx(one["pseudo_iterations_per_step"], rel=0.1)
    assert abs(two["kinetic_energy_ratio"] - one["kinetic_energy_ratio"]) <= 1e-4 * one["kinetic_energy_ratio"]


@needs_mpi
def test_resume_on_another_rank_count(jet_runs, tmp_path):
    base, full = jet_runs
    out = tmp_path / "jr"
    _run(2, out, "jet-plate", "--out", str(out), *JET, "time.max_steps=350")
    s = _run(3, out, str(out), "--quiet", command="resume")
    assert s["status"] == "completed" and s["ranks"] == 3 and s["steps"] == full[1]["steps"]
    assert abs(s["e_cp"] - full[1]["e_cp"]) <= 0.02 * full[1]["e_cp"]
    s1 = _run(1, out, str(out), "--quiet", "--set", "time.t_end=0.0125", command="resume")  # and back on one
    assert s1["status"] == "completed" and "ranks" not in s1


#: HAPR: the Taylor-Green box (particles cross the interface both ways all the time) and the
#: jet's stagnation box (the wall jets leave it and are de-refined). The Taylor-Green box without
#: the guards' motion correction: with it (the case has the motion correction) the round-off of
#: the sums' order grows by e every ~7 steps at this n = 20 (2 ranks against 1: 1.6e-12 after 100
#: steps, 5e-6 after 200; the same counters of every kind), which says nothing of the distribution;
#: the jet box runs the motion correction and the guards' on every rank count (JET_BOX_MOTION)
TG_BOX = ["--quiet", "--set", "taylor_green.n=20", "output.vtk=false", "refinement.guard_motion=false",
          'refinement.zones=[{shape="box",min=[0.25,0.25],max=[0.75,0.75]}]']
JET_BOX = ["--quiet", "--set", "discretisation.dx=0.003", "output.vtk=false",
           'refinement.zones=[{shape="box",min=[-0.06,-0.01],max=[0.06,0.045]}]']
JET_BOX_MOTION = [*JET_BOX, 'scheme.corrections=["motion"]']


@pytest.fixture(scope="module")
def refined_runs(tmp_path_factory):
    """120 steps of each refined case on 1, 2 and 3 ranks (on one rank: jet 500 refinements and
    160 de-refinements, Taylor-Green 390 and 30)."""
    base = tmp_path_factory.mktemp("mpi_hapr")
    out = {}
    for name, case, args in (("tg", "taylor-green", TG_BOX), ("jet", "jet-plate", JET_BOX_MOTION)):
        for n in (1, 2, 3):
            d = base / f"{name}{n}"
            out[name, n] = _run(n, d, case, "--out", str(d), *args, "time.max_steps=120")
    return base, out


@needs_mpi
@pytest.mark.parametrize("name", ["tg", "jet"])
@pytest.mark.parametrize("ranks", [2, 3])
def test_refined_distributed_matches_one_rank(refined_runs, name, ranks):
    """HAPR across rank boundaries (a daughter's mother, a mother's daughters, the donors of the
    guards and of new daughters, and the new mothers next to stale daughters on other ranks):
    the same refinements, de-refinements and daughters' ids, and the same flow, as one process."""
    base, s = refined_runs
    per, tot, ca, cb = _compare(base / f"{name}1", base / f"{name}{ranks}")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12 and tot["momentum"] <= 1e-12, tot
    one, many = s[name, 1], s[name, ranks]
    assert one["refinements"] > 0 and one["derefinements"] > 0
    for k in ("refinements", "derefinements", "n_particles_by_level", "n_guards", "n_hybrids", "n_dormant",
              "interpolations", "interpolation_misses", "rebuilds"):
        assert many[k] == one[k], k
    assert ca["rebuilds"] == cb["rebuilds"]


@needs_mpi
def test_refined_resume_on_another_rank_count(refined_runs, tmp_path):
    """A refined jet written by 2 ranks at step 60, resumed on 3 and on 1: the 120-step run."""
    base, _ = refined_runs
    out = tmp_path / "r"
    _run(2, out, "jet-plate", "--out", str(out), *JET_BOX_MOTION, "time.max_steps=60")
    shutil.copytree(out, tmp_path / "r1")
    _run(3, out, str(out), "--quiet", "--set", "time.max_steps=120", command="resume")
    _run(1, tmp_path / "r1", str(tmp_path / "r1"), "--quiet", "--set", "time.max_steps=120", command="resume")
    for d in (out, tmp_path / "r1"):
        per, tot, _, _ = _compare(base / "jet1", d)
        assert max(per.values()) <= 1e-9, per


@needs_mpi
@pytest.mark.parametrize("variant,args,steps", [
    # each level stepped at its own dt (the coarse level's fields interpolated in time by their
    # owners, the halo's copies exchanged). (Two nested half-space levels, B/10 -> B/40, 11,600
    # particles: the same to 1e-11 after 100 steps on 3 ranks, measured; 53 s, not in the suite.)
    ("per_level", [*JET_BOX, "refinement.time_stepping=per_level"], 100),
    ("dual_time", [*JET_BOX, "time.integrator=dts"], 50),
])
def test_refined_variants_distributed(tmp_path, variant, args, steps):
    one = _run(1, tmp_path / "a", "jet-plate", "--out", str(tmp_path / "a"), *args, f"time.max_steps={steps}")
    three = _run(3, tmp_path / "b", "jet-plate", "--out", str(tmp_path / "b"), *args, f"time.max_steps={steps}")
    per, tot, _, _ = _compare(tmp_path / "a", tmp_path / "b")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12 and tot["momentum"] <= 1e-12, tot
    assert three["n_particles_by_level"] == one["n_particles_by_level"] and three["refinements"] == one["refinements"]
    if variant == "dual_time":
        assert three["pseudo_iterations_per_step"] == one["pseudo_iterations_per_step"]


@needs_mpi
def test_peers_lookups_match_brute_force():
    """HAPR's collective look-ups (parallel/peers.py) on 3 ranks against the allgathered answers."""
    script = Path(__file__).parent / "peers_check.py"
    r = subprocess.run([MPIEXEC, "-n", "3", sys.executable, str(script)], capture_output=True, text=True,
                       timeout=300, env=dict(os.environ, NUMBA_NUM_THREADS="1"))
    assert r.returncode == 0, r.stderr[-2000:]
    rows = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(rows) == 3
    for row in rows:
        assert all(row.values()), row


# ---------------------------------------------------------------------- in-process units
def test_rcb_balances_and_owner_matches_boxes():
    rng = np.random.default_rng(3)
    x = rng.random((2, 5000)) * [[3.0], [1.0]]
    for size in (2, 3, 5):
        dec = rcb(x, size)
        own = dec.owner(x)
        counts = np.bincount(own, minlength=size)
        assert counts.max() - counts.min() <= 2, counts
        for q in range(size):  # each particle inside its owner's box, and in no other
            inside = np.all((x >= dec.lo[q][:, None]) & (x < dec.hi[q][:, None]), axis=0)
            assert np.array_equal(inside, own == q)
    # weights: the heavier half gets fewer particles
    w = np.where(x[0] < 1.5, 3.0, 1.0)
    dec = rcb(x, 2, weight=w)
    own = dec.owner(x)
    assert abs(w[own == 0].sum() - w[own == 1].sum()) <= 0.01 * w.sum()


def test_launcher_without_mpi4py_is_a_clear_error(monkeypatch):
    import sphale.parallel.comm as comm

    monkeypatch.setenv("PMI_SIZE", "2")
    monkeypatch.setitem(sys.modules, "mpi4py", None)  # import fails
    monkeypatch.setattr(comm, "_WORLD", None)
    with pytest.raises(ConfigError, match=r"pip install -e '\.\[mpi\]'"):
        comm.world()
    monkeypatch.delenv("PMI_SIZE")
    monkeypatch.delenv("OMPI_COMM_WORLD_SIZE", raising=False)
    monkeypatch.delenv("PMIX_RANK", raising=False)
    assert comm.world() is None  # no launcher: the serial path, mpi4py never imported


def test_a_rank_without_particles_is_a_clear_error():
    """More ranks than the flow can share: refused at the start, on every rank alike."""
    import sphale.api as sph
    from sphale.cases import get_case_module
    from sphale.parallel.solver import DistributedSolver

    class Comm:  # the partition reads only rank and size
        rank, size = 0, 100

    cfg = sph.load_case("taylor-green", {"taylor_green.n": 8, "output.vtk": False})
    solver = DistributedSolver(cfg, get_case_module(cfg.case.template), Comm())
    with pytest.raises(ConfigError, match=r"would get no particle \(64 particles in all\); run on fewer ranks"):
        solver.initial_state()


@needs_mpi
def test_bench_mpi_weak_smoke(tmp_path):
    """`sphale bench --mpi weak` runs a point per rank count and reports the efficiency."""
    out = tmp_path / "mpi.json"
    r = subprocess.run([sys.executable, "-m", "sphale", "bench", "--mpi", "weak", "--ranks", "1,2", "--per-rank",
                        "2000", "--steps", "2", "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    recs = json.loads(out.read_text())
    assert [x["ranks"] for x in recs] == [1, 2] and recs[0]["efficiency"] == 1.0
    assert recs[1]["halo_over_owned"] > 0 and recs[1]["halo_bytes_per_evaluation"] > 0
    assert set(recs[1]["message_seconds_per_step"]) >= {"state", "gradients", "build"}
    assert set(recs[1]["pass_seconds_per_step"]) >= {"fluxes", "gradients", "halo_state", "halo_gradients", "rebuild"}
    assert all(v >= 0.0 for v in recs[1]["pass_seconds_per_step"].values())
    assert "| 2 |" in r.stdout


@needs_mpi
def test_snapshots_one_piece_per_rank(tmp_path):
    """Each snapshot: a .pvtu naming one .vtu piece per rank (each rank writes its own), which
    the pvd lists and load_run reads back whole."""
    import sphale.api as sph

    out = tmp_path / "pv"
    _run(2, out, "taylor-green", "--out", str(out), "--quiet", "--set", "taylor_green.n=10", "time.max_steps=6")
    run = sph.load_run(out)
    assert len(run.snapshots) >= 2 and all(str(f).endswith(".pvtu") for _, f in run.snapshots)
    for _, f in run.snapshots:
        assert (f.parent / (f.stem + "_p0000.vtu")).is_file() and (f.parent / (f.stem + "_p0001.vtu")).is_file()
    snap = run.snapshot(-1)
    assert snap["x"].shape == (2, 100) and np.array_equal(np.sort(snap["gid"]), np.arange(100))


@needs_mpi
def test_dam_break_rebalances_and_matches_one_rank(tmp_path):
    """The collapsing column moves the load: the boxes are recomputed from the pair counts
    (``rebalances``), particles migrate, and the flow stays the one-process flow."""
    # a/20 (800 particles): rebalanced once by t = 0.2 s, as at the default a/40 (four times the
    # cost)
    args = ["--quiet", "--set", "time.t_end=0.2", "discretisation.dx=0.05", "output.vtk=false"]
    one = _run(1, tmp_path / "b1", "dam-break", "--out", str(tmp_path / "b1"), *args)
    two = _run(2, tmp_path / "b2", "dam-break", "--out", str(tmp_path / "b2"), *args)
    assert two["rebalances"] >= 1 and two["rebuilds"] == one["rebuilds"]
    per, tot, _, _ = _compare(tmp_path / "b1", tmp_path / "b2")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12 and tot["momentum"] <= 1e-12, tot


@needs_mpi
@pytest.mark.parametrize("case,args", [
    ("taylor-green-3d", ["taylor_green.n=12", "time.max_steps=40"]),
    ("jet-plate", ["case.dim=3", "jet.shape=plane", "discretisation.dx=0.0075", "time.max_steps=40",
                   "jet.average_from=0.0"]),  # periodic span, inlet, outlets, plate
])
def test_3d_distributed_matches_one_rank(tmp_path, case, args):
    one = _run(1, tmp_path / "a", case, "--out", str(tmp_path / "a"), "--quiet", "--set", "output.vtk=false", *args)
    two = _run(2, tmp_path / "b", case, "--out", str(tmp_path / "b"), "--quiet", "--set", "output.vtk=false", *args)
    per, tot, _, _ = _compare(tmp_path / "a", tmp_path / "b")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12 and tot["momentum"] <= 1e-12, tot
    for k in ("cp0", "plate_force_n", "kinetic_energy_ratio"):
        if k in one:
            assert abs(two[k] - one[k]) <= 1e-9 * abs(one[k]), k


@needs_mpi
def test_measurements_distributed(tmp_path):
    """forces.csv (a named wall group), probes.csv, gauges.csv and history.csv of 2 ranks: the
    one-process rows (sums over the ranks' particles), row for row; with checkpoints every 0.05 s
    of wall time, which the ranks' clocks alone would decide at different steps (a hang: the
    checkpoint gathers the flow)."""
    from sphale.io.tables import read_table

    case = str(Path(__file__).parents[1] / "data" / "mpi_tank.toml")
    for n in (1, 2):
        _run(n, tmp_path / f"r{n}", case, "--out", str(tmp_path / f"r{n}"), "--quiet", "--set",
             "output.checkpoint_every_seconds=0.05", timeout=120)
    for f in ("forces.csv", "probes.csv", "gauges.csv", "history.csv"):
        a, b = read_table(tmp_path / "r1" / f), read_table(tmp_path / "r2" / f)
        assert list(a) == list(b) and len(a["t"]) == len(b["t"]) > 100, f
        for k in a:
            scale = max(float(np.nanmax(np.abs(a[k]))), 1e-300)
            assert float(np.nanmax(np.abs(a[k] - b[k]))) <= 1e-9 * scale, (f, k)
    assert "tank_fx" in read_table(tmp_path / "r2" / "forces.csv")


@needs_mpi
@pytest.mark.parametrize("case,metrics", [
    ("jet-vane", ("force_along", "force_across", "torque")),  # a fixed circular-arc wall
    ("pelton-2d", ("mean_torque", "power", "efficiency")),  # a runner of buckets turning (moving curved walls)
])
def test_curved_walls_distributed(tmp_path, case, metrics):
    args = ["--quiet", "--set", "time.max_steps=300", "jet.average_from=0.001", "output.vtk=false"]
    one = _run(1, tmp_path / "a", case, "--out", str(tmp_path / "a"), *args)
    two = _run(2, tmp_path / "b", case, "--out", str(tmp_path / "b"), *args)
    per, tot, _, _ = _compare(tmp_path / "a", tmp_path / "b")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12, tot
    for k in metrics:  # the wall loads: sums over the ranks' fluid-wall pairs
        assert abs(two[k] - one[k]) <= 1e-9 * abs(one[k]), k
    assert abs(two["mass_balance"]) <= 1e-12


@needs_mpi
def test_a_rank_emptied_during_the_run_steps_on():
    """A rank whose particles all left (an outflow, a moving jet) takes its steps with none and
    gets particles back at a later build (then a rebalance: the load is uneven)."""
    script = Path(__file__).parent / "empty_rank.py"
    r = subprocess.run([MPIEXEC, "-n", "2", sys.executable, str(script)], capture_output=True, text=True,
                       timeout=300, env=dict(os.environ, NUMBA_NUM_THREADS="1"))
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {d["rank"]: d for d in json.loads(r.stdout.strip().splitlines()[-1])}
    assert rows[1]["emptied"] == 0 and rows[0]["emptied"] == 400
    assert rows[0]["now"] > 0 and rows[1]["now"] > 0 and rows[0]["total"] == 400
    assert abs(rows[0]["mass_ratio"] - 1.0) <= 1e-12


@needs_mpi
def test_no_slip_walls_distributed(tmp_path):
    """Plane Poiseuille flow (viscosity, no-slip walls, a periodic channel): a halo wall ghost
    takes its viscous velocity through the map B_g A_g^T its owner sends (its source is on the
    other rank)."""
    case = str(Path(__file__).parents[2] / "examples" / "poiseuille.toml")
    args = ["--quiet", "--set", "discretisation.dx=1e-4", "output.vtk=false"]
    one = _run(1, tmp_path / "a", case, "--out", str(tmp_path / "a"), *args)
    two = _run(2, tmp_path / "b", case, "--out", str(tmp_path / "b"), *args)
    per, tot, _, _ = _compare(tmp_path / "a", tmp_path / "b")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12, tot
    assert abs(two["max_speed"] - one["max_speed"]) <= 1e-9 * one["max_speed"]


@needs_mpi
def test_surface_walls_distributed(tmp_path):
    """3D surfaces (an STL tank read by a relative path, a sphere in it): their local mirrors made by
    the owners of their sources, as one process makes them (measured 6e-14 after 134 steps)."""
    import meshio

    c = np.array([[0.4 if i & 1 else 0.0, 0.3 if i & 2 else 0.0, 0.5 if i & 4 else 0.0] for i in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tri = np.array([t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))])
    meshio.write(tmp_path / "cube.stl", meshio.Mesh(c, [("triangle", tri)]), binary=False)
    case = tmp_path / "tank.toml"
    case.write_text("""[case]
name = "stl-tank"
template = "generic"
dim = 3
[fluid]
c0 = 20.0
gravity = [0.0, 0.0, -9.81]
[discretisation]
dx = 0.05
[time]
t_end = 0.2
[output]
vtk = false
[[fluid_blocks]]
min = [0.0, 0.0, 0.0]
max = [0.4, 0.3, 0.2]
hydrostatic = true
[[walls]]
shape = "mesh"
file = "cube.stl"
side = "inside"
name = "tank"
[[walls]]
shape = "sphere"
center = [0.2, 0.15, 0.05]
radius = 0.05
side = "outside"
""")
    one = _run(1, tmp_path / "a", str(case), "--quiet", "--out", str(tmp_path / "a"))
    two = _run(2, tmp_path / "b", str(case), "--quiet", "--out", str(tmp_path / "b"))
    per, tot, _, _ = _compare(tmp_path / "a", tmp_path / "b")
    assert max(per.values()) <= 1e-9, per
    assert tot["mass"] <= 1e-12, tot
    assert one["wall_crossings"] == two["wall_crossings"] == 0
