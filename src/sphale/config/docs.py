"""Regenerate the files derived from the schema: ``python -m sphale.config.docs``.

* ``src/sphale/config/defaults.toml`` (every key, commented)
* the key table of the documentation site's configuration reference (:func:`docs_table`, read
  by ``docs/_ext/config_reference.py`` when the site is built)

Both document the configuration of the built-in cases (:class:`sphale.cases.loading.Config`):
sphale's own sections, then each template's, headed by its schema's docstring.
"""
from __future__ import annotations

import sys
import typing

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from ..cases.loading import Config
from . import schema
from .load import DEFAULTS_PATH
from .schema import allowed, section_type, toml_value, unit_of, variants

SECTION_DOCS = {
    "case": "What the case is and which module builds it.",
    "fluid": "Weakly compressible fluid (Tait equation of state).",
    "discretisation": "Particle spacing and smoothing kernel.",
    "scheme": "SPH-ALE numerics: Riemann solver, MUSCL limiter, particle motion.",
    "time": "Time integration and stop criteria.",
    "dual_time": "Dual-time stepping (time.integrator = 'dts').",
    "neighbours": "Neighbour search.",
    "output": "Snapshots and checkpoints.",
    "fluid_blocks": "Generic template: boxes of fluid (array of tables, one [[fluid_blocks]] each).",
    "walls": "Generic template: walls (array of tables; shape segment | box | plane (mirror walls; slip free | "
             "no_slip) | arc | polyline (2D local-mirror walls, optionally moving); name: a load in forces.csv).",
    "inlets": "Generic template: inflow buffers (array of tables).",
    "outlets": "Generic template: particle sinks (array of tables).",
    "domain": "Generic template: particles leaving this box are removed (optional).",
    "periodic": "Generic template: periodic box (optional).",
    "refinement": "HAPR adaptive particle refinement: refined zones and their guard and hybrid bands.",
    "probes": "Any template: pressure and velocity probes, sampled into probes.csv (array of tables).",
    "gauges": "Any template: free-surface level gauges, sampled into gauges.csv (array of tables).",
}

# sections present in defaults.toml as live tables (the rest are commented examples)
_CORE = ("case", "fluid", "discretisation", "scheme", "time", "dual_time", "neighbours", "output")


def section_doc(name: str, info: FieldInfo) -> str:
    """The line that heads a section: sphale's own from SECTION_DOCS, a template's from its
    schema's docstring (the template module owns it)."""
    if name in SECTION_DOCS:
        return SECTION_DOCS[name]
    return " ".join((section_type(info.annotation).__doc__ or "").split())


def _field_comment(info: FieldInfo) -> str:
    unit = unit_of(info)
    parts = [info.description or ""]
    if unit:
        parts.append(f"[{unit}]")
    rule = allowed(info)
    if not rule.startswith("expected"):
        parts.append(f"({rule})")
    return " ".join(p for p in parts if p)


_EXAMPLE = {
    "fluid_blocks": {"min": (0.0, 0.0), "max": (0.5, 1.0), "velocity": (0.0, 0.0),
                     "hydrostatic": True},
    "walls": {"min": (0.0, 0.0), "max": (2.0, 1.5)},
    "inlets": {"min": (-0.1, 0.0), "max": (0.0, 0.2), "velocity": (1.0, 0.0)},
    "outlets": {"min": (3.0, 0.0), "max": (3.2, 1.0)},
    "domain": {"min": (-1.0, -1.0), "max": (4.0, 2.0)},
    "periodic": {"min": (0.0, 0.0), "max": (1.0, 1.0), "axes": (True, True)},
    "refinement.zones": {"shape": "half_space", "level": 1, "point": (0.0, 0.05), "normal": (0.0, -1.0)},
    "probes": {"name": "bed", "point": (0.5, 0.05)},
    "gauges": {"name": "mid", "start": (0.5, 0.0), "end": (0.5, 1.5)},
}


