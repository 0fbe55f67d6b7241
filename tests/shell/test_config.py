"""Case files: layering, validation messages, `sphale show` / `sphale cases`, generated docs."""
import os
import shlex
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

from conftest import ROOT, sphale
from sphale.cases.loading import Config, load, load_case
from sphale.config.docs import all_keys, defaults_toml
from sphale.config.load import DEFAULTS_PATH, describe_config, parse_value
from sphale.config.schema import ConfigError

FAKE = ROOT / "tests" / "shell" / "fake.toml"


def write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------- generated files are current
def test_defaults_toml_is_generated_from_the_schema():
    assert DEFAULTS_PATH.read_text() == defaults_toml(), "run `make docs`"


def test_defaults_toml_mentions_every_key():
    text = DEFAULTS_PATH.read_text()
    for key in all_keys():
        leaf = key.rsplit(".", 1)[-1]
        assert f"{leaf} =" in text, key


# ---------------------------------------------------------------- layering
def test_layers_defaults_case_then_overrides():
    cfg = load_case("fake")
    assert cfg.fluid.rho0 == 1000.0  # defaults.toml
    assert cfg.discretisation.dx == 0.1  # case file
    assert cfg.output.snapshot_every == 0.02
    cfg = load_case("fake", ["discretisation.dx=0.05", "scheme.riemann=exact"])
    assert cfg.discretisation.dx == 0.05 and cfg.scheme.riemann == "exact"
    cfg = load_case(FAKE, {"time.t_end": 0.5, "output.snapshot_every": None})
    assert cfg.time.t_end == 0.5 and cfg.output.snapshot_every == pytest.approx(0.5 / 20)
    assert cfg.case.name == "fake" and cfg.fluid.gravity == (0.0, 0.0)


def test_override_values_are_toml_literals():
    assert parse_value("1e-3") == 1e-3
    assert parse_value("[0, -9.81]") == [0, -9.81]
    assert parse_value("true") is True
    assert parse_value("exact") == "exact"
    assert parse_value("none") is None


def test_config_is_frozen_and_round_trips():
    cfg = load_case("fake", ["walls.0.shape=box", "walls.0.min=[0,0]", "walls.0.max=[1,1]"])
    with pytest.raises(Exception):
        cfg.fluid.rho0 = 1.0
    assert Config.from_toml(cfg.to_toml()) == cfg
    new = cfg.with_updates({"fluid.c0": 100.0})
    assert new.fluid.c0 == 100.0 and cfg.fluid.c0 == 10.0
    with pytest.raises(ConfigError, match="read by the template jet_plate"):
        cfg.with_updates({"jet.speed": 20.0})  # a section this template would ignore
    flat = cfg.flat()
    assert flat["walls.0.max"] == (1.0, 1.0) and flat["discretisation.dx"] == 0.1
    with pytest.raises(ConfigError, match="h_over_dx"):
        cfg.with_updates({"discretisation.h_over_dx": 9.0})


def test_with_updates_on_a_loaded_case_derives_again():
    """The API's with_updates on what load_case resolved behaves as --set: the jet's derived
    sound speed, averaging window and end time follow the new speed (they stayed at the old
    speed's values, and the window began at t_end); explicit values are kept."""
    cfg = load_case("jet-plate")
    new = cfg.with_updates({"jet.speed": 20.0})
    same = load_case("jet-plate", {"jet.speed": 20.0})
    assert new == same and new.fluid.c0 == 200.0
    assert new.jet.average_from == pytest.approx(10 * 0.03 / 20) and new.jet.average_from < new.time.t_end
    kept = load_case("jet-plate", {"fluid.c0": 150.0}).with_updates({"jet.speed": 20.0})
    assert kept.fluid.c0 == 150.0
    # a configuration read back from a run is not derived again (it is what the run used)
    back = Config.from_toml(cfg.to_toml()).with_updates({"jet.speed": 20.0})
    assert back.fluid.c0 == cfg.fluid.c0


