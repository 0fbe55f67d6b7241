"""Case registry: built-in cases (a module plus a TOML file of the same stem), user cases,
and the sections the built-in templates declare.

``BUILTIN`` maps a case name to its module under ``sphale.cases``; only cases whose module
file exists are listed, so the registry works while cases are being written.
"""
from __future__ import annotations

import difflib
import functools
import importlib
import tomllib
from pathlib import Path
from types import MappingProxyType, ModuleType

from ..config.schema import ConfigError

_HERE = Path(__file__).resolve().parent

_ALL_BUILTIN = {
    "taylor-green": "taylor_green",
    "taylor-green-3d": "taylor_green_3d",
    "gresho": "gresho",
    "riemann-tube": "riemann_tube",
    "jet-plate": "jet_plate",
    "hydrostatic": "hydrostatic",
    "dam-break": "dam_break",
    "curved-tank": "curved_tank",
    "jet-vane": "jet_vane",
    "pelton-2d": "pelton_2d",
}

# the built-in templates in the order of their sections in the configuration (sphale show,
# defaults.toml): jet-plate's [jet], which jet-vane and pelton-2d read too, first
_SECTION_ORDER = ("jet_plate", "taylor_green", "taylor_green_3d", "gresho", "riemann_tube", "hydrostatic",
                  "dam_break", "curved_tank", "jet_vane", "pelton_2d")

BUILTIN = {name: mod for name, mod in _ALL_BUILTIN.items() if (_HERE / f"{mod}.py").exists()}

# user cases: name -> (module or importable module name, TOML path or None)
_USER: dict[str, tuple[ModuleType | str, Path | None]] = {}

# template modules under sphale.cases (others there are helpers: base, lattice, ...)
_TEMPLATE_MODULES = set(_ALL_BUILTIN.values()) | {"generic"}


def register_case(name: str, module: ModuleType | str, toml: str | Path | None = None) -> None:
    """Make a case outside the package known by ``name`` (pyro2 ``add_problem``).

    ``module`` is a module object or an importable name; ``toml`` its case file (default: the
    ``.toml`` next to the module file, if there is one). The name then works as a case name
    (``sphale run NAME``) and as ``case.template``.
    """
    _USER[name] = (module, Path(toml) if toml is not None else None)


def case_names() -> list[str]:
    """Built-in case names, then the registered user cases."""
    return list(BUILTIN) + [n for n in _USER if n not in BUILTIN]


def builtin_toml_path(name: str) -> Path:
    """The case file of a built-in or registered case."""
    if name in _USER:
        module, toml = _USER[name]
        if toml is not None:
            return toml
        mod = module if isinstance(module, ModuleType) else importlib.import_module(module)
        if getattr(mod, "__file__", None):
            return Path(mod.__file__).with_suffix(".toml")
        raise ConfigError(f"case '{name}' has no TOML file: pass toml= to register_case")
    if name in BUILTIN:
        return _HERE / f"{BUILTIN[name]}.toml"
    raise ConfigError(_unknown("case", name, case_names()))


def describe(name: str) -> str:
    """One line for ``sphale cases``: the TOML's case.description (no module import)."""
    try:
        path = builtin_toml_path(name)
        with open(path, "rb") as f:
            data = tomllib.load(f)
        return str(data.get("case", {}).get("description", "")) or "(no description)"
    except (OSError, tomllib.TOMLDecodeError, ConfigError):
        return "(case file not written yet)"


def _templates() -> list[str]:
    mods = sorted(m for m in _TEMPLATE_MODULES if (_HERE / f"{m}.py").exists())
    return case_names() + [m for m in mods if m not in BUILTIN.values()]


def _unknown(what: str, name: str, known: list[str]) -> str:
    near = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    hint = f"; did you mean '{near[0]}'?" if near else ""
    return f"unknown {what} '{name}'{hint} (known: {', '.join(known) or 'none'})"


def _builtin_modules() -> list[ModuleType]:
    """The built-in template modules, in the order of their sections."""
    stems = [m for m in _SECTION_ORDER if m in BUILTIN.values()]
    stems += [m for m in BUILTIN.values() if m not in stems]  # one not listed there: last
    return [importlib.import_module(f"{__name__}.{m}") for m in stems]


@functools.cache
def builtin_sections() -> MappingProxyType:
    """Section name -> schema of every built-in template's own section (its module's
    ``SECTION`` and ``SCHEMA``): the sections any case file may hold."""
    out: dict[str, type] = {}
    for module in _builtin_modules():
        out.setdefault(module.SECTION, module.SCHEMA)
    return MappingProxyType(out)


@functools.cache
def builtin_readers() -> MappingProxyType:
    """Section name -> the built-in templates (module names) that read it: their own
    ``SECTION`` and the ``EXTRA_SECTIONS`` they read too."""
    out: dict[str, tuple[str, ...]] = {}
    for module in _builtin_modules():
        stem = module.__name__.rsplit(".", 1)[-1]
        for sec in (module.SECTION, *getattr(module, "EXTRA_SECTIONS", ())):
            out[sec] = out.get(sec, ()) + (stem,)
    return MappingProxyType(out)


def get_case_module(template: str) -> ModuleType:
    """The module for ``case.template``: a case name (``jet-plate``), a module name under
    ``sphale.cases`` (``jet_plate``, ``generic``), a registered user case, or an importable
    dotted module path (``mypackage.pelton``)."""
    if template in _USER:
        module = _USER[template][0]
        return module if isinstance(module, ModuleType) else importlib.import_module(module)
    stem = BUILTIN.get(template, template)
    if stem in _TEMPLATE_MODULES and (_HERE / f"{stem}.py").exists():
        return importlib.import_module(f"{__name__}.{stem}")
    if "." in template:
        try:
            module = importlib.import_module(template)
        except ModuleNotFoundError as e:
            if e.name is None or not template.startswith(e.name):
                raise
            raise ConfigError(f"bad value for case.template = '{template}': module not found",
                              "case.template") from None
        missing = [f for f in ("make_particles", "boundaries") if not callable(getattr(module, f, None))]
        if missing:
            raise ConfigError(f"bad value for case.template = '{template}': the module is no case template (it "
                              f"defines no {' and no '.join(missing)}; sphale.cases.base)", "case.template")
        return module
    raise ConfigError("bad value for case.template: " + _unknown("template", template,
                                                                 _templates()), "case.template")
