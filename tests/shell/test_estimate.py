"""The size and cost check before any allocation (issue 44, sphale.estimate).

Quick: the refusals (a spacing that cannot fit, 2e-5 on the jet in under 5 s; 1e-30 and 1e300 said
without a traceback), the long-run question (batch: refused unless --yes or time.accept_long_runs;
a terminal: asked), the counts against the particles the cases make, the estimate in `sphale show`
and summary.json, and the estimated peak memory within 20 % of the measured one on a jet where the
particles weigh (B/120, a few steps). The wall times (and memory) of the jet, the round jet and a
refined jet to their end: tests/cases/test_estimate_accuracy.py (validation tier).
"""
from __future__ import annotations

import json
import resource
import time
from types import SimpleNamespace

import pytest

from conftest import sphale
from sphale import estimate as est
from sphale.cases import get_case_module
from sphale.cases.loading import load_case
from sphale.config.schema import ConfigError


def test_a_jet_that_cannot_fit_is_refused_at_once(tmp_path):
    """dx = 2e-5 on the jet (a typo for 2e-3): 16 million particles, refused in under 5 s before
    anything is allocated, with the estimate, the keys that set it and the machine's memory."""
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    r = sphale("run", "jet-plate", "--set", "discretisation.dx=2e-5", "--out", tmp_path / "run")
    elapsed = time.monotonic() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    assert r.returncode == 2, r.stderr
    # the process's own time (the interpreter and its imports included; 2.2 s of wall on an idle
    # machine): under 5 s; its wall time on a machine this test shares with others, under 15 s
    assert cpu < 5.0 and elapsed < 15.0, (cpu, elapsed)
    err = r.stderr
    assert "Traceback" not in err
    assert "cannot fit in memory" in err and "discretisation.dx" in err and "jet.width" in err
    assert "this machine has" in err and "GB" in err
    assert not (tmp_path / "run").exists()  # nothing written


@pytest.mark.parametrize("dx", ["1e-30", "1e300", "0", "-1", "nan", "inf", "1e-320"])
def test_absurd_spacings_are_said_not_raised(tmp_path, dx):
    r = sphale("run", "jet-plate", "--set", f"discretisation.dx={dx}", "--out", tmp_path / "run")
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "discretisation.dx" in r.stderr, r.stderr


def _args(**kw):
    return SimpleNamespace(**{"yes": False, "threads": None, **kw})


def test_a_run_of_days_asks_first(monkeypatch):
    """The issue's tank: dx = 0.001, t_end = 100 (160,000 particles, millions of steps): refused in a
    batch job unless --yes or time.accept_long_runs; asked in a terminal."""
    from sphale import cli

    cfg = load_case("hydrostatic", {"discretisation.dx": 0.001, "time.t_end": 100.0})
    e = est.estimate(cfg)
    assert e.fits() and e.long() and e.wall_s > 5 * 86400 and e.steps > 1e6
    monkeypatch.setattr("sys.stdin", SimpleNamespace(isatty=lambda: False))
    with pytest.raises(ConfigError, match="batch job .* --yes") as info:
        cli._check_cost(cfg, _args())
    assert info.value.key == "time.accept_long_runs"
    cli._check_cost(cfg, _args(yes=True))
    cli._check_cost(load_case("hydrostatic", {"discretisation.dx": 0.001, "time.t_end": 100.0,
                                              "time.accept_long_runs": True}), _args())
    monkeypatch.setattr("sys.stdin", SimpleNamespace(isatty=lambda: True))
    monkeypatch.setattr("builtins.input", lambda prompt: "n")
    with pytest.raises(ConfigError, match="answered no"):
        cli._check_cost(cfg, _args())
    monkeypatch.setattr("builtins.input", lambda prompt: "y")
    cli._check_cost(cfg, _args())


def test_a_long_run_in_batch_exits_2_with_the_estimate(tmp_path):
    r = sphale("run", "hydrostatic", "--set", "discretisation.dx=0.001", "time.t_end=100", "--out", tmp_path / "r")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "more than 24 h" in r.stderr and "--yes" in r.stderr and "particles" not in r.stdout
    assert not (tmp_path / "r").exists()


def _made(case, over):
    cfg = load_case(case, over)
    return cfg, get_case_module(cfg.case.template).make_particles(cfg)


@pytest.mark.parametrize("case,over,tol", [
    ("jet-plate", {"discretisation.dx": 0.003}, 0.02),  # the theory start: the steady jet
    ("jet-plate", {"discretisation.dx": 0.0015}, 0.02),
    ("jet-plate", {"discretisation.dx": 0.003, "jet.angle": 30.0}, 0.05),  # soft: the column and buffer
    ("jet-plate", {"case.dim": 3, "jet.shape": "round", "discretisation.dx": 0.00375}, 0.05),
    ("jet-plate", {"case.dim": 3, "discretisation.dx": 0.00375}, 0.03),
    ("jet-vane", {}, 0.03),
    ("pelton-2d", {}, 0.05),
    ("taylor-green", {"taylor_green.n": 40}, 0.0),
    ("taylor-green-3d", {"taylor_green.n": 12}, 0.0),
    ("dam-break", {"discretisation.dx": 0.05}, 0.0),
    ("hydrostatic", {}, 0.0),
    ("curved-tank", {}, 0.05),
    ("gresho", {}, 0.0),
    ("riemann-tube", {}, 0.0),
])
def test_the_count_is_the_particles_the_case_makes(case, over, tol):
    """The analytic count of the initial particles against make_particles' (no stepping)."""
    cfg, pa = _made(case, over)
    c = est.estimate(cfg).count
    initial = c.initial if c.initial is not None else c.real
    assert abs(initial - pa.n_real) <= tol * pa.n_real + 1, (initial, pa.n_real)
    if c.capacity is not None:
        assert c.capacity == pytest.approx(pa.capacity, rel=0.02, abs=300)


