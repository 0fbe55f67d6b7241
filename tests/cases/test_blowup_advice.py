"""A blow-up's advice fits its cause on real cases: too low a sound speed names fluid.c0, a step
too long does not (its wrecked pressures read as a low c0 on the blown-up state; the sound speed
is judged on the last good checkpoint) and advises a smaller time.cfl."""
import json

import pytest

import sphale.api as sph


def test_too_low_a_sound_speed_names_c0(tmp_path):
    cfg = sph.load_case("dam-break", {"fluid.c0": 3.0, "discretisation.dx": 0.05, "output.vtk": False})
    with pytest.raises(sph.BlowUp) as e:
        sph.run(cfg, out_dir=tmp_path)
    assert "likely cause: the pressure reaches" in str(e.value) and "set fluid.c0 >= 70.7" in str(e.value)
    assert "to retry with a smaller time step" not in str(e.value)


def test_a_step_too_long_advises_a_smaller_cfl_not_c0(tmp_path):
    cfg = sph.load_case("jet-plate", {"discretisation.dx": 0.003, "time.t_end": 0.01, "time.cfl": 3.0,
                                      "output.vtk": False})
    with pytest.raises(sph.BlowUp) as e:
        sph.run(cfg, out_dir=tmp_path)
    msg = str(e.value)
    assert "fluid.c0" not in msg, msg  # (the blown-up state's pressures: "set fluid.c0 >= 1.28e+03")
    assert f"to retry with a smaller time step: sphale resume {tmp_path} --set time.cfl=1.5" in msg
    assert "likely_causes" not in json.loads((tmp_path / "summary.json").read_text())