def test_a_user_template_declares_its_own_section(tmp_path, monkeypatch):
    """A template outside the package brings the schema of its section (SECTION, SCHEMA):
    the case file may hold it, bad values in it are refused with the key, `show` lists it, and
    a run's config.toml reads back."""
    pkg = tmp_path / "mytpl"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "bucket.py").write_text('''
from sphale.config.schema import F, Section
from sphale.cases import generic

SECTION = "bucket"


class BucketSection(Section):
    radius: float = F(0.1, "m", "bucket radius", gt=0)
    blades: int = F(20, "", "number of buckets", ge=1)


SCHEMA = BucketSection


def resolve(cfg):
    return generic.resolve(cfg)


make_particles = generic.make_particles
boundaries = generic.boundaries
''')
    monkeypatch.syspath_prepend(str(tmp_path))
    case = tmp_path / "pelton.toml"
    case.write_text((Path(__file__).resolve().parents[1] / "data" / "still_water.toml").read_text()
                    .replace('template = "generic"', 'template = "mytpl.bucket"') + "\n[bucket]\nradius = 0.25\n")
    cfg = load_case(str(case))
    assert cfg.bucket.radius == 0.25 and cfg.bucket.blades == 20
    assert Config.from_toml(cfg.to_toml()) == cfg
    with pytest.raises(ConfigError) as e:
        load_case(str(case), {"bucket.radius": -1.0})
    assert e.value.key == "bucket.radius"
    with pytest.raises(ConfigError) as e:
        load_case(str(case), {"bucket.radiu": 1.0})
    assert "bucket.radius" in str(e.value)  # the nearest valid key
    from sphale.config.load import describe_config
    assert "radius = 0.25" in describe_config(load(str(case)))
    # another template refuses the section
    with pytest.raises(ConfigError) as e:
        load_case("jet-plate", {"bucket.radius": 1.0})
    assert e.value.key == "bucket"


# ---------------------------------------------------------------- error messages (API)
@pytest.mark.parametrize("override, expected", [
    ("fluid.rho=3", "unknown key 'fluid.rho' (from --set); did you mean 'fluid.rho0'?"),
    ("time.dx=0.1", "did you mean 'discretisation.dx'?"),
    ("jett.speed=3", "unknown section [jett]; did you mean [jet]?"),
    ("scheme.limter=minmod", "did you mean 'scheme.limiter'?"),
    ("scheme.riemann=hllc", "allowed values: 'acoustic', 'exact', 'low_dissipation'"),
    ("discretisation.kernel=gauss", "allowed values: 'wendland_c2', 'cubic_spline'"),
    ("time.integrator=rk2", "allowed values: 'rk3', 'rk4', 'euler', 'dts'"),
    ("discretisation.h_over_dx=5", "allowed range [1.0, 3.0]"),
    ("jet.angle=85", "allowed range [0, 80)"),
    ("fluid.gamma=1", "allowed range > 1"),
    ("time.t_end=-1", "time.t_end = -1"),
    ("case.dim=4", "allowed values: 2, 3"),
    ("fluid.gravity=[0,0,-9.81]", "fluid.gravity"),
    ("walls.0.shape=circle", "allowed values: 'segment', 'box', 'plane'"),
    ("scheme.corrections=['motion','velocity']", "allowed values: 'motion', 'gradient'"),
])
def test_bad_overrides_name_the_key(override, expected):
    with pytest.raises(ConfigError) as e:
        load(FAKE, [override]) if "c0" not in override else load_generic([override])
    assert expected in str(e.value)


@pytest.mark.skipif(not (ROOT / "src/sphale/cases/generic.py").exists(),
                    reason="generic template not written yet")
def test_generic_case_must_give_c0(tmp_path):
    p = write(tmp_path, (ROOT / "examples/water_column.toml").read_text().replace("c0 = 35.0", ""))
    r = sphale("run", p, "--out", tmp_path / "out")
    assert_clean_error(r, 2, "fluid.c0")
    assert not (tmp_path / "out").exists()


def test_geometry_checks(tmp_path):
    base = FAKE.read_text()
    p = write(tmp_path, base + "[[inlets]]\nmin=[0,0]\nmax=[0.1,0.1]\nvelocity=[1.0,1.0]\n")
    with pytest.raises(ConfigError, match=r"inlets.0.velocity.*aligned with one axis"):
        load(p)
    p = write(tmp_path, base + "[[walls]]\nshape='box'\nmin=[1,0]\nmax=[0,1]\n")
    with pytest.raises(ConfigError, match=r"walls.0: min .* below max"):
        load(p)
    p = write(tmp_path, base.replace("[case]", "[case]\ndim = 3") +
              "[[walls]]\nshape='segment'\nstart=[0,0]\nend=[1,0]\n")
    with pytest.raises(ConfigError, match="fluid_blocks.0.min"):
        load(p)
    p = write(tmp_path, base + "[[walls]]\nshape='segment'\nstart=[0,0]\nend=[1,0]\nnormal=[0,1]\n")
    with pytest.raises(ConfigError, match=r"unknown key 'walls.0.normal' \(in .*case.toml\)"):
        load(p)