def test_the_refined_count_by_level():
    """HAPR below 1 B on the jet at B/10: the levels' material particles and the guards, hybrids and
    dormant mothers of the initial state against the estimate's (sampled zones and bands)."""
    from sphale.solver import Solver

    cfg = load_case("jet-plate", {"discretisation.dx": 0.003, "jet.refine_below": 0.03})
    c = est.estimate(cfg).count
    solver = Solver(cfg, get_case_module("jet-plate"))
    state = solver.initial_state()
    s = solver.summary(state)
    by = s["n_particles_by_level"]
    assert len(c.by_level) == len(by) == 2
    assert sum(c.by_level) == pytest.approx(sum(by), rel=0.05), (c.by_level, by)
    for a, b in zip(c.by_level, by):  # at B/10 the free streamlines widen the column below 1 B: 0.81 x on level 0
        assert a == pytest.approx(b, rel=0.25), (c.by_level, by)
    non = s["n_guards"] + s["n_hybrids"] + s["n_dormant"]
    assert c.nonmaterial == pytest.approx(non, rel=0.3), (c.nonmaterial, non)


def test_show_prints_the_estimate():
    r = sphale("show", "jet-plate", "--set", "discretisation.dx=2e-5")
    assert r.returncode == 0, r.stderr
    tail = r.stdout.split("# estimate", 1)[1]
    assert "fluid" in tail and "steps" in tail and "cannot fit" in tail
    r = sphale("show", "hydrostatic", "--set", "discretisation.dx=0.001", "time.t_end=100")
    assert "more than a day" in r.stdout


def _warm(tmp_path, *over, steps=1):
    """The run in its own process first: Numba's cache filled (a compiling run's peak is the
    compiler's, which the estimate leaves out: COMPILE_BYTES). ``steps``: the measured run's, so
    that every loop it calls (its last step's too) is compiled."""
    r = sphale("run", "jet-plate", "--threads", "1", "--set", *over, f"time.max_steps={steps}", "output.vtk=false",
               "--out", tmp_path / "warm")
    assert r.returncode == 0, r.stderr


def _run_compiled_nothing(out, *over, tries=3):
    """``sphale run jet-plate`` into ``out`` until a run compiles nothing (Numba's cache log: no
    'data saved'): under a parallel suite another worker may rewrite a cache index the warm-up
    filled, and a run that compiles measures the compiler's peak, which the estimate leaves out."""
    for _ in range(tries):
        r = sphale("run", "jet-plate", "--threads", "1", "--set", *over, "output.vtk=false", "--out", out,
                   extra_env={"NUMBA_DEBUG_CACHE": "1"})
        assert r.returncode == 0, r.stderr
        if "data saved" not in r.stdout:
            return r
    pytest.fail(f"every one of {tries} runs compiled some loop")


def test_summary_has_the_estimate_and_the_measured_peak(tmp_path):
    """A short jet: summary.json holds the estimate beside what was measured, and the start of the
    run prints it; its memory within 20 %, its count within 2 %."""
    _warm(tmp_path, "discretisation.dx=0.003", steps=20)
    r = _run_compiled_nothing(tmp_path / "r", "discretisation.dx=0.003", "time.max_steps=20")
    assert "estimate: about" in r.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    e = s["estimate"]
    assert e["particles"] == pytest.approx(s["n_particles"], rel=0.02)
    assert e["steps"] == s["steps"] == 20
    assert 0.8 < e["memory_mb"] / s["peak_rss_mb"] < 1.2


def test_memory_estimate_where_the_particles_weigh(tmp_path):
    """The 2D jet at B/120 (100,000 particles, 8 times as many slots: about half the peak), three
    steps: the estimated peak memory within 20 % of the measured RSS (measured 1.08 x:
    benchmarks/results/2026-12-25_estimate_accuracy.json)."""
    _warm(tmp_path, "discretisation.dx=0.003", steps=3)
    r = _run_compiled_nothing(tmp_path / "r", "discretisation.dx=0.00025", "time.max_steps=3")
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    data = s["peak_rss_mb"] - est.BASE_BYTES / est.MB
    assert data > 0.35 * s["peak_rss_mb"], s["peak_rss_mb"]  # the particles weigh
    ratio = s["estimate"]["memory_mb"] / s["peak_rss_mb"]
    print(f"estimated {s['estimate']['memory_mb']} MB, measured {s['peak_rss_mb']:.0f} MB: {ratio:.3f}")
    assert 0.8 < ratio < 1.2


def test_counts_and_bytes_are_finite_or_infinite_never_nan():
    for dx in (1e-30, 1e-60, 1e-99):
        cfg = load_case("jet-plate", {"discretisation.dx": dx})
        e = est.estimate(cfg)
        assert not e.fits() and e.bytes == float("inf") or e.bytes > 1e30
        with pytest.raises(ConfigError, match="cannot fit"):
            est.check(cfg)


def test_calibration_file_is_read(tmp_path, monkeypatch):
    from sphale.machine import cpu_model

    path = tmp_path / "cal.json"
    path.write_text(json.dumps({"cpu_model": cpu_model(), "step_s": 0.001,
                                "rk3": [{"dim": 2, "threads": 1, "rate": 1e9}]}))
    monkeypatch.setenv("SPHALE_CALIBRATION", str(path))
    table, step_s, source = est.rates(1)
    assert table[2] == 1e9 and step_s == 0.001 and str(path) in source
    path.write_text(json.dumps({"cpu_model": "another CPU", "rk3": [{"dim": 2, "threads": 1, "rate": 1e9}]}))
    table, step_s, source = est.rates(1)
    assert table[2] == est.RATE[2] and "constants" in source
