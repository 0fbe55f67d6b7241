"""Checkpoints: one HDF5 file holding everything needed to continue a run bit for bit.

Layout of ``checkpoint.h5``::

    /particles/<field>     ParticleArrays.to_dict() arrays (real particles, exact dtypes)
    /case_state/<name>     the case's named arrays
    /counters/<name>       the solver's counters (0-d or 1-d; attr ``pytype`` float|int|list)
    /simulation/<name>     run-loop state (snapshot list, wall time, ...)
    attrs: t, step, case_name, config_toml (the resolved configuration), sphale_version,
           format

Writes go to a temporary file in the same folder, flushed and fsynced, then
``os.replace``-d over the old checkpoint, which is kept as ``checkpoint.prev.h5``: a crash
mid-write never destroys the last good checkpoint, and a checkpoint damaged later (a full disk,
a copy cut short) leaves the one before it to resume from.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config.schema import ConfigError

FORMAT = 1

#: the checkpoint before the last one, beside it (``checkpoint.prev.h5`` for ``checkpoint.h5``)
PREV_SUFFIX = ".prev"


class CheckpointError(ConfigError):
    """A checkpoint that cannot be read: empty, truncated, not sphale's, or of a newer format."""


def previous_path(path: str | Path) -> Path:
    """Where the checkpoint before ``path`` is kept."""
    path = Path(path)
    return path.with_name(path.stem + PREV_SUFFIX + path.suffix)


@dataclass
class Checkpoint:
    particles: dict
    t: float
    step: int
    case_state: dict
    counters: dict
    config_toml: str
    case_name: str
    simulation: dict = field(default_factory=dict)


def _put(group, name, value):
    if isinstance(value, bool):
        ds = group.create_dataset(name, data=np.array(value))
        ds.attrs["pytype"] = "bool"
    elif isinstance(value, int):
        ds = group.create_dataset(name, data=np.array(value, dtype=np.int64))
        ds.attrs["pytype"] = "int"
    elif isinstance(value, float):
        ds = group.create_dataset(name, data=np.array(value, dtype=np.float64))
        ds.attrs["pytype"] = "float"
    elif isinstance(value, (list, tuple)):
        ds = group.create_dataset(name, data=np.asarray(value))
        ds.attrs["pytype"] = "list"
    elif isinstance(value, str):
        ds = group.create_dataset(name, data=value)
        ds.attrs["pytype"] = "str"
    else:
        ds = group.create_dataset(name, data=np.asarray(value))
        ds.attrs["pytype"] = "array"


def _get(ds):
    kind = ds.attrs.get("pytype", "array")
    if isinstance(kind, bytes):
        kind = kind.decode()
    if kind == "str":
        v = ds[()]
        return v.decode() if isinstance(v, bytes) else str(v)
    arr = ds[...]
    if kind == "float":
        return float(arr)
    if kind == "int":
        return int(arr)
    if kind == "bool":
        return bool(arr)
    if kind == "list":
        return arr.tolist()
    return np.array(arr)


def write_checkpoint(path: str | Path, state, config_toml: str, case_name: str,
                     simulation: dict | None = None) -> None:
    """Write ``state`` (a solver State) atomically to ``path``."""
    import h5py

    from .. import __version__

    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["sphale_version"] = __version__
        f.attrs["t"] = float(state.t)
        f.attrs["step"] = int(state.step)
        f.attrs["case_name"] = case_name
        f.attrs["config_toml"] = config_toml
        g = f.create_group("particles")
        for name, arr in state.particles.to_dict().items():
            g.create_dataset(name, data=arr)
        g = f.create_group("case_state")
        for name, arr in (state.case_state or {}).items():
            _put(g, name, arr)
        g = f.create_group("counters")
        for name, value in (state.counters or {}).items():
            _put(g, name, value)
        g = f.create_group("simulation")
        for name, value in (simulation or {}).items():
            if isinstance(value, (dict, list)) and name.endswith("_json"):
                _put(g, name, json.dumps(value))
            else:
                _put(g, name, value)
        f.flush()
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    if path.is_file():  # the last one becomes the previous one (a hard link: no copy, no gap)
        prev, link = previous_path(path), path.with_name(f".{path.name}.prev.tmp")
        link.unlink(missing_ok=True)
        try:
            os.link(path, link)
        except OSError:  # a file system without hard links
            import shutil

            shutil.copy2(path, link)
        os.replace(link, prev)
    os.replace(tmp, path)


def read_checkpoint(path: str | Path) -> Checkpoint:
    """The checkpoint at ``path``; :class:`CheckpointError` (the file named, what is wrong with
    it) for one that is empty, truncated, foreign or of a newer format."""
    import h5py

    path = Path(path)
    what = "delete it and run again, or resume from a copy of the run folder"
    if path.is_file() and path.stat().st_size == 0:
        raise CheckpointError(f"damaged checkpoint {path}: the file is empty (0 bytes); {what}")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise CheckpointError(f"damaged checkpoint {path}: not a readable HDF5 file (truncated or corrupted: "
                              f"{e}); {what}") from None
    with f:
        fmt = f.attrs.get("format")
        if fmt is None or "particles" not in f or "config_toml" not in f.attrs:
            raise CheckpointError(f"not a sphale checkpoint: {path} (no format, particles or configuration "
                                  "inside)")
        if int(fmt) > FORMAT:
            raise CheckpointError(f"checkpoint {path} has format {int(fmt)}, written by a newer sphale "
                                  f"({f.attrs.get('sphale_version', '?')}); this one reads format {FORMAT} and "
                                  "older: update sphale to resume it")
        try:
            return _read(f)
        except (KeyError, OSError, ValueError) as e:
            raise CheckpointError(f"damaged checkpoint {path}: {type(e).__name__}: {e}; {what}") from None


def _read(f) -> Checkpoint:
    sim = {}
    for k, ds in f["simulation"].items():
        v = _get(ds)
        sim[k] = json.loads(v) if k.endswith("_json") else v
    return Checkpoint(
        particles={k: np.array(ds[...]) for k, ds in f["particles"].items()},
        t=float(f.attrs["t"]),
        step=int(f.attrs["step"]),
        case_state={k: _get(ds) for k, ds in f["case_state"].items()},
        counters={k: _get(ds) for k, ds in f["counters"].items()},
        config_toml=str(f.attrs["config_toml"]),
        case_name=str(f.attrs["case_name"]),
        simulation=sim,
    )