def test_unknown_case_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="unknown case 'fak'; did you mean 'fake'"):
        load("fak")
    with pytest.raises(ConfigError, match="case file not found"):
        load(tmp_path / "nope.toml")
    p = write(tmp_path, "[fluid\nrho0 = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load(p)


# ---------------------------------------------------------------- the same through the CLI
def assert_clean_error(r, code, *needles):
    assert r.returncode == code, r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.startswith("error: ")
    for n in needles:
        assert n in r.stderr, r.stderr


def test_cli_unknown_key_exit_2(tmp_path):
    p = write(tmp_path, FAKE.read_text().replace("c0 = 10.0", "c0 = 10.0\nrho = 998.0"))
    r = sphale("run", p, "--out", tmp_path / "out", fake=True)
    assert_clean_error(r, 2, "unknown key 'fluid.rho'", "did you mean 'fluid.rho0'?", str(p))
    assert not (tmp_path / "out").exists()  # refused before any compute


def test_cli_bad_value_exit_2(tmp_path):
    r = sphale("run", "fake", "--set", "scheme.limiter=superbee", "--out", tmp_path, fake=True)
    assert_clean_error(r, 2, "scheme.limiter", "'minmod', 'vanleer', 'vanalbada', 'none', "
                       "'unlimited'", "from --set")
    r = sphale("show", "fake", "--set", "time.cfl=-0.1", fake=True)
    assert_clean_error(r, 2, "time.cfl = -0.1", "allowed range > 0")


def test_cli_missing_file_exit_2(tmp_path):
    r = sphale("run", tmp_path / "missing.toml", fake=True)
    assert_clean_error(r, 2, "case file not found", "missing.toml")
    r = sphale("resume", tmp_path, fake=True)
    assert_clean_error(r, 2, "no checkpoint")
    r = sphale("show", "no-such-case")
    assert_clean_error(r, 2, "unknown case 'no-such-case'")


def test_cli_cases_lists_one_line_each():
    r = sphale("cases", fake=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert any(line.split()[0] == "fake" and "toy dynamics" in line for line in lines)
    import sphale.cases as reg

    for name in reg.BUILTIN:
        assert any(line.split()[0] == name for line in lines)


def test_cli_show_prints_every_key_with_unit_and_origin(tmp_path):
    r = sphale("show", "fake", "--set", "time.cfl=0.2", fake=True)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "rho0 = 1000.0" in out and "[kg/m^3]" in out and "(default)" in out
    assert "dx = 0.1" in out and "(case file)" in out
    assert "cfl = 0.2" in out and "(--set)" in out
    assert "snapshot_every = 0.02" in out
    for key in ("fluid.c0", "scheme.riemann", "time.integrator", "dual_time.tol", "neighbours.skin",
                "output.checkpoint_every_seconds"):
        assert f"{key.split('.')[1]} =" in out, key
    # the output is itself a valid case file that loads to the same configuration
    p = write(tmp_path, out, "shown.toml")
    assert tomllib.loads(out)["time"]["cfl"] == 0.2
    assert load_case(p) == load_case("fake", ["time.cfl=0.2"])


@pytest.mark.parametrize("case, change", [
    ("jet-plate", {"jet.width": 0.06}),
    ("jet-plate", {"jet.speed": 20.0, "jet.refine_below": 0.05}),
    ("taylor-green", {"taylor_green.n": 20}),
    ("dam-break", {"dam_break.column_height": 0.3}),
])
def test_a_saved_show_file_derives_again(tmp_path, case, change):
    """`sphale show CASE > my.toml`, then a change in my.toml, gives what --set gives on the
    built-in case: the derived keys (inlet height, plate length, dx, c0, the averaging window)
    are commented out in the saved file, not frozen at the old values."""
    p = write(tmp_path, describe_config(load(case)), "saved.toml")
    assert load_case(p) == load_case(case)
    assert load_case(p, change) == load_case(case, change)


def test_set_none_is_a_value_where_the_schema_allows_it():
    """--set scheme.limiter=none selects the first-order limiter; elsewhere 'none' unsets a key."""
    from sphale.config.load import parse_overrides

    assert parse_overrides(["scheme.limiter=none"]) == {"scheme.limiter": "none"}
    assert parse_overrides(["time.max_steps=none"]) == {"time.max_steps": None}


# ---------------------------------------------------------------- resolution of the lattice templates
# (case, count key, side length, default count): one rule for all, n or dx
LATTICE = [("taylor-green", "taylor_green.n", 1.0, 50), ("taylor-green-3d", "taylor_green.n", 1.0, 16),
           ("gresho", "gresho.n", 1.0, 50), ("riemann-tube", "riemann_problem.n", 1.0, 200)]


def _count(cfg, key):
    section, leaf = key.split(".")
    return getattr(getattr(cfg, section), leaf)


@pytest.mark.parametrize("case, key, side, default", LATTICE)
def test_lattice_resolution_from_dx_or_n(case, key, side, default):
    cfg = load_case(case)  # neither: the template's default count
    assert _count(cfg, key) == default and cfg.discretisation.dx == side / default
    cfg = load_case(case, {"discretisation.dx": side / 8})  # dx only: n derived
    assert _count(cfg, key) == 8 and cfg.discretisation.dx == side / 8
    cfg = load_case(case, {key: 10})  # n only: dx derived
    assert _count(cfg, key) == 10 and cfg.discretisation.dx == side / 10
    cfg = load_case(case, {key: 10, "discretisation.dx": 0.1})  # both, agreeing
    assert _count(cfg, key) == 10 and cfg.discretisation.dx == side / 10
    # the resolved configuration holds both; loaded again it resolves to itself
    assert load_case(case, cfg.flat() | {"case.name": cfg.case.name}) == cfg


@pytest.mark.parametrize("case, key, side, default", LATTICE)
def test_lattice_resolution_refuses_a_mismatch(case, key, side, default):
    with pytest.raises(ConfigError) as e:  # both, disagreeing
        load(case, [f"{key}=10", "discretisation.dx=0.05"])
    assert "discretisation.dx = 0.05" in str(e.value) and f"{key} = 10" in str(e.value)
    assert "disagree" in str(e.value)
    with pytest.raises(ConfigError) as e:  # side/dx not a whole number
        load(case, ["discretisation.dx=0.03"])
    assert "discretisation.dx = 0.03" in str(e.value) and "whole number" in str(e.value)
    assert e.value.key == "discretisation.dx"


def test_lattice_resolution_tolerates_rounding_only():
    """side/dx within 1e-6 (relative) of a whole number is accepted, beyond it refused."""
    assert load_case("taylor-green", {"discretisation.dx": 1.0 / 30 * (1 + 5e-7)}).taylor_green.n == 30
    with pytest.raises(ConfigError, match="whole number"):
        load_case("taylor-green", {"discretisation.dx": 1.0 / 30 * (1 + 5e-6)})


def test_cli_mismatched_dx_exit_2():
    r = sphale("show", "gresho", "--set", "gresho.n=20", "discretisation.dx=0.04")
    assert_clean_error(r, 2, "discretisation.dx = 0.04", "gresho.n = 20", "disagree")


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
@pytest.mark.parametrize("args, case, n_particles", [
    (["CASE=taylor-green"], "taylor-green", 2500),       # the README's example: not the jet's DX
    (["CASE=gresho", "DX=0.04"], "gresho", 625),         # DX given on the command line is passed
    ([], "jet-plate", None),
])
def test_make_run_passes_dx_to_the_jet_only(args, case, n_particles):
    """The command `make run ...` would run (make -n), and the configuration it resolves to."""
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    r = subprocess.run(["make", "-n", "run", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, text=True, timeout=60)  # not the variables of a parent make
    assert r.returncode == 0, r.stderr
    line = next(s for s in r.stdout.splitlines() if "sphale run" in s)
    words = shlex.split(line)
    words = words[words.index("run") + 1:]
    assert words[0] == case
    sets = [w for w in words[1:] if "=" in w]
    cfg = load_case(case, sets)
    if n_particles is None:  # the jet at B/20
        assert sets == ["discretisation.dx=0.0015"] and cfg.jet.width / cfg.discretisation.dx == 20
        return
    from sphale.cases import get_case_module

    assert get_case_module(cfg.case.template).make_particles(cfg).n_real == n_particles
