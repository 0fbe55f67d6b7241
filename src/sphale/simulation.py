"""The run loop (PyClaw ``Controller``): stop criteria, output cadence, checkpoints, signals.

It drives a solver through this contract (``sphale.solver``)::

    solver = Solver(cfg, case_module)
    state = solver.initial_state()        # State(particles, t, step, case_state, counters)
    solver.prepare(state)                 # after loading a checkpoint
    dt = solver.stable_dt(state)
    status = solver.step(state, dt)       # StepStatus(ok, dt, n_inner, message)
    solver.diagnose(state) -> str | None  # None if healthy
    solver.summary(state) -> dict
    solver.write_case_outputs(state, out_dir)
    solver.live_metric(state) -> (label, value) | None

Main loop, one iteration per step::

    1. a pending SIGINT/SIGTERM: checkpoint, stop (Interrupted)
    2. dt = stable_dt, clamped so that the last step ends exactly at time.t_end
    3. step; a failed status, a diagnose() message or a NaN stops the run (BlowUp),
       the last good checkpoint is kept
    4. snapshot when t passes k * output.snapshot_every
    5. history, probes and gauges when t passes k * output.probe_every (every step if unset;
       ``sphale.measure``), their rows appended to the CSV files at each checkpoint
    6. checkpoint every output.checkpoint_every_steps steps or checkpoint_every_seconds
    7. progress

Checkpoints are written at step boundaries only, so a resumed run continues bit for bit.
"""
from __future__ import annotations

import collections
import importlib
import json
import math
import os
import platform
import shutil
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .machine import cpu_model, peak_rss_mb
from . import __version__
from .config.schema import Config, ConfigError

CONFIG_FILE = "config.toml"
SUMMARY_FILE = "summary.json"
CHECKPOINT_FILE = "checkpoint.h5"
PREV_CHECKPOINT_FILE = "checkpoint.prev.h5"  # the one before (io/hdf5.py keeps it)
DAMAGED_CHECKPOINT_FILE = "checkpoint.damaged.h5"  # a damaged checkpoint set aside by a resume
RANKS_FILE = "ranks.json"  # a distributed run's ranks: pid and host of each (parallel/watchdog.py)
from .io.snapshots import PVD_FILE, SNAPSHOT_DIR, WALLS_FILE, Snapshots  # noqa: F401 (WALLS_FILE: api)

# sections that may change when resuming (numerics and output, never the geometry)
RESUME_SECTIONS = ("time", "output", "scheme", "dual_time")

_EPS = 1e-9


# ---------------------------------------------------------------------------
# Results and errors
# ---------------------------------------------------------------------------
@dataclass
class Progress:
    """What the progress callback receives after each step."""

    t: float
    t_end: float
    step: int
    dt: float
    n_particles: int
    wall_s: float
    steps_per_s: float
    eta_s: float  # estimated wall seconds left (nan before there is a rate)
    metric: tuple[str, float] | None = None
    n_inner: int = 0  # pseudo-iterations of the last step (dual time), 0 for explicit steps
    by_level: list | None = None  # HAPR: material particles per level (coarse first)


@dataclass
class Result:
    """A finished run: ``summary`` (as in summary.json) and ``fields`` (real particles)."""

    config: Config
    summary: dict
    fields: dict[str, np.ndarray]
    out_dir: Path | None
    state: Any = field(repr=False, default=None)

    @property
    def status(self) -> str:
        return self.summary.get("status", "")


class BlowUp(RuntimeError):
    """The solution became unphysical; the last good checkpoint is kept."""

    def __init__(self, message: str, step: int, t: float, checkpoint: Path | None):
        super().__init__(message)
        self.step, self.t, self.checkpoint = step, t, checkpoint


class Interrupted(Exception):
    """SIGINT/SIGTERM: a checkpoint was written at the last step boundary."""

    def __init__(self, message: str, signum: int, checkpoint: Path | None):
        super().__init__(message)
        self.signum, self.checkpoint = signum, checkpoint

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum)


