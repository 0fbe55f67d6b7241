"""The public Python API (``import sphale.api as sph``); the CLI is a thin layer over it.

>>> import sphale.api as sph                                          # doctest: +SKIP
>>> cfg = sph.load_case("jet-plate", {"jet.speed": 20.0, "discretisation.dx": 0.004})
>>> res = sph.run(cfg, out_dir="runs/jet20")
>>> res.summary["wall_seconds"], res.fields["p"].max()
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from .cases import case_names, describe, get_case_module, register_case  # noqa: F401
from .cases.loading import Config, load, load_case  # noqa: F401
from .config.load import describe_config  # noqa: F401
from .config.schema import ConfigError  # noqa: F401
from .simulation import BlowUp, Interrupted, Progress, Result, Simulation  # noqa: F401

__all__ = ["load_case", "run", "resume", "cases", "show", "register_case", "Config", "ConfigError",
           "Result", "Progress", "BlowUp", "Interrupted", "Simulation", "load_run", "RunData"]


def cases() -> dict[str, str]:
    """Available case names -> one-line description."""
    return {name: describe(name) for name in case_names()}


def show(name_or_path: str | Path, overrides: dict | list[str] | None = None) -> str:
    """The resolved configuration as commented TOML (what ``sphale show`` prints)."""
    return describe_config(load(name_or_path, overrides))


def run(cfg: Config | str | Path, out_dir: str | Path | None = None,
        progress: Callable[[Progress], None] | None = None, quiet: bool = True,
        threads: int | None = None, *, solver_cls=None) -> Result:
    """Run a configuration (or a case name / TOML path) to ``time.t_end``.

    Parameters
    ----------
    cfg : Config, case name or TOML path
    out_dir : folder for config.toml, summary.json, snapshots, checkpoint.h5; ``None`` runs
        in memory and writes nothing.
    progress : called with a :class:`Progress` after every step.
    quiet : ``False`` shows the progress bar and messages on stderr.
    threads : Numba threads.

    Returns
    -------
    Result
        ``.summary`` (dict, as summary.json) and ``.fields`` (NumPy arrays over the real
        particles: x, v, p, rho, w, m, mv, h, kind, level, gid, ...).

    Raises
    ------
    ConfigError, BlowUp, Interrupted
    """
    if not isinstance(cfg, Config):
        cfg = load_case(cfg)
    return Simulation(cfg, out_dir, solver_cls=solver_cls, progress=progress, terminal=_terminal(quiet),
                      threads=threads).run()


def resume(out_dir: str | Path, overrides: dict | list[str] | None = None,
           progress: Callable[[Progress], None] | None = None, quiet: bool = True,
           threads: int | None = None, *, solver_cls=None) -> Result:
    """Continue the run in ``out_dir`` from its checkpoint to ``time.t_end``.

    ``overrides`` may change keys of [time], [output], [scheme] and [dual_time]. The run
    continues bit for bit as if it had never stopped (when nothing is overridden).
    """
    return Simulation.from_checkpoint(out_dir, overrides, solver_cls=solver_cls, progress=progress,
                                      terminal=_terminal(quiet), threads=threads).run()


def _terminal(quiet: bool):
    """The progress bar and messages on stderr, or None (``quiet``)."""
    if quiet:
        return None
    from .terminal import Terminal

    return Terminal()


class RunData:
    """A run folder read back (:func:`load_run`).

    Attributes
    ----------
    dir : Path
    config : Config
        The resolved configuration of the run (config.toml).
    summary : dict
        summary.json (empty if the run wrote none yet).
    snapshots : list of (t, Path)
        The particle snapshots of snapshots.pvd, in time order.
    walls : Path or None
        snapshots/walls.vtu (line cells in 2D, quads in 3D).
    history, probes, gauges, crossings : dict of column name -> NumPy array, or None
        history.csv (``t``, ``kinetic_energy``, ``max_speed``, ``n_particles``, ``mass``,
        ``wall_crossings``), probes.csv (``t``, ``NAME_p``, ``NAME_vx``, ``NAME_vy``[, ``NAME_vz``]),
        gauges.csv (``t``, ``NAME_level``) and wall_crossings.csv (``t``, ``wall``, ``kind``,
        ``depth``, ``x``, ``y``[, ``z``]: the particles the walls' safety net put back); None where
        the file is absent.

    Layout: :meth:`snapshot` returns sphale's ``(dim, n)`` arrays for vectors (``x[0]`` are the
    x coordinates), as ``Result.fields`` does; the VTU files, and meshio's ``point_data``, hold
    ``(n, 3)`` arrays (z = 0 in 2D).
    """

    def __init__(self, out_dir: str | Path):
        import json

        from .cases.loading import config_from_toml
        from .io.tables import read_table
        from .io.vtk import read_pvd
        from .measure import CROSSINGS_FILE, GAUGES_FILE, HISTORY_FILE, PROBES_FILE
        from .simulation import CONFIG_FILE, PVD_FILE, SUMMARY_FILE, WALLS_FILE

        self.dir = Path(out_dir)
        path = self.dir / CONFIG_FILE
        if not path.is_file():
            raise ConfigError(f"not a run folder: {self.dir} (no {CONFIG_FILE})")
        self.config = config_from_toml(path.read_text())  # a user template's section known
        s = self.dir / SUMMARY_FILE
        self.summary = json.loads(s.read_text()) if s.is_file() else {}
        pvd = self.dir / PVD_FILE
        self.snapshots = [(t, self.dir / f) for t, f in read_pvd(pvd)] if pvd.is_file() else []
        self.walls = self.dir / WALLS_FILE if (self.dir / WALLS_FILE).is_file() else None
        self.history = read_table(self.dir / HISTORY_FILE)
        self.probes = read_table(self.dir / PROBES_FILE)
        self.gauges = read_table(self.dir / GAUGES_FILE)
        self.crossings = read_table(self.dir / CROSSINGS_FILE)

    def snapshot(self, which: int | str | Path = -1) -> dict:
        """One snapshot's fields as NumPy arrays: ``x`` and ``v`` ``(dim, n)``, ``p``, ``rho``,
        ``w``, ``kind``, ``level``, ``role``, ``parent``, ``gid`` ``(n,)`` (the names of
        ``Result.fields``). ``which``: an index into :attr:`snapshots` or a file path."""
        from .io.vtk import POINT_DATA, read_snapshot

        path = self.snapshots[which][1] if isinstance(which, int) else Path(which)
        mesh = read_snapshot(path)
        dim = int(self.config.case.dim)
        out = {"x": np.ascontiguousarray(mesh.points[:, :dim].T)}
        for vtu_name, name in POINT_DATA.items():
            arr = mesh.point_data.get(vtu_name)
            if arr is not None:
                out[name] = np.ascontiguousarray(arr[:, :dim].T) if arr.ndim == 2 else np.asarray(arr).copy()
        return out

    def __repr__(self):
        return (f"RunData({str(self.dir)!r}: {self.summary.get('status', 'no summary')}, "
                f"{len(self.snapshots)} snapshots)")


def load_run(out_dir: str | Path) -> RunData:
    """Read a run folder back: ``summary``, ``config``, ``snapshots`` [(t, path)],
    ``snapshot(i)`` (fields in sphale's ``(dim, n)`` layout, not meshio's ``(n, 3)``),
    ``history``, ``probes``, ``gauges`` (dicts of columns, or None). See :class:`RunData`.

    >>> run = sph.load_run("runs/water-column")                        # doctest: +SKIP
    >>> run.probes["bed_p"].max(), run.snapshot(-1)["v"].shape          # (dim, n)
    """
    return RunData(out_dir)
