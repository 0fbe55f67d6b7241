"""Sphinx extension: writes ``reference/configuration.md`` from the schema at each build.

The page is made from the module that ``python -m sphale.config.docs`` runs to write
``src/sphale/config/defaults.toml`` (``sphale.config.docs.docs_table``), so the reference cannot
drift from the code: one table per section of the case file (one per wall shape for
``[[walls]]``), then ``defaults.toml`` itself. The file is generated (not in git); it is only
rewritten when its text changes, so an unchanged schema does not trigger a rebuild.
"""
from __future__ import annotations

import typing
from pathlib import Path

HEADER = """\
# Configuration reference

Every key of a case file, generated from the schema when the documentation is built: sphale's
own sections (`src/sphale/config/schema.py`), then each built-in template's, declared by its
case module (`src/sphale/cases/`). `[]` marks an array of tables (`[[walls]]`, `[[probes]]`, ...);
*unset* means derived by the case module (its `resolve`) or optional; *required* keys have no
default. `sphale show CASE` prints the resolved value of every key of one case, with its origin;
how the layers combine (defaults, case file, `--set`, validation, derived values) is in
[Case files](../guide/case-files.md).

"""


def _sections():
    """[(section name, is_array, heading line, [(variant label, [rows])])], split from docs_table()."""
    from sphale.config import docs, schema

    rows = docs.docs_table().strip().splitlines()
    head, body = rows[:2], rows[2:]
    try:
        model = docs.Config
        out, i = [], 0
        for name, info in model.model_fields.items():
            is_array = typing.get_origin(info.annotation) is tuple
            prefix = f"{name}[]." if is_array else f"{name}."
            shapes = []
            for variant in schema.variants(info.annotation):
                n = len(list(docs._leaf_fields(variant, prefix)))
                shape = variant.model_fields.get("shape")
                label = f'shape = "{shape.default}"' if (shape is not None and name == "walls") else ""
                shapes.append((label, body[i:i + n]))
                i += n
            out.append((name, is_array, docs.section_doc(name, info), shapes))
        if i != len(body):
            raise ValueError("row count")
    except Exception:  # the schema's helpers changed: one table, still complete
        return head, [("all keys", False, "", [("", body)])]
    return head, out


def render() -> str:
    head, sections = _sections()
    text = [HEADER]
    for name, is_array, doc, variants in sections:
        title = f"[[{name}]]" if is_array else f"[{name}]"
        text.append(f"## `{title}`\n")
        if doc:
            text.append(doc.rstrip(".") + ".\n")
        for label, rows in variants:
            if not rows:
                continue
            if label and len(variants) > 1:
                text.append(f"### `{label}`\n")
            text.append("\n".join(head + rows) + "\n")
    text.append("## `defaults.toml`\n")
    text.append("The first layer of every configuration, generated from the same schema "
                "(`python -m sphale.config.docs`):\n")
    text.append("```{literalinclude} ../../src/sphale/config/defaults.toml\n:language: toml\n```\n")
    return "\n".join(text)


def write(app) -> None:
    path = Path(app.srcdir) / "reference" / "configuration.md"
    text = render()
    if not path.is_file() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def setup(app):
    app.connect("builder-inited", write)
    return {"parallel_read_safe": True, "parallel_write_safe": True, "version": "1"}