# ---------------------------------------------------------------------------
# The run loop
# ---------------------------------------------------------------------------
class Simulation:
    """Run a resolved configuration to ``time.t_end`` (see module docstring).

    Parameters
    ----------
    cfg : Config
        The resolved configuration (``sphale.config.load``).
    out_dir : path or None
        Output folder; ``None`` runs in memory (no files, no checkpoints).
    solver_cls : class, optional
        Defaults to ``sphale.solver.Solver``; its module must define ``State``.
    progress : callable, optional
        Called with a :class:`Progress` after each step.
    terminal : optional
        Where the run's messages and progress bar go (:class:`sphale.terminal.Terminal`); None:
        nowhere.
    threads : int, optional
        Numba threads (a machine setting, not part of the case).
    """

    def __init__(self, cfg: Config, out_dir=None, *, solver_cls=None, progress: Callable | None = None,
                 terminal=None, threads: int | None = None, _checkpoint=None):
        from .cases import get_case_module
        from .parallel.comm import world

        self.comm = world()  # None on one process (no mpiexec): the serial path
        self.writer = self.comm is None or self.comm.rank == 0  # the rank that writes files and talks
        if not self.writer:
            terminal = None
        self.cfg = cfg
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.case_module = get_case_module(cfg.case.template)
        if solver_cls is None:
            from .solver import Solver as solver_cls
        self.solver_cls = solver_cls
        self.State = importlib.import_module(solver_cls.__module__).State
        self.progress_cb = progress
        self.terminal = terminal
        self.threads = threads
        self._ck = _checkpoint
        self.resume_warnings: list[str] = []  # a resume from the previous checkpoint says why
        self._signal: int | None = None
        # run-loop state (stored in checkpoints)
        self.snaps = Snapshots(self.out_dir, self.comm)  # the snapshot series (io/snapshots.py)
        self.snap_k = 0  # next snapshot time = snap_k * snapshot_every
        self.wall_before = 0.0  # wall seconds of earlier legs
        self.particle_steps_before = 0.0
        self.steps_this_leg = 0
        self.particle_steps = 0.0
        self.last_checkpoint: tuple[int, float] | None = None  # (step, t)
        self.meas = None  # Measurements (history, probes, gauges) of a run with an output folder
        self.estimate = None  # the size and cost estimate of a fresh run (sphale.estimate)
        self.ranks: list[dict] = []  # a distributed run's ranks: rank, pid, host (ranks.json)
        self._ck_pending: tuple[int, float] | None = None  # (a rank that does not write: see _checkpoint)

    # -- construction from a checkpoint -------------------------------------
    @classmethod
    def from_checkpoint(cls, out_dir, overrides=None, **kwargs) -> "Simulation":
        """Continue the run in ``out_dir`` from its checkpoint (``sphale resume``).

        ``overrides`` (dotted dict or KEY=VALUE list) may change keys of the sections
        time, output, scheme and dual_time. A run that stopped at ``time.max_steps``
        continues past it to ``time.t_end`` unless ``time.max_steps`` is overridden.
        """
        from .cases.loading import config_from_toml
        from .config.load import parse_overrides

        out_dir = Path(out_dir)
        if not out_dir.is_dir():
            raise ConfigError(f"run folder not found: {out_dir}")
        ck, warning = _read_checkpoint(out_dir)
        cfg = config_from_toml(ck.config_toml)
        upd = parse_overrides(overrides)
        bad = [k for k in upd if k.split(".", 1)[0] not in RESUME_SECTIONS]
        if bad:
            raise ConfigError(f"cannot change {', '.join(bad)} when resuming: only keys of "
                              f"{', '.join('[' + s + ']' for s in RESUME_SECTIONS)} may change "
                              "(the particles already exist)", bad[0])
        if cfg.time.max_steps is not None and ck.step >= cfg.time.max_steps \
                and "time.max_steps" not in upd:
            upd["time.max_steps"] = None
        if upd:
            cfg = cfg.with_updates(upd)
        sim = cls(cfg, out_dir, _checkpoint=ck, **kwargs)
        if warning:
            sim.resume_warnings.append(warning)
        return sim

    # -- messages -----------------------------------------------------------
    def _say(self, text: str) -> None:
        if self.terminal is not None:
            self.terminal.say(text)

    # -- paths --------------------------------------------------------------
    def _p(self, name: str) -> Path:
        assert self.out_dir is not None
        return self.out_dir / name

    def _prepare_out_dir(self, fresh: bool) -> None:
        if self.out_dir is None:
            return
        if self.out_dir.exists() and not self.out_dir.is_dir():
            raise ConfigError(f"bad output folder --out {self.out_dir}: it is a file; name a folder (it is "
                              "created if needed)", "--out")
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            probe = self._p(".sphale-write-test")
            probe.write_text("")
            probe.unlink()
        except OSError as e:
            raise ConfigError(f"bad output folder --out {self.out_dir}: cannot write there ({e.strerror}); "
                              "name a folder you can write to", "--out") from None
        if fresh:  # stale files of an earlier run would mix with this one
            from .measure import FILES

            case_files = tuple(getattr(self.case_module, "OUTPUTS", ()))  # its CSVs and figures
            for name in (CHECKPOINT_FILE, PREV_CHECKPOINT_FILE, DAMAGED_CHECKPOINT_FILE, SUMMARY_FILE, PVD_FILE,
                         CONFIG_FILE, *FILES, *case_files):
                self._p(name).unlink(missing_ok=True)
            shutil.rmtree(self._p(SNAPSHOT_DIR), ignore_errors=True)
        if self.comm is None:  # a distributed run's table of processes is not this run's (parallel/watchdog.py)
            self._p(RANKS_FILE).unlink(missing_ok=True)
        if self.cfg.output.vtk:
            self._p(SNAPSHOT_DIR).mkdir(exist_ok=True)
        tmp = self._p(CONFIG_FILE + ".tmp")
        tmp.write_text(self.cfg.to_toml())
        os.replace(tmp, self._p(CONFIG_FILE))

    # -- output ---------------------------------------------------------------
    def _out(self, state):
        """The state the outputs read: the whole flow (on the writing rank; None on the others,
        gathered from all: collective) in a distributed run, the state itself on one process."""
        if self.comm is None:
            return state
        return self._solver.gathered(state)

    def _snapshot(self, state) -> None:
        if self.out_dir is not None and self.cfg.output.vtk:
            self.snaps.write(state)

    def _write_walls(self, solver, state) -> None:
        """The walls' meshes (io/snapshots.py): fixed walls once per run folder, moving ones at
        every snapshot."""
        walls = self.snaps.set_walls(getattr(solver, "bnd", None))
        if self.out_dir is not None and self.cfg.output.vtk and walls:
            self.snaps.write_walls(self._out(state))

    def _flush_measurements(self, collective: bool = True) -> None:
        if self.meas is not None and self.out_dir is not None:
            self.meas.collect(collective)  # the put-backs since the last sample: a checkpoint must not lose them
            if self.writer:
                self.meas.flush(self.out_dir)
            else:  # the writing rank has the same rows
                for lines in self.meas.pending.values():
                    lines.clear()

    def _checkpoint(self, state) -> None:
        if self.out_dir is None:
            return
        from .io.hdf5 import write_checkpoint

        self._flush_measurements()  # first: the row counts the checkpoint stores are on disk
        full = self._out(state)
        if full is None:  # another rank writes it: on disk once the ranks meet again (the next step's start)
            self._ck_pending = (int(state.step), float(state.t))
            self._last_ck_wall = time.monotonic()
            return
        state = full
        sim = {
            "snapshots_json": [[t, f] for t, f in self.snaps.series],
            "snap_index": int(self.snaps.index),
            "snap_k": int(self.snap_k),
            "wall_seconds": float(self.wall_before + self._leg_wall()),
            "particle_steps": float(self.particle_steps_before + self.particle_steps),
        }
        if self.meas is not None:
            sim["measure_json"] = self.meas.state()
        write_checkpoint(self._p(CHECKPOINT_FILE), state, self.cfg.to_toml(), self.cfg.case.name, sim)
        self.last_checkpoint = (int(state.step), float(state.t))
        self._last_ck_wall = time.monotonic()

    def _notes(self) -> list[str]:
        """What the case module adjusted in the user's input (its ``notes(cfg)``), said at the
        start of the run and kept in summary.json ``notes``."""
        fn = getattr(self.case_module, "notes", None)
        return list(fn(self.cfg)) if fn is not None else []

    def _leg_wall(self) -> float:
        return time.monotonic() - self._t0

    def _summary(self, solver, state, status: str, message: str = "") -> dict:
        import numba

        wall = self.wall_before + self._leg_wall()
        psteps = self.particle_steps_before + self.particle_steps
        try:
            layer = numba.threading_layer()
        except ValueError:  # no parallel region has run yet
            layer = str(numba.config.THREADING_LAYER)
        out: dict[str, Any] = {"case": self.cfg.case.name, "template": self.cfg.case.template,
                               "status": status}
        full = self._out(state)
        if full is None:  # the writing rank reports
            return out
        state = full
        if self.comm is not None:
            out["ranks"] = self.comm.size
        if message:
            out["message"] = message
        notes = self._notes()
        if notes:
            out["notes"] = notes
        try:
            out.update(solver.summary(state))
        except Exception as e:  # a broken state must not hide the run's own report
            out["summary_error"] = f"{type(e).__name__}: {e}"
        if self.meas is not None:
            out.update(self.meas.summary())
            if self.meas.warnings():
                out["warnings"] = list(out.get("warnings", [])) + self.meas.warnings()
        if self.resume_warnings:
            out["warnings"] = list(out.get("warnings", [])) + self.resume_warnings
        if self.estimate is not None:
            out["estimate"] = self.estimate.as_dict()
        out.update({
            "t": float(state.t),
            "steps": int(state.step),
            "n_particles": int(out.get("n_particles", state.particles.n_real)),
            "wall_seconds": wall,
            "particle_steps_per_s": psteps / wall if wall > 0 else float("nan"),
            "peak_rss_mb": peak_rss_mb(),
            "threads": int(numba.get_num_threads()),
            "threading_layer": layer,
            "cpu_model": cpu_model(),
            "versions": _versions(),
        })
        return out

    def _write_summary(self, summary: dict) -> None:
        if self.out_dir is None or not self.writer:
            return
        tmp = self._p(SUMMARY_FILE + ".tmp")
        tmp.write_text(json.dumps(summary, indent=2, default=_json_default) + "\n")
        os.replace(tmp, self._p(SUMMARY_FILE))

    # -- signals --------------------------------------------------------------
    def _install_signals(self):
        if self.out_dir is None or threading.current_thread() is not threading.main_thread():
            return None

        def handler(signum, frame):
            if self._signal is not None:  # second signal: stop now, without checkpoint
                raise KeyboardInterrupt
            self._signal = signum

        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        return old

    @staticmethod
    def _restore_signals(old):
        if old:
            for s, h in old.items():
                signal.signal(s, h)

    # -- the loop -------------------------------------------------------------
    def run(self) -> Result:
        """Run to ``time.t_end`` (or ``time.max_steps``); see the module docstring."""
        if self.threads is not None:
            _set_threads(self.threads)
        self._t0 = time.monotonic()
        self._last_ck_wall = self._t0
        old = self._install_signals()
        try:
            return self._run()
        except Exception as e:
            if not isinstance(e, (ConfigError, BlowUp, Interrupted)) and self.out_dir is not None:
                e.add_note(self._resume_note())  # an error of the code's: what is left to resume from
            raise
        finally:
            if self.comm is not None:
                import sys

                from .parallel import watchdog

                if not watchdog.is_mpi_error(sys.exc_info()[1]):  # (an MPI error: a peer lost, the CLI looks)
                    watchdog.over()  # this rank's run is over: it says why itself, if it failed
            self._restore_signals(old)

    def _resume_note(self) -> str:
        if self.last_checkpoint is None:
            return "no checkpoint was written yet"
        s, t = self.last_checkpoint
        return f"the last checkpoint (step {s}, t = {t:.6g} s) is intact: sphale resume {self.out_dir}"

    def _watch_ranks(self) -> None:
        """A distributed run: every rank's pid and host in ranks.json, and the watchdog that names a
        rank stopping without a word (parallel/watchdog.py). Collective."""
        from .parallel import watchdog

        self.ranks = watchdog.start(self.comm, self.out_dir if self.writer else None)

    def _run(self) -> Result:
        cfg = self.cfg
        t_end = float(cfg.time.t_end)
        snap_every = float(cfg.output.snapshot_every or t_end / 20.0)
        max_steps = cfg.time.max_steps
        ck_steps = int(cfg.output.checkpoint_every_steps)
        ck_secs = float(cfg.output.checkpoint_every_seconds)

        # Size and cost, before anything is allocated (a run that cannot fit: ConfigError)
        if self._ck is None:
            from .estimate import check

            self.estimate = check(cfg, ranks=1 if self.comm is None else self.comm.size, threads=self.threads)
            self._say(f"[bold]sphale[/bold] {cfg.case.name}: estimate: {self.estimate.line()}")

        # Solver and initial state
        if self.comm is None:
            solver = self.solver_cls(cfg, self.case_module)
        else:
            from .parallel.solver import DistributedSolver

            solver = DistributedSolver(cfg, self.case_module, self.comm)
        self._solver = solver
        if self.out_dir is not None:
            from .measure import Measurements

            self.meas = Measurements(cfg, solver)
        if self._ck is None:
            if self.writer:
                self._prepare_out_dir(fresh=True)
            if self.comm is not None:
                self._watch_ranks()
            state = solver.initial_state()
            self._check_state(solver, state, "initial state")
            self._write_walls(solver, state)
            self.snap_k = 0
            self._snapshot(state)
            self.snap_k = 1
            if self.meas is not None:
                if self.writer:
                    self.meas.start(self.out_dir, fresh=True)
                self.meas.sample(state)
            self._checkpoint(state)
        else:
            if self.comm is not None:
                self._watch_ranks()
            state = self._restore(solver)
            if self.writer:
                self._prepare_out_dir(fresh=False)
            if self.meas is not None:  # rows written after the checkpoint are written again
                self.meas.load(self._ck.simulation.get("measure_json"), float(state.t))
                if self.writer:
                    self.meas.start(self.out_dir, fresh=False)
        n_all = state.particles.n_real if self.comm is None else solver.n_global
        ranks = "" if self.comm is None else f" on {self.comm.size} MPI ranks ({_ranks_line(self.ranks)})"
        self._say(f"[bold]sphale[/bold] {cfg.case.name}: {n_all} particles{ranks}, "
                  f"dim {cfg.case.dim}, t = {state.t:.6g} -> {t_end:.6g} s"
                  + (f", output {self.out_dir}" if self.out_dir else ""))
        for line in self._notes():
            self._say(f"  [bold]note[/bold]: {line}")
        for line in self.resume_warnings:
            self._say(f"  [bold yellow]warning[/bold yellow]: {line}")

        # Main loop
        bar = self.terminal.bar(cfg.case.name, t_end, cfg.output.log_every) if self.terminal is not None else None
        window: collections.deque = collections.deque(maxlen=64)
        window.append((time.monotonic(), state.t, state.step))
        metric = None
        by_level = None
        metric_wall = -1.0
        stop = "t_end"
        try:
            while state.t < t_end:
                if max_steps is not None and state.step >= max_steps:
                    stop = "max_steps"
                    break
                if self.comm is not None:  # one decision: every rank stops at the same step
                    sig = int(self.comm.max(float(self._signal or 0)))
                    self._signal = sig or None
                    if self._ck_pending is not None:  # the writing rank has written it
                        self.last_checkpoint, self._ck_pending = self._ck_pending, None
                if self._signal is not None:
                    self._interrupt(solver, state)

                dt = float(solver.stable_dt(state))
                if not (math.isfinite(dt) and dt > 0.0):
                    self._blowup(solver, state, f"stable_dt returned {dt!r}")
                remaining = t_end - state.t
                last = dt >= remaining * (1.0 - _EPS) or remaining - dt < 1e-6 * dt
                if last:
                    dt = remaining
                n = state.particles.n_real if self.comm is None else solver.n_global
                status = solver.step(state, dt)
                if not status.ok:
                    self._blowup(solver, state, status.message or "the solver step failed")
                if last and abs(state.t - t_end) <= _EPS * max(dt, abs(t_end)):
                    state.t = t_end  # t + (t_end - t) can be one ulp off
                self._check_state(solver, state, None)
                self.steps_this_leg += 1
                self.particle_steps += n

                if state.t >= (self.snap_k - _EPS) * snap_every or state.t >= t_end:
                    self._snapshot(state)
                    self.snap_k = int(math.floor(state.t / snap_every + _EPS)) + 1
                if self.meas is not None and self.meas.due(state.t, t_end):
                    self.meas.sample(state)

                now = time.monotonic()
                due_ck = bool((ck_steps and state.step % ck_steps == 0)
                              or (ck_secs and now - self._last_ck_wall >= ck_secs))
                if self.comm is not None and ck_secs:  # the ranks' clocks differ: one decision (a collective gather)
                    due_ck = self.comm.any(due_ck)
                if due_ck:
                    self._checkpoint(state)

                window.append((now, state.t, state.step))
                if self.progress_cb is not None or bar is not None:
                    if now - metric_wall > 0.5 and self.comm is None:  # (a rank's metric is not the flow's)
                        metric = solver.live_metric(state)
                        counts = getattr(solver, "level_counts", None)
                        by_level = counts(state) if counts is not None else None
                        metric_wall = now
                    p = _progress(window, state, t_end, dt, metric, self._leg_wall(), self._n_particles(solver, state))
                    p.n_inner = int(getattr(status, "n_inner", 0) or 0)
                    p.by_level = by_level
                    if bar is not None:
                        bar.update(p)
                    if self.progress_cb is not None:
                        self.progress_cb(p)
        finally:
            if bar is not None:
                try:
                    bar.update(_progress(window, state, t_end, 0.0, metric, self._leg_wall(),
                                         self._n_particles(solver, state)), force=True)
                except Exception:  # never mask the reason the loop ended
                    pass
                bar.close()

        # Final outputs
        if self.snaps.series and self.snaps.series[-1][0] != state.t:
            self._snapshot(state)
        if self.meas is not None and stop == "t_end" and self.meas.due(state.t, t_end):
            self.meas.sample(state)
        self._checkpoint(state)
        full = self._out(state) if self.out_dir is not None else None
        if self.out_dir is not None and full is not None:
            solver.write_case_outputs(full, self.out_dir)
        status = "completed" if stop == "t_end" else "max_steps"
        summary = self._summary(solver, state, status)
        if summary.get("warnings") and status == "completed":
            summary["status"] = "completed_with_warnings"  # never a plain success (README)
        self._write_summary(summary)
        if self.progress_cb is not None:
            self.progress_cb(_progress(window, state, t_end, 0.0, metric if self.comm else solver.live_metric(state),
                                       self._leg_wall(), self._n_particles(solver, state)))
        if self.terminal is not None:
            self.terminal.final(summary, self.out_dir, stop, max_steps)
        if self.comm is not None:
            full = self._out(state)
            state = full if full is not None else state
        return Result(config=cfg, summary=summary, fields=real_fields(state.particles),
                      out_dir=self.out_dir, state=state)

    def _restore(self, solver):
        from .particles.arrays import ParticleArrays

        ck = self._ck
        pa = ParticleArrays.from_dict(ck.particles)
        state = self.State(particles=pa, t=ck.t, step=ck.step, case_state=dict(ck.case_state),
                           counters=dict(ck.counters))
        solver.prepare(state)
        sim = ck.simulation
        self.snaps.series = [(float(t), str(f)) for t, f in sim.get("snapshots_json", [])]
        self.snaps.index = int(sim.get("snap_index", len(self.snaps.series)))
        self.snap_k = int(sim.get("snap_k", 0))
        self.wall_before = float(sim.get("wall_seconds", 0.0))
        self.particle_steps_before = float(sim.get("particle_steps", 0.0))
        self.last_checkpoint = (int(ck.step), float(ck.t))
        if self.out_dir is not None and self.cfg.output.vtk:
            self._write_walls(solver, state)
        if self.out_dir is not None and self.cfg.output.vtk and self.snaps.series:
            self.snaps.write_pvd()  # snapshots written after the checkpoint are rewritten by this leg
        return state

    def _n_particles(self, solver, state) -> int:
        """Every rank's particles (the flow's, not this rank's share)."""
        return int(state.particles.n_real if self.comm is None else solver.n_global)

    # -- failure paths ----------------------------------------------------------
    def _check_state(self, solver, state, when: str | None) -> None:
        msg = solver.diagnose(state)
        if msg is None:
            msg = _nan_message(state)
        if self.comm is not None and self.comm.any(msg is not None):  # a blow-up anywhere: every rank learns it
            msgs = self.comm.allgather(msg)
            bad = [(r, m) for r, m in enumerate(msgs) if m is not None]
            msg = None if not bad else bad[0][1] + (f" (on rank {bad[0][0]})" if bad[0][0] else "")
        if msg is not None:
            if when:  # (after the message's own "blow-up at step S, t = T s:", said once)
                head, sep, rest = msg.partition(": ")
                msg = f"{head}: {when}: {rest}" if sep and head.lower().startswith("blow-up") else f"{when}: {msg}"
            self._blowup(solver, state, msg)

    def _blowup(self, solver, state, msg: str):
        if not msg.lstrip().lower().startswith("blow-up"):
            msg = f"blow-up at step {state.step}, t = {state.t:.6g} s: {msg}"
        ck_path = None
        lines = [msg]
        fl = self.cfg.fluid
        whole = self._out(state)  # the whole flow's causes, not a rank's share (collective; None off rank 0)
        causes = [] if whole is None else _blowup_causes(whole, self._last_good_state(), float(fl.rho0),
                                                         float(fl.c0), float(fl.p0), self.cfg.time)
        lines += [f"  likely cause: {c}" for c in causes]
        self._flush_measurements(collective=False)  # the rows up to the blow-up (a resume cuts them back)
        if self.out_dir is not None:
            if self.cfg.output.vtk:
                try:  # the bad state, for inspection; not part of the series
                    from .io.vtk import write_vtu

                    if whole is not None:
                        write_vtu(self._p(f"{SNAPSHOT_DIR}/blowup.vtu"), whole.particles)
                    lines.append(f"  bad state written to {self._p(SNAPSHOT_DIR + '/blowup.vtu')}")
                except Exception:
                    pass
            summary = self._summary(solver, state, "blow-up", msg)
            if causes:
                summary["likely_causes"] = causes
            self._write_summary(summary)
            if self.last_checkpoint is not None:
                ck_path = self._p(CHECKPOINT_FILE)
                s, t = self.last_checkpoint
                lines.append(f"  last good checkpoint kept: {ck_path} (step {s}, t = {t:.6g} s)")
                step_only = all(c.startswith("time.cfl") for c in causes)  # no cause, or the step's
                if step_only:
                    from .report import retry_cfl

                    cfl = retry_cfl(self.cfg.time.integrator, float(self.cfg.time.cfl))
                    lines.append(f"  to retry with a smaller time step: sphale resume {self.out_dir} "
                                 f"--set time.cfl={cfl:g}")
        raise BlowUp("\n".join(lines), int(state.step), float(state.t), ck_path)

    def _last_good_state(self):
        """The state of the last checkpoint (read back; the writing rank), None without one."""
        if self.out_dir is None or self.last_checkpoint is None or not self.writer:
            return None
        try:
            from types import SimpleNamespace

            from .io.hdf5 import read_checkpoint
            from .particles.arrays import ParticleArrays

            ck = read_checkpoint(self._p(CHECKPOINT_FILE))
            return SimpleNamespace(particles=ParticleArrays.from_dict(ck.particles), counters=ck.counters)
        except Exception:  # unreadable: the blown-up state speaks
            return None

    def _interrupt(self, solver, state):
        signum = int(self._signal)
        name = signal.Signals(signum).name
        self._checkpoint(state)
        self._write_summary(self._summary(solver, state, "interrupted", f"{name} at step {state.step}"))
        raise Interrupted(f"{name} at step {state.step}, t = {state.t:.6g} s: checkpoint written, "
                          f"resume with: sphale resume {self.out_dir}", signum,
                          self._p(CHECKPOINT_FILE))


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------
def _ranks_line(ranks) -> str:
    """The ranks' processes for the start message: their pids in rank order on one host, or where
    to find them (ranks.json)."""
    hosts = sorted({r["host"] for r in ranks})
    if len(hosts) != 1:
        return f"on {len(hosts)} hosts; each rank's pid and host: ranks.json"
    pids = [str(r["pid"]) for r in ranks]
    shown = ", ".join(pids[:8]) + (", ..." if len(pids) > 8 else "")
    return f"pids {shown} in rank order on {hosts[0]}: ranks.json"


