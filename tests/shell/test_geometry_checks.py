"""A user's own case: geometry that cannot be right is refused before any computation, naming
the key (issue: 'a user's own cases'); the example case itself loads."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sphale.api as sph
from sphale.config.schema import ConfigError

COLUMN = str(Path(__file__).resolve().parents[2] / "examples" / "water_column.toml")


def test_the_example_loads():
    assert sph.load_case(COLUMN).fluid_blocks[0].max == (0.25, 0.5)


@pytest.mark.parametrize("over, key, words", [
    # a block entirely outside the 1 x 0.75 m tank
    ({"fluid_blocks.0.min": [2.0, 2.0], "fluid_blocks.0.max": [2.5, 2.5]}, "fluid_blocks.0", "outside"),
    # a block across the tank's right wall
    ({"fluid_blocks.0.min": [0.8, 0.0], "fluid_blocks.0.max": [1.2, 0.5]}, "fluid_blocks.0", "across"),
    # dx larger than the block: its one particle would lie outside it
    ({"discretisation.dx": 2.0}, "fluid_blocks.0", "less than discretisation.dx"),
    # two overlapping blocks
    ({"fluid_blocks": [{"min": [0.0, 0.0], "max": [0.25, 0.5]}, {"min": [0.2, 0.0], "max": [0.4, 0.3]}]},
     "fluid_blocks.1", "overlaps"),
    # a plane wall whose normal points away from the fluid
    ({"walls": [{"shape": "plane", "point": [0.0, 0.0], "normal": [0.0, -1.0]}]}, "walls.0.normal", "behind"),
    # a plane wall through the block
    ({"walls": [{"shape": "plane", "point": [0.0, 0.2], "normal": [0.0, 1.0]}]}, "fluid_blocks.0", "crosses"),
    # a section the template does not read
    ({"jet.speed": 20.0}, "jet", "read by the template jet_plate"),
])
def test_impossible_geometry_is_refused_with_its_key(over, key, words):
    with pytest.raises(ConfigError) as e:
        sph.load_case(COLUMN, over)
    assert e.value.key == key and words in str(e.value), str(e.value)


def test_blocks_that_meet_are_accepted():
    sph.load_case(COLUMN, {"fluid_blocks": [{"min": [0.0, 0.0], "max": [0.2, 0.5]},
                                            {"min": [0.2, 0.0], "max": [0.4, 0.3]}]})


def test_a_foreign_section_on_the_jet_is_refused():
    with pytest.raises(ConfigError) as e:
        sph.load_case("jet-plate", {"dam_break.column_width": 1.0})
    assert e.value.key == "dam_break"


def test_the_command_line_exits_2_naming_the_key():
    p = subprocess.run([sys.executable, "-m", "sphale", "run", COLUMN, "--set", "discretisation.dx=2.0"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "fluid_blocks.0" in (p.stderr + p.stdout)


def test_a_block_that_is_not_a_whole_number_of_dx_holds_all_its_water():
    """water_column.toml: 0.25 m at dx = 0.02 is 12.5 dx; the lattice of old dropped half a row
    (0.120 m^2 of the 0.125). The block is now filled exactly and the adjustment said."""
    from sphale.cases import generic

    cfg = sph.load_case(COLUMN)
    pa = generic.make_particles(cfg)
    n = pa.n_real
    assert abs(pa.w[:n].sum() - 0.25 * 0.5) < 1e-12
    x = pa.x[:, :n]
    assert x[0].min() > 0.0 and x[0].max() < 0.25 and x[1].max() < 0.5  # inside the block
    gaps = np.diff(np.unique(np.round(x[0], 12)))
    assert np.allclose(gaps, 0.25 / 13)  # 13 columns, evenly spread
    notes = generic.notes(cfg)
    assert len(notes) == 1 and "fluid_blocks.0" in notes[0] and "axis 0" in notes[0]
    # a whole number of dx: the plain lattice, nothing said
    whole = sph.load_case(COLUMN, {"fluid_blocks.0.max": [0.24, 0.5]})
    assert generic.notes(whole) == []
    assert np.isclose(generic.make_particles(whole).w[0], 0.02**2)


def _run(*args):
    return subprocess.run([sys.executable, "-m", "sphale", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def test_bad_output_folders_exit_2(tmp_path):
    """--out naming a file, or a place that cannot be written: a message, exit 2, no traceback."""
    f = tmp_path / "a_file"
    f.write_text("x")
    for out in (f, f / "sub"):
        p = _run("run", COLUMN, "--out", out, "--quiet", "--set", "time.max_steps=1")
        assert p.returncode == 2, p.stderr
        assert "--out" in p.stderr and "Traceback" not in p.stderr


def test_a_dam_break_template_file_has_the_builtin_geometry():
    """`template = "dam_break"` with nothing else is the built-in case (a 1 x 2 column, n^2 = 2,
    whose front Martin & Moyce measured); another column has no reference, and is told so."""
    from sphale.cases import dam_break

    mine = sph.load_case("dam-break", {"dam_break": {}})
    assert mine.dam_break == sph.load_case("dam-break").dam_break
    assert dam_break.has_reference(mine) and dam_break.notes(mine) == []
    low = sph.load_case("dam-break", {"dam_break.column_height": 0.6, "dam_break.column_width": 1.2})
    assert not dam_break.has_reference(low)
    assert "n^2 = 0.5" in dam_break.notes(low)[0]


def test_a_new_run_removes_the_case_outputs_of_the_last(tmp_path):
    """front.csv and front.png of an earlier run in the same folder do not stay beside a new
    run that will not write its own (one that blows up or is interrupted): the fresh folder
    loses them with the other files of the earlier run; a user's own files stay."""
    from sphale.simulation import Simulation

    for name in ("front.csv", "front.png", "summary.json", "notes.txt"):
        (tmp_path / name).write_text("old")
    sim = Simulation(sph.load_case("dam-break"), tmp_path)
    sim._prepare_out_dir(fresh=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.toml", "notes.txt", "snapshots"]
