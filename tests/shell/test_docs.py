"""The documentation: generated from the code where it can be, short where users start, and
free of history (that goes to CHANGELOG.md and the results folders)."""
from __future__ import annotations

import importlib.util
import re
from pathlib import Path

from conftest import ROOT
from sphale.config.docs import docs_table

DOCS = ROOT / "docs"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, DOCS / "_ext" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_configuration_reference_holds_every_key_of_the_schema():
    """The page make docs writes (docs/reference/configuration.md) has every row of the key table."""
    page = _load("config_reference").render()
    rows = docs_table().strip().splitlines()[2:]
    assert rows and all(row in page for row in rows)
    assert "literalinclude} ../../src/sphale/config/defaults.toml" in page


def test_api_reference_lists_every_module():
    """docs/reference/api.md is the one list of documented modules: a new module goes there."""
    listed = set(re.findall(r"^\s+(sphale[\w.]*)\s*$", (DOCS / "reference" / "api.md").read_text(), re.M))
    src = ROOT / "src"
    modules = set()
    for path in (src / "sphale").rglob("*.py"):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if parts[-1] != "__main__":
            modules.add(".".join(parts))
    assert not modules - listed, f"add to docs/reference/api.md: {sorted(modules - listed)}"
    assert not listed - modules, f"not modules of src/sphale: {sorted(listed - modules)}"


def test_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


def test_no_session_counts_or_cpu_models_in_the_users_text():
    """What was measured when, and on which CPU, stays in validation/results/ and benchmarks/results/."""
    banned = re.compile(r"session|zen 3|xeon", re.I)
    files = [ROOT / "README.md", *DOCS.rglob("*.md"), *(ROOT / "src").rglob("*.py")]
    generated = {DOCS / "reference" / "configuration.md"}
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in files if p not in generated and "generated" not in p.parts
            for i, line in enumerate(p.read_text().splitlines(), 1) if banned.search(line)]
    assert not hits, hits