def _blowup_causes(state, good, rho0, c0, p0, time_cfg):
    """The likely causes (report.py): a time.cfl above the validated one; the sound speed judged on
    ``good``, the last good checkpoint's state where there is one (a step too long wrecks the
    pressures everywhere: they would read as too low a c0), else on the blown-up ``state``; the
    wall crossings up to the blow-up."""
    from .report import sound_speed_cause, time_step_cause, wall_crossing_cause

    try:
        return (time_step_cause(time_cfg.integrator, float(time_cfg.cfl))
                + sound_speed_cause(good if good is not None else state, rho0, c0, p0) + wall_crossing_cause(state))
    except Exception:  # a state too broken to read must not hide the blow-up's own message
        return []


def _read_checkpoint(out_dir: Path):
    """(checkpoint, warning) of a run folder: its checkpoint.h5, or, when that one is damaged or
    missing, the previous one (checkpoint.prev.h5) with a warning that says so; the damaged file
    is set aside as checkpoint.damaged.h5 (the next checkpoint must not keep it as the previous)."""
    from .io.hdf5 import CheckpointError, read_checkpoint

    path, prev = out_dir / CHECKPOINT_FILE, out_dir / PREV_CHECKPOINT_FILE
    if not path.is_file() and not prev.is_file():
        raise ConfigError(f"no checkpoint in {out_dir} (expected {path})")
    try:
        if not path.is_file():
            raise CheckpointError(f"{path} is missing")
        return read_checkpoint(path), None
    except CheckpointError as e:
        if not prev.is_file():
            raise
        try:
            ck = read_checkpoint(prev)
        except CheckpointError as e_prev:
            raise CheckpointError(f"{e}\n  and the previous one: {e_prev}") from None
        why = str(e)
        if path.is_file():
            os.replace(path, out_dir / DAMAGED_CHECKPOINT_FILE)
            why += f" (set aside as {DAMAGED_CHECKPOINT_FILE})"
    return ck, (f"resumed from the previous checkpoint {prev.name} (step {ck.step}, t = {ck.t:.6g} s): the last "
                f"one is damaged: {why}")