def defaults_toml(config: type[BaseModel] = Config) -> str:
    """The text of ``config/defaults.toml``, generated from the schema of ``config``."""
    out = ["# sphale defaults: the first configuration layer.",
           "#",
           "# Layers: this file -> the case TOML -> 'sphale run --set KEY=VALUE' -> schema",
           "# validation -> the case module's resolve(cfg) (derived values). Every key of the",
           "# schema appears here once with its unit and allowed values; keys shown commented",
           "# out have no default (unset: derived by the template, or required).",
           "# Generated from src/sphale/config/schema.py: `make docs` rewrites this file.", ""]
    for name, info in config.model_fields.items():
        section = section_type(info.annotation)
        is_array = typing.get_origin(info.annotation) is tuple
        live = name in _CORE
        c = "" if live else "# "
        out.append(f"# {'=' * 76}")
        out.append(f"# {section_doc(name, info)}")
        header = f"[[{name}]]" if is_array else f"[{name}]"
        out.append(f"{c}{header}")
        shapes = variants(info.annotation) if name == "walls" else [section]
        for vi, model in enumerate(shapes):
            if name == "walls":
                if vi:
                    out.append(f"# [[walls]]")
            for fname, finfo in model.model_fields.items():
                sub = section_type(finfo.annotation)
                if sub is not None and typing.get_origin(finfo.annotation) is tuple:
                    # an array of tables inside the section: a commented example table
                    out.append(f"# {fname}: {finfo.description}")
                    out.append(f"# [[{name}.{fname}]]")
                    example = _EXAMPLE.get(f"{name}.{fname}", {})
                    for k, fi in sub.model_fields.items():
                        out.append(f"# {k}: {_field_comment(fi)}")
                        out.append(f"# {k} = {toml_value(example[k]) if k in example else '(unset)'}")
                    continue
                out.append(f"# {fname}: {_field_comment(finfo)}")
                if finfo.is_required():
                    example = _EXAMPLE.get(name, {}).get(fname)
                    if example is None and name == "walls":
                        example = {"start": (0.0, 0.0), "end": (1.0, 0.0),
                                   "point": (0.0, 0.0), "normal": (0.0, 1.0), "center": (0.0, 0.5),
                                   "radius": 0.5, "start_angle": 180.0, "end_angle": 360.0,
                                   "points": ((0.0, 0.0), (1.0, 0.0))}.get(fname)
                    val = toml_value(example) if example is not None else "..."
                    out.append(f"# {fname} = {val}")
                elif finfo.default is None:
                    example = _EXAMPLE.get(name, {}).get(fname)
                    out.append(f"# {fname} = {toml_value(example) if example else '(unset)'}")
                else:
                    out.append(f"{c}{fname} = {toml_value(finfo.default)}")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _leaf_fields(model, prefix):
    """(dotted name, FieldInfo) of a section's fields, arrays of tables inside it expanded
    (``refinement.zones[].shape``)."""
    for fname, finfo in model.model_fields.items():
        sub = section_type(finfo.annotation)
        if sub is not None and typing.get_origin(finfo.annotation) is tuple:
            yield from _leaf_fields(sub, f"{prefix}{fname}[].")
        else:
            yield f"{prefix}{fname}", finfo


def docs_table(config: type[BaseModel] = Config) -> str:
    """A Markdown table of every key of ``config``: key, default, unit, meaning."""
    rows = ["| key | default | unit | meaning |", "|---|---|---|---|"]
    for name, info in config.model_fields.items():
        is_array = typing.get_origin(info.annotation) is tuple
        for model in variants(info.annotation):
            prefix = f"{name}[]." if is_array else f"{name}."
            for fname, finfo in _leaf_fields(model, prefix):
                if finfo.is_required():
                    d = "required"
                elif finfo.default is None:
                    d = "unset"
                else:
                    d = "`" + toml_value(finfo.default) + "`"
                if name == "walls" and fname == "shape":
                    d = f"`\"{finfo.default}\"`"
                rule = allowed(finfo)
                meaning = (finfo.description or "") + ("" if rule.startswith("expected")
                                                      else f" ({rule})")
                rows.append(f"| `{fname}` | {d} | {unit_of(finfo)} | "
                            f"{meaning.replace('|', '/')} |")
    return "\n".join(rows) + "\n"


def all_keys(config: type[BaseModel] = Config) -> list[str]:
    """Every dotted key these files document (:func:`sphale.config.schema.all_keys`)."""
    return schema.all_keys(config)


def main() -> int:
    DEFAULTS_PATH.write_text(defaults_toml())
    print(f"wrote {DEFAULTS_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
