"""Figures any run can have (``sphale plot DIR``): its time series against time, from the CSV
files in the run folder, into PNGs next to them (matplotlib, Agg backend).

* ``history.png``: kinetic energy and maximum speed (history.csv);
* ``probes.png``: pressure and speed at each probe (probes.csv);
* ``gauges.png``: free-surface level at each gauge (gauges.csv);
* ``forces.png``: every column of forces.csv against its first, when a case writes one.

A file that is missing or has no rows yet (an interrupted run, a run stopped before its first
checkpoint) is reported, not an error.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .io.tables import read_table
from .measure import GAUGES_FILE, HISTORY_FILE, PROBES_FILE

FORCES_FILE = "forces.csv"


def _figure(n_rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(n_rows, 1, figsize=(7, 2.6 * n_rows + 0.6), sharex=True, squeeze=False)
    return plt, fig, axes[:, 0]


def _save(plt, fig, axes, path):
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _names(cols, suffix):
    return [c[: -len(suffix)] for c in cols if c.endswith(suffix)]


def plot_run(out_dir, expect_probes: bool = False, expect_gauges: bool = False):
    """Draw the figures of the run in ``out_dir``. Returns (PNG paths written, what is missing:
    one line each). ``expect_probes`` / ``expect_gauges``: the case defines them, so their
    missing file is reported."""
    out = Path(out_dir)
    written, missing = [], []

    def table(name, expected=True):
        data = read_table(out / name)
        if data is None:
            if expected:
                missing.append(f"{name} is missing")
            return None
        if next(iter(data.values())).size == 0:
            missing.append(f"{name} has no rows yet (the run wrote none before it stopped)")
            return None
        return data

    hist = table(HISTORY_FILE)
    if hist is not None:
        plt, fig, axes = _figure(2)
        axes[0].plot(hist["t"], hist["kinetic_energy"])
        axes[0].set_ylabel("kinetic energy [J]")
        axes[1].plot(hist["t"], hist["max_speed"])
        axes[1].set_ylabel("max speed [m/s]")
        _save(plt, fig, axes, out / "history.png")
        written.append(out / "history.png")

    probes = table(PROBES_FILE, expect_probes)
    if probes is not None:
        plt, fig, axes = _figure(2)
        for name in _names(probes, "_p"):
            axes[0].plot(probes["t"], probes[f"{name}_p"], label=name)
            comps = [c for c in ("vx", "vy", "vz") if f"{name}_{c}" in probes]
            speed = np.sqrt(sum(probes[f"{name}_{c}"] ** 2 for c in comps))
            axes[1].plot(probes["t"], speed, label=name)
        axes[0].set_ylabel("pressure [Pa]")
        axes[1].set_ylabel("speed [m/s]")
        _save(plt, fig, axes, out / "probes.png")
        written.append(out / "probes.png")

    gauges = table(GAUGES_FILE, expect_gauges)
    if gauges is not None:
        plt, fig, axes = _figure(1)
        for name in _names(gauges, "_level"):
            axes[0].plot(gauges["t"], gauges[f"{name}_level"], label=name)
        axes[0].set_ylabel("level from start [m]")
        _save(plt, fig, axes, out / "gauges.png")
        written.append(out / "gauges.png")

    forces = table(FORCES_FILE, expected=False)
    if forces is not None:
        cols = list(forces)
        plt, fig, axes = _figure(1)
        for c in cols[1:]:
            axes[0].plot(forces[cols[0]], forces[c], label=c)
        axes[0].set_ylabel("force")
        _save(plt, fig, axes, out / "forces.png")
        written.append(out / "forces.png")
    return written, missing
