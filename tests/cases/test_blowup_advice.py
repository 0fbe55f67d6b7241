"""A blow-up's advice fits its cause on real cases: too low a sound speed names fluid.c0, a step
too long does not (its wrecked pressures read as a low c0 on the blown-up state; the sound speed
is judged on the last good checkpoint) and names time.cfl with the validated value."""
import json
import random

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
    assert "likely cause: time.cfl = 3 is above the validated K_CFL = 0.3 of the explicit rk3" in msg, msg
    assert f"to retry with a smaller time step: sphale resume {tmp_path} --set time.cfl=0.3" in msg
    causes = json.loads((tmp_path / "summary.json").read_text())["likely_causes"]
    assert len(causes) == 1 and causes[0].startswith("time.cfl = 3 ")


@pytest.mark.parametrize("seed", [0, 1])
def test_a_step_too_long_on_the_dam_break_names_the_cfl(tmp_path, seed):
    """Another case and a drawn K_CFL (RK3 on the dam break blew up from 1.5, ran at 1.0)."""
    cfl = round(random.Random(seed).uniform(2.0, 4.0), 2)
    cfg = sph.load_case("dam-break", {"discretisation.dx": 0.05, "time.cfl": cfl, "output.vtk": False})
    with pytest.raises(sph.BlowUp) as e:
        sph.run(cfg, out_dir=tmp_path)
    msg = str(e.value)
    assert f"likely cause: time.cfl = {cfl:g} is above the validated K_CFL = 0.3" in msg, msg
    assert "fluid.c0" not in msg, msg


def test_the_time_step_cause_only_above_the_validated_cfl():
    from sphale.report import time_step_cause

    assert time_step_cause("rk3", 0.3) == [] and time_step_cause("rk4", 0.1) == []
    assert time_step_cause("dts", 1.0) == [] and time_step_cause("dts", 0.5) == []
    assert "validated K_CFL = 1 of dual time" in time_step_cause("dts", 5.0)[0]
    assert "set time.cfl = 0.3" in time_step_cause("euler", 0.31)[0]


def test_the_retry_takes_the_validated_cfl_or_half():
    from sphale.report import retry_cfl

    assert retry_cfl("rk3", 3.0) == 0.3 and retry_cfl("dts", 5.0) == 1.0
    assert retry_cfl("rk3", 0.3) == 0.15 and retry_cfl("dts", 1.0) == 0.5 and retry_cfl("rk4", 0.2) == 0.1