def real_fields(pa) -> dict[str, np.ndarray]:
    """Copies of every per-particle field over the real particles (x, v, p, rho, w, kind, ...)."""
    from .particles.arrays import FIELDS

    return {name: pa.real(name).copy() for name in FIELDS if name not in ("src", "ga", "gb")}


def _nan_message(state) -> str | None:
    pa = state.particles
    n = pa.n_real
    bad = np.zeros(n, dtype=bool)
    for name in ("x", "v", "rho", "p"):
        arr = pa.real(name)
        fin = np.isfinite(arr)
        bad |= ~(fin.all(axis=0) if arr.ndim == 2 else fin)
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[0])
    return (f"{int(bad.sum())} particle(s) with NaN/inf, first gid {int(pa.gid[i])} "
            f"at x = {pa.x[:, i].tolist()}")


def _progress(window, state, t_end, dt, metric, wall, n_particles) -> Progress:
    (w0, t0, s0), (w1, t1, s1) = window[0], window[-1]
    span = w1 - w0
    sps = (s1 - s0) / span if span > 0 else float("nan")
    rate = (t1 - t0) / span if span > 0 else 0.0
    eta = (t_end - state.t) / rate if rate > 0 else float("nan")
    return Progress(t=float(state.t), t_end=float(t_end), step=int(state.step), dt=float(dt),
                    n_particles=int(n_particles), wall_s=wall, steps_per_s=sps,
                    eta_s=eta, metric=metric)


def _set_threads(n: int) -> None:
    import numba

    top = int(numba.config.NUMBA_NUM_THREADS)
    if not 1 <= int(n) <= top:
        raise ConfigError(f"bad value for --threads {n}: allowed range [1, {top}] "
                          "(NUMBA_NUM_THREADS)")
    numba.set_num_threads(int(n))


def _versions() -> dict:
    import h5py
    import meshio
    import numba
    import pydantic

    return {"sphale": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "pydantic": pydantic.VERSION, "h5py": h5py.__version__,
            "meshio": meshio.__version__}


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)
