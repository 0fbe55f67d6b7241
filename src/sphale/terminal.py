"""The terminal side of a run: its messages, the progress bar and the final message.

What ``sphale run`` (and ``sphale.api.run(..., quiet=False)``) shows; the run loop
(:class:`~sphale.simulation.Simulation`) calls a :class:`Terminal` it is given and knows nothing
of consoles.
"""
from __future__ import annotations

import math
import time


def duration(seconds: float) -> str:
    """Wall seconds as H:MM:SS, with the days in front past a day ("3 d 04:05:06")."""
    s = int(round(max(seconds, 0.0)))
    days, s = divmod(s, 86400)
    hms = f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"
    return f"{days} d {hms}" if days else hms


class Terminal:
    """Messages and the progress bar of one run on stderr (rich)."""

    def __init__(self):
        from rich.console import Console

        self.console = Console(stderr=True)

    def say(self, text: str) -> None:
        self.console.print(text, highlight=False)

    def bar(self, name: str, t_end: float, log_every: float) -> "Bar":
        return Bar(self.console, name, t_end, log_every)

    def final(self, summary, out_dir, stop, max_steps) -> None:
        self.say(final_message(summary, out_dir, stop, max_steps))


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def final_message(summary, out_dir, stop, max_steps) -> str:
    head = (f"[bold green]done[/bold green]: t = {summary['t']:.6g} s, {summary['steps']} steps, "
            f"{summary['wall_seconds']:.1f} s wall, "
            f"{summary['particle_steps_per_s']:.3g} particle-steps/s")
    if stop == "max_steps":
        head = (f"[bold yellow]stopped at time.max_steps = {max_steps}[/bold yellow]: "
                f"t = {summary['t']:.6g} s")
        if out_dir is not None:
            head += f"; continue with: sphale resume {out_dir}"
    skip = {"case", "template", "status", "versions", "threading_layer", "t", "steps",
            "wall_seconds", "particle_steps_per_s"}
    metrics = ", ".join(f"{k} = {_fmt(v)}" for k, v in summary.items()
                        if k not in skip and isinstance(v, (int, float)))
    lines = [head]
    if metrics:
        lines.append(f"  {metrics}")
    for w in summary.get("warnings", []):
        lines.append(f"  [bold yellow]warning[/bold yellow]: {w}")
    if summary.get("dts_substeps"):
        lines.append(f"  note: dual-time steps that did not converge were redone in halves: "
                     f"{summary['dts_substeps']} sub-steps (dts_substeps; time.cfl is too large for them)")
    bad = summary.get("dts_steps_not_converged", 0)
    if bad and not any("dual-time steps" in w for w in summary.get("warnings", [])):
        lines.append(f"  note: {bad} of {summary.get('steps', 0)} dual-time steps ended without reaching "
                     "dual_time.tol (below the share that makes it a warning)")
    if out_dir is not None:
        lines.append(f"  results in {out_dir}/ (summary.json, snapshots.pvd, history.csv, checkpoint.h5)")
    return "\n".join(lines)


class Bar:
    """Progress: simulated time, ETA, steps/s, particles, the case's live metric.

    On a terminal, a live rich bar. Elsewhere (a batch job's log, stderr redirected to a file)
    a live bar prints nothing until the end, so a plain line is written instead every
    ``output.log_every`` wall seconds (and one at the end).
    """

    def __init__(self, con, name: str, t_end: float, log_every: float):
        self._last = 0.0
        self._plain = not (con.is_terminal or con.is_jupyter)
        if self._plain:
            self._file = con.file
            self._name = name
            self._every = float(log_every)
            self._last = time.monotonic()  # the first line after log_every
            return
        from rich.progress import BarColumn, Progress, TextColumn

        self._p = Progress(
            BarColumn(bar_width=24),
            TextColumn("{task.fields[info]}"),
            console=con, transient=False, refresh_per_second=4,
        )
        self._task = self._p.add_task(name, total=t_end, info="starting")
        self._p.start()

    @staticmethod
    def info(p) -> str:
        eta = "-" if not math.isfinite(p.eta_s) else duration(p.eta_s)
        sps = "-" if not math.isfinite(p.steps_per_s) else f"{p.steps_per_s:.3g}"
        if p.by_level and len(p.by_level) > 1:
            parts = "+".join(str(c) for c in p.by_level)
            info = f"t {p.t:.4g}/{p.t_end:.4g} s  ETA {eta}  {sps} steps/s  {parts} particles (levels)"
        else:
            info = f"t {p.t:.4g}/{p.t_end:.4g} s  ETA {eta}  {sps} steps/s  {p.n_particles} particles"
        if p.n_inner:
            info += f"  {p.n_inner} it/step"
        if p.metric:
            info += f"  {p.metric[0]} {p.metric[1]:.4g}"
        return info

    def update(self, p, force: bool = False) -> None:
        now = time.monotonic()
        if self._plain:
            if self._every <= 0.0 or not (force or now - self._last >= self._every):
                return
            self._last = now
            done = 100.0 * p.t / p.t_end if p.t_end > 0 else 100.0
            wall = duration(p.wall_s)
            self._file.write(f"{self._name}: {done:5.1f} %  step {p.step}  wall {wall}  {self.info(p)}\n")
            self._file.flush()
            return
        if not force and now - self._last < 0.1:
            return
        self._last = now
        self._p.update(self._task, completed=p.t, info=self.info(p))

    def close(self) -> None:
        if not self._plain:
            self._p.stop()
