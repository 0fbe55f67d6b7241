"""The public Python API (``import sphale.api as sph``); the CLI is a thin layer over it.

>>> import sphale.api as sph                                          # doctest: +SKIP
>>> cfg = sph.load_case("jet-plate", {"jet.speed": 20.0, "discretisation.dx": 0.004})
>>> res = sph.run(cfg, out_dir="runs/jet20")
>>> res.summary["wall_seconds"], res.fields["p"].max()
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from .cases import case_names, describe, get_case_module, register_case  # noqa: F401
from .cases.loading import load, load_case  # noqa: F401
from .config.load import describe_config  # noqa: F401
from .config.schema import Config, ConfigError  # noqa: F401
from .simulation import BlowUp, Interrupted, Progress, Result, Simulation  # noqa: F401

__all__ = ["load_case", "run", "resume", "cases", "show", "register_case", "Config", "ConfigError",
           "Result", "Progress", "BlowUp", "Interrupted", "Simulation"]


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
    return Simulation(cfg, out_dir, solver_cls=solver_cls, progress=progress, quiet=quiet,
                      threads=threads).run()


def resume(out_dir: str | Path, overrides: dict | list[str] | None = None,
           progress: Callable[[Progress], None] | None = None, quiet: bool = True,
           threads: int | None = None, *, solver_cls=None) -> Result:
    """Continue the run in ``out_dir`` from its checkpoint to ``time.t_end``.

    ``overrides`` may change keys of [time], [output], [scheme] and [dual_time]. The run
    continues bit for bit as if it had never stopped (when nothing is overridden).
    """
    return Simulation.from_checkpoint(out_dir, overrides, solver_cls=solver_cls, progress=progress,
                                      quiet=quiet, threads=threads).run()
