"""Helpers for the command-line tests: run ``sphale`` (real or with the fake solver)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))

import fake_solver  # noqa: E402

from sphale.cases import register_case  # noqa: E402

register_case("fake", fake_solver, toml=HERE / "fake.toml")


def env(**extra) -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), str(HERE)] +
                                      ([e["PYTHONPATH"]] if e.get("PYTHONPATH") else []))
    e.update({k: str(v) for k, v in extra.items()})
    return e


def sphale(*args, fake: bool = False, cwd=None, timeout: float = 600, extra_env=None,
           popen: bool = False):
    """Run the CLI in a subprocess; the fake solver and case with ``fake=True``."""
    cmd = [sys.executable, str(HERE / "fake_cli.py")] if fake else [sys.executable, "-m", "sphale.cli"]
    cmd += [str(a) for a in args]
    kw = dict(cwd=cwd or ROOT, env=env(**(extra_env or {})), stdout=subprocess.PIPE,
              stderr=subprocess.PIPE, text=True)
    if popen:
        return subprocess.Popen(cmd, **kw)
    return subprocess.run(cmd, timeout=timeout, **kw)


@pytest.fixture
def fake_env(monkeypatch):
    """Clear the fake solver's knobs for in-process runs."""
    for k in ("SPHALE_FAKE_BLOWUP_AT", "SPHALE_FAKE_FAIL_AT", "SPHALE_FAKE_SLEEP"):
        monkeypatch.delenv(k, raising=False)
    return monkeypatch
