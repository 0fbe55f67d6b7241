"""Sphinx extension: how autodoc reads sphale's modules for the API reference.

1. Docstrings are read as the plain text they are written in.

The docstrings are written for ``help()`` and the source reader first: ``|v|`` is an absolute
value (reStructuredText would read a substitution), and the case protocol of
``sphale.cases.base`` is an aligned two-column list (reStructuredText would read an unexpected
indentation). This hook, run on every docstring autodoc reads, escapes the bars outside inline
literals and math, and turns an aligned two-column list into a literal block; nothing else is
changed.

2. A class is documented in the module that defines it only: a package or ``sphale.api`` that
re-exports it (``from .schema import Config``) lists it in its ``__all__`` but does not document
it a second time, so that a type named in a signature has one target.
"""
from __future__ import annotations

import re

#: inline literals and math roles, left untouched
_PROTECTED = re.compile(r"(``.+?``|:math:`[^`]*`|`[^`]*`_?)")
#: |x| with no space just inside the bars: an absolute value or a norm
_BARS = re.compile(r"(?<![\\|])\|(?=[^\s|])([^|\n]*?[^\s|\\])\|(?!\|)")


def _escape_bars(line: str) -> str:
    if line.lstrip().startswith(("|", "+-", "+=")):  # a table row
        return line
    parts = _PROTECTED.split(line)
    return "".join(p if i % 2 else _BARS.sub(r"\\|\1\\|", p) for i, p in enumerate(parts))


def _aligned_lists(lines: list[str]) -> list[str]:
    """A run of lines ``NAME   text`` (two columns, continuation lines indented to the second
    column) becomes a literal block."""
    out, i = [], 0
    col = re.compile(r"^(\s*)``[^`]+``\s+\S")
    while i < len(lines):
        m = col.match(lines[i])
        if not m:
            out.append(lines[i])
            i += 1
            continue
        indent = m.group(1)
        j = i
        block = []
        while j < len(lines) and (col.match(lines[j]) or
                                  (lines[j].startswith(indent + "    ") and lines[j].strip())):
            block.append(lines[j])
            j += 1
        has_continuation = any(not col.match(b) for b in block)
        if len(block) < 2 or not has_continuation:
            out.extend(block)
        else:
            if out and out[-1].strip():
                out.append("")
            out.append(indent + "::")
            out.append("")
            out.extend("    " + b for b in block)
            if j < len(lines) and lines[j].strip():
                out.append("")
        i = j
    return out


def _outside_blocks(lines: list[str]) -> list[str]:
    """Escape the bars of the prose only: not in literal blocks (``::``) nor directives
    (``.. math::``), whose content is indented below them."""
    out, block_indent = [], None
    for line in lines:
        indent = len(line) - len(line.lstrip())
        if block_indent is not None and (not line.strip() or indent > block_indent):
            out.append(line)
            continue
        block_indent = None
        out.append(_escape_bars(line))
        if line.rstrip().endswith("::") or line.lstrip().startswith(".. "):
            block_indent = indent
    return out


def fix(app, what, name, obj, options, lines):
    lines[:] = _aligned_lists(_outside_blocks(lines))


def skip_reexported_classes(app, what, name, obj, skip, options):
    if isinstance(obj, type) and what == "module":
        documented = getattr(app.env, "temp_data", {}).get("autodoc:module")
        if documented and getattr(obj, "__module__", documented) != documented:
            return True
    return None


def setup(app):
    app.setup_extension("sphinx.ext.autodoc")
    app.connect("autodoc-process-docstring", fix)
    app.connect("autodoc-skip-member", skip_reexported_classes)
    return {"parallel_read_safe": True, "parallel_write_safe": True, "version": "1"}
