"""Every tutorial's commands, run as the page gives them (doctest-style), with a shorter end time.

Each page of docs/tutorials/ is read in order: its ```sh blocks are command lines (``sphale``,
``mpiexec -n N sphale``), its ```python blocks are scripts; both run in a temporary folder that
holds a copy of examples/, so the relative paths of the pages work and nothing is written into
the repository. ``SHORT`` gives, per page, the keys added to each ``sphale run`` (a shorter
``time.t_end``, a coarser dx where the page does not set one) and the literal replacements
(a ``time.t_end`` the page sets), so that the whole page runs in a minute or two; the commands,
the case files and the Python are the page's own. Blocks fenced as ``text`` are illustrations
and are not run. Marked slow: ``make validate``.
"""
from __future__ import annotations

import filecmp
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = ROOT / "docs" / "tutorials"
MPIEXEC = shutil.which("mpiexec", path=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))

#: page -> (keys appended to every `sphale run`, unless the command sets them; literal replacements)
SHORT = {
    "tank": ({"time.t_end": "0.05"}, {}),
    "vane": ({"time.t_end": "0.01", "jet.average_from": "0.005", "discretisation.dx": "0.003"}, {}),
    "refined-jet": ({"time.t_end": "0.002", "jet.average_from": "0.001"}, {}),
    "mpi": ({"time.t_end": "0.006"}, {"time.t_end=0.12": "time.t_end=0.012"}),
    "stl": ({"time.t_end": "0.01"}, {}),
}

FENCE = re.compile(r"^```(\w+)\s*\n(.*?)^```\s*$", re.M | re.S)


def blocks(page: Path) -> list[tuple[str, str]]:
    """(language, text) of the page's fenced sh and python blocks, in order."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(page.read_text()) if m.group(1) in ("sh", "python")]


def command(line: str, page: str) -> list[str] | None:
    words = shlex.split(line, comments=True)
    if not words:
        return None
    append, _ = SHORT[page]
    prefix = []
    if words[0] == "mpiexec":
        if MPIEXEC is None:
            pytest.skip("mpiexec not installed (pip install -e '.[mpi]')")
        prefix, words = [MPIEXEC, *words[1:3]], words[3:]
    assert words[0] == "sphale", f"a tutorial command that the test does not know how to run: {line}"
    words = [*prefix, sys.executable, "-m", "sphale", *words[1:]]
    if "run" in words[:len(prefix) + 4]:
        given = {w.split("=", 1)[0] for w in words if "=" in w}
        extra = [f"{k}={v}" for k, v in append.items() if k not in given]
        if extra:
            words += ["--set", *extra]
    return words


def run(cmd: list[str], cwd: Path, what: str) -> None:
    env = dict(os.environ, NUMBA_NUM_THREADS="1", MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(ROOT / "src"), *filter(None, [os.environ.get("PYTHONPATH")])]))
    r = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                       timeout=900, start_new_session=True)
    assert r.returncode == 0, f"{what} failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"


@pytest.mark.slow
@pytest.mark.parametrize("page", sorted(SHORT))
def test_tutorial_commands_run(page, tmp_path):
    path = PAGES / f"{page}.md"
    found = blocks(path)
    assert found, f"{path} has no sh or python block"
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    _, replace = SHORT[page]
    for lang, text in found:
        for a, b in replace.items():
            text = text.replace(a, b)
        if lang == "python":
            run([sys.executable, "-c", text], tmp_path, f"{page}.md python block:\n{text}")
            continue
        for line in text.splitlines():
            cmd = command(line, page)
            if cmd:
                run(cmd, tmp_path, f"{page}.md: {line}")
    # what the page's code writes into examples/ is what the repository ships
    cmp = filecmp.dircmp(ROOT / "examples", tmp_path / "examples")
    assert not cmp.diff_files, f"{page}.md writes examples/ files that differ from the repository's: {cmp.diff_files}"


def test_every_tutorial_page_is_run():
    pages = {p.stem for p in PAGES.glob("*.md")} - {"index"}
    assert pages == set(SHORT), "add the page to SHORT in tests/tutorials/test_tutorials.py"
