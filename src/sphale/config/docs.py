"""Regenerate the files derived from the schema: ``python -m sphale.config.docs``.

* ``src/sphale/config/defaults.toml`` (every key, commented)
* the key table of ``README.md`` (between ``<!-- keys:begin -->`` and ``<!-- keys:end -->``)
"""
from __future__ import annotations

import sys
from pathlib import Path

from .load import DEFAULTS_PATH
from .schema import defaults_toml, docs_table

BEGIN, END = "<!-- keys:begin -->\n", "<!-- keys:end -->"


def main(root: Path | None = None) -> int:
    DEFAULTS_PATH.write_text(defaults_toml())
    print(f"wrote {DEFAULTS_PATH}")
    root = root or Path(__file__).resolve().parents[3]
    readme = root / "README.md"
    if readme.is_file():
        text = readme.read_text()
        if BEGIN in text and END in text:
            head, rest = text.split(BEGIN, 1)
            _, tail = rest.split(END, 1)
            readme.write_text(head + BEGIN + docs_table() + END + tail)
            print(f"wrote the key table of {readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
