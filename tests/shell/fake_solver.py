"""A fake solver (and case template) for the run-loop tests.

It follows the solver contract of ``sphale.solver`` with a cheap, deterministic,
nonlinear toy dynamics, so the tests of the run loop (cadence, checkpoints, resume,
signals, blow-up) do not depend on the numerics. Knobs, read from the environment so
that subprocesses see them too:

``SPHALE_FAKE_BLOWUP_AT``  step number whose state gets a NaN density
``SPHALE_FAKE_FAIL_AT``    step number whose StepStatus is not ok
``SPHALE_FAKE_SLEEP``      seconds slept in each step (signal tests)
``SPHALE_FAKE_CROSSINGS``  every this many steps, one particle "put back" from behind the
                           fake's one wall (the plane y = 0, no name): counted and recorded
                           as the real solver's safety net does
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from sphale.particles.arrays import FLUID, ParticleArrays

NAME = "fake"
DESCRIPTION = "toy dynamics for the run-loop tests"


@dataclass
class State:
    particles: ParticleArrays
    t: float = 0.0
    step: int = 0
    case_state: dict = field(default_factory=dict)
    counters: dict = field(default_factory=dict)


@dataclass
class StepStatus:
    ok: bool
    dt: float
    n_inner: int = 0
    residual: float = 0.0
    message: str = ""


# ---------------------------------------------------------------- case module protocol
def resolve(cfg):
    upd = {}
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0
    if cfg.time.t_end is None:
        upd["time.t_end"] = 1.0
    return cfg.with_updates(upd) if upd else cfg


def make_particles(cfg):
    dx = cfg.discretisation.dx
    dim = cfg.case.dim
    blocks = cfg.fluid_blocks or ()
    xs = []
    for b in blocks:
        axes = [np.arange(lo + dx / 2, hi, dx) for lo, hi in zip(b.min, b.max)]
        grid = np.meshgrid(*axes, indexing="ij")
        xs.append(np.stack([g.ravel() for g in grid]))
    x = np.concatenate(xs, axis=1) if xs else np.zeros((dim, 0))
    pa = ParticleArrays.empty(dim, x.shape[1])
    n = x.shape[1]
    v = np.zeros((dim, n))
    v[0] = 0.3 * np.sin(3.0 * x[1])
    v[1] = -0.2 * np.cos(2.0 * x[0])
    pa.add(x, v, dx**dim, cfg.fluid.rho0, 0.0, cfg.discretisation.h_over_dx * dx, kind=FLUID)
    return pa


def boundaries(cfg):
    return None


def plot(out_dir):
    (out_dir / "fake_plot.txt").write_text("plotted\n")


# ---------------------------------------------------------------- solver
class Solver:
    def __init__(self, cfg, case):
        self.cfg = cfg
        self.case = case
        self.c0 = float(cfg.fluid.c0)
        self.dx = float(cfg.discretisation.dx)
        self.blowup_at = int(os.environ.get("SPHALE_FAKE_BLOWUP_AT", "-1"))
        self.fail_at = int(os.environ.get("SPHALE_FAKE_FAIL_AT", "-1"))
        self.sleep = float(os.environ.get("SPHALE_FAKE_SLEEP", "0"))
        self.crossings_every = int(os.environ.get("SPHALE_FAKE_CROSSINGS", "0"))
        if self.crossings_every:
            from types import SimpleNamespace

            from sphale.boundaries.walls import MirrorWall

            self.bnd = SimpleNamespace(walls=[MirrorWall(np.zeros(cfg.case.dim), np.eye(cfg.case.dim)[1])], curved=[],
                                       domain=None)
        self.crossing_events = None  # set by the measurements, as on the real solver
        self.prepared = 0
        self._scratch = None  # rebuilt by prepare(), like a neighbour list

    def initial_state(self):
        pa = self.case.make_particles(self.cfg)
        st = State(particles=pa, case_state={"hist": np.zeros(4), "count": np.array([0], np.int64)},
                   counters={"energy0": self._energy(pa), "mom0": [0.0] * pa.dim, "rebuilds": 0.0})
        self._rebuild(st)
        return st

    def _rebuild(self, state):
        pa = state.particles
        pa.x_ref[:, : pa.n_real] = pa.x[:, : pa.n_real]
        self._scratch = np.argsort(pa.x_ref[0, : pa.n_real], kind="stable")

    def prepare(self, state):
        self.prepared += 1
        self._scratch = np.argsort(state.particles.x_ref[0, : state.particles.n_real], kind="stable")

    def _energy(self, pa):
        return 0.5 * float((pa.real("m") * (pa.real("v") ** 2).sum(axis=0)).sum())

    def stable_dt(self, state):
        vmax = float(np.abs(state.particles.real("v")).max(initial=0.0))
        return self.cfg.time.cfl * self.dx / (self.c0 + vmax) * (1.0 + 0.1 * np.sin(state.step))

    def step(self, state, dt):
        if self.sleep:
            time.sleep(self.sleep)
        pa = state.particles
        n = pa.n_real
        x, v = pa.x[:, :n], pa.v[:, :n]
        order = self._scratch
        # a nonlinear, order-dependent update: exact floats depend on every input bit
        acc = -(x - 0.2) * (1.0 + 0.1 * np.sin(x[::-1] * v))
        acc[:, order] += 1e-3 * np.cumsum(v[:, order], axis=1) / (1 + np.arange(n))
        v += dt * acc
        x += dt * v
        pa.rho[:n] = self.cfg.fluid.rho0 * (1.0 + 1e-3 * np.sin(x[0] + state.t))
        pa.p[:n] = self.c0**2 * (pa.rho[:n] - self.cfg.fluid.rho0)
        pa.mv[:, :n] = pa.m[:n] * v
        if np.abs(x - pa.x_ref[:, :n]).max(initial=0.0) > 0.5 * self.dx:
            self._rebuild(state)
            state.counters["rebuilds"] += 1.0
        state.case_state["hist"] += np.array([dt, dt**2, float(v.sum()), float(x.sum())])
        state.case_state["count"] += 1
        state.t += dt
        state.step += 1
        if self.crossings_every and state.step % self.crossings_every == 0:
            state.counters["wall_crossings"] = state.counters.get("wall_crossings", 0.0) + 1.0
            if self.crossing_events is not None:
                from sphale.boundaries.inlet_outlet import crossing_rows

                i = state.step % n
                self.crossing_events.append(crossing_rows(state.t, 0, np.zeros(1, np.int64), [0.01 * dt],
                                                          pa.x[:, i:i + 1]))
        if state.step == self.blowup_at:
            pa.rho[n // 2] = np.nan
        if state.step == self.fail_at:
            return StepStatus(ok=False, dt=dt, message=f"fake failure at step {state.step}")
        return StepStatus(ok=True, dt=dt)

    def diagnose(self, state):
        pa = state.particles
        rho = pa.real("rho")
        if (rho < 0).any():
            i = int(np.argmin(rho))
            return f"negative density at gid {int(pa.gid[i])}, step {state.step}, t = {state.t}"
        return None

    def summary(self, state):
        return {"fake_energy": self._energy(state.particles),
                "hist_sum": float(state.case_state["hist"].sum())}

    def write_case_outputs(self, state, out_dir):
        np.savetxt(out_dir / "fake.csv", state.particles.real("x").T, delimiter=",")

    def live_metric(self, state):
        return ("E", self._energy(state.particles))
