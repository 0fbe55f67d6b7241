"""Checkpoints: one HDF5 file holding everything needed to continue a run bit for bit.

Layout of ``checkpoint.h5``::

    /particles/<field>     ParticleArrays.to_dict() arrays (real particles, exact dtypes)
    /case_state/<name>     the case's named arrays
    /counters/<name>       the solver's counters (0-d or 1-d; attr ``pytype`` float|int|list)
    /simulation/<name>     run-loop state (snapshot list, wall time, ...)
    attrs: t, step, case_name, config_toml (the resolved configuration), sphale_version,
           format

Writes go to a temporary file in the same folder, flushed and fsynced, then
``os.replace``-d over the old checkpoint: a crash mid-write never destroys the last good
checkpoint.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = 1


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
    os.replace(tmp, path)


def read_checkpoint(path: str | Path) -> Checkpoint:
    import h5py

    with h5py.File(path, "r") as f:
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
