"""Layered configuration loading.

Layers, last wins::

    config/defaults.toml  ->  case TOML  ->  overrides (--set KEY=VALUE)
        ->  schema validation (before any compute)  ->  case module resolve(cfg)  ->  finish

This module has the layers that need no template (:func:`layered`, :func:`finish`, the
presentation of ``sphale show``); finding a case and its template's derivations are one layer
up, in :mod:`sphale.cases.loading`.

Values are merged as nested dicts: tables merge key by key, arrays (including arrays of
tables) are replaced whole. Every key remembers the layer that set it, so error messages
say where a bad value came from.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from .schema import Config, ConfigError, set_dotted

DEFAULTS_PATH = Path(__file__).resolve().with_name("defaults.toml")

_NONE_WORDS = {"none", "null", "unset"}


@dataclass
class Loaded:
    """Everything the loader learned; ``config`` is the resolved configuration."""

    config: Config
    validated: Config  # before the case module's resolve()
    sources: dict[str, str] = field(default_factory=dict)  # dotted key -> layer label
    path: Path | None = None  # the case file


# ---------------------------------------------------------------------------
# Layers
# ---------------------------------------------------------------------------
def read_toml(path: str | Path) -> dict:
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"case file not found: {path}") from None
    except IsADirectoryError:
        raise ConfigError(f"case file is a directory: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML literal (``1e-3``, ``true``, ``[0, -9.81]``, ``"x"``), the
    words none/null/unset for "back to the default", anything else a bare string."""
    text = text.strip()
    if text.lower() in _NONE_WORDS:
        return None
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _keys_with_literal(word: str, model: type[Config]) -> set[str]:
    """Dotted keys of ``model`` whose allowed values include the string ``word`` (e.g. limiter = "none")."""
    import typing

    out = set()

    def walk(model, prefix):
        for name, field in model.model_fields.items():
            ann = field.annotation
            args = typing.get_args(ann)
            if typing.get_origin(ann) is typing.Literal and word in args:
                out.add(prefix + name)
            for a in (ann, *args):
                if isinstance(a, type) and hasattr(a, "model_fields"):
                    walk(a, prefix + name + ".")

    walk(model, "")
    return out


def parse_overrides(overrides: dict | Iterable[str] | None, model: type[Config] = Config) -> dict[str, Any]:
    """``["time.t_end=0.1", ...]`` or ``{"time.t_end": 0.1}`` -> dotted dict (a word such as
    none kept where a key of the configuration ``model`` allows it)."""
    if overrides is None:
        return {}
    if isinstance(overrides, dict):
        return dict(overrides)
    out = {}
    for item in overrides:
        key, sep, value = str(item).partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"bad override '{item}': expected KEY=VALUE, e.g. time.t_end=0.5")
        if value.strip().lower() in _NONE_WORDS and key in _keys_with_literal(value.strip(), model):
            out[key] = value.strip()  # a real allowed value (scheme.limiter = "none"), not "unset"
        else:
            out[key] = parse_value(value)
    return out


def deep_merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def _flat_keys(data: Any, prefix: str = "") -> Iterable[str]:
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _flat_keys(v, f"{prefix}{k}.")
    elif isinstance(data, list) and data and all(isinstance(v, dict) for v in data):
        yield prefix.rstrip(".")
        for i, v in enumerate(data):
            yield from _flat_keys(v, f"{prefix}{i}.")
    else:
        yield prefix.rstrip(".")


def source_lookup(sources: dict[str, str]):
    """``source_of(key)``: the label of the layer that set ``key`` (or a table above it)."""
    def source_of(key: str) -> str:
        parts = key.split(".")
        for n in range(len(parts), 0, -1):
            label = sources.get(".".join(parts[:n]))
            if label is not None:
                return "" if label == "defaults" else label
        return ""

    return source_of


# ---------------------------------------------------------------------------
# Layering
# ---------------------------------------------------------------------------
def layered(layer: dict, label: str, overrides=None, model: type[Config] = Config) -> tuple[dict, dict[str, str]]:
    """``defaults.toml``, then a case file's ``layer`` (a nested dict, its keys remembered as
    coming from ``label``), then the ``overrides`` read for the configuration ``model``:
    (merged raw dict, dotted key -> layer label).

    Validation and the template's derivations come next (:func:`sphale.cases.loading.load`,
    which knows the templates)."""
    sources: dict[str, str] = {}
    raw = read_toml(DEFAULTS_PATH)
    for k in _flat_keys(raw):
        sources[k] = "defaults"
    for k in _flat_keys(layer):
        sources[k] = label
    raw = deep_merge(raw, layer)
    for key, value in parse_overrides(overrides, model).items():
        set_dotted(raw, key, value)
        sources[key] = "from --set"
    return raw, sources


_REQUIRED = {
    "discretisation.dx": "the particle spacing",
    "fluid.c0": "the artificial sound speed, about 10 x the fastest flow speed",
    "time.t_end": "the end time",
}


#: the K_CFL of the validated explicit and dual-time runs (docs/validation.md)
RK_CFL = 0.3
DTS_CFL = 1.0


def finish(cfg: Config) -> Config:
    """Check the values every run needs are set, fill generic derived ones."""
    flat = cfg.flat()
    missing = [k for k in _REQUIRED if flat.get(k) is None]
    if missing:
        lines = [f"missing required key '{k}' ({_REQUIRED[k]}): template "
                 f"'{cfg.case.template}' does not derive it; set it in the case file or with "
                 f"--set {k}=..." for k in missing]
        raise ConfigError("\n".join(lines), missing[0])
    if cfg.output.snapshot_every is None:
        cfg = cfg.with_updates({"output.snapshot_every": cfg.time.t_end / 20.0})
    # the validated configuration of each integrator (docs/validation.md): dual time at K_CFL 1
    # with the motion correction, explicit Runge-Kutta at 0.3 without
    dts = cfg.time.integrator == "dts"
    if cfg.time.cfl is None:
        cfg = cfg.with_updates({"time.cfl": DTS_CFL if dts else RK_CFL})
    if cfg.scheme.corrections is None:
        # with refinement zones, none: HAPR was validated without it. With either integrator it
        # helps the impinging flow's half-space zone and hurts its box zone (B/15 -> B/30,
        # Runge-Kutta: RH e_cp 0.0023 against 0.0059, box cp_fluct 0.074 against 0.024; dual
        # time: box cp_fluct 0.067 against 0.015; docs/validation.md).
        # Beyond K_CFL 2 (Newton-Krylov), none either: frozen over a K_CFL 5 step it took 7 % of
        # the plate's force (B/30: force ratio 0.927, e_cp 0.036; without it 1.005, 0.0035).
        from ..time.dual import AUTO_NEWTON_CFL

        refined = cfg.refinement is not None and len(cfg.refinement.zones) > 0
        motion = dts and not refined and float(cfg.time.cfl) <= AUTO_NEWTON_CFL
        cfg = cfg.with_updates({"scheme.corrections": ["motion"] if motion else []})
    if cfg.refinement is not None:
        # a template that validated other choices sets them in its resolve()
        if cfg.refinement.interpolation is None:
            cfg = cfg.with_updates({"refinement.interpolation": "mls"})
        if cfg.refinement.interface_motion is None:
            cfg = cfg.with_updates({"refinement.interface_motion": "free"})
        check_refinement(cfg)
    return cfg


def check_refinement(cfg: Config) -> None:
    """Refinement zones against the resolved spacing: each wide enough for its bands, and
    each level's zones nested in the level below's deeply enough that the bands of the two
    interfaces do not overlap (refinement/zones.py)."""
    from ..kernels import KAPPA
    from ..refinement.zones import Zone, nesting_violation

    ref = cfg.refinement
    if ref.time_stepping == "per_level" and cfg.time.integrator == "dts":
        raise ConfigError("bad value for refinement.time_stepping: 'per_level' sub-cycles the explicit "
                          "Runge-Kutta step; with time.integrator = \"dts\" use 'global'",
                          "refinement.time_stepping")
    dx = float(cfg.discretisation.dx)
    h = float(cfg.discretisation.h_over_dx) * dx
    skin = float(cfg.neighbours.skin) * KAPPA * h
    reach = [(KAPPA * h + skin) / 2**lv for lv in range(ref.levels + 1)]
    zones = [Zone.from_section(z) for z in ref.zones]
    for i, z in enumerate(zones):
        lv = z.level
        # the mothers' guards go gw R_{l-1} deep into the zone, and its material core must remain
        need = ref.guard_width * reach[lv - 1]
        if z.inner_size() <= need:
            raise ConfigError(f"bad value for refinement.zones.{i}: the zone is {2 * z.inner_size():.4g} m "
                              f"across at its narrowest, too small for the guard band of the level below "
                              f"({need:.4g} m deep: refinement.guard_width x {reach[lv - 1]:.4g} m); make "
                              "it larger or dx smaller", f"refinement.zones.{i}")
    for lv in range(2, ref.levels + 1):
        # the level-l creation band (hybrids, guards, half a spacing), inside the material core of l-1
        margin = ((ref.hybrid_width + ref.guard_width) * reach[lv] + 0.5 * dx / 2 ** (lv - 1)
                  + ref.guard_width * reach[lv - 1])
        i = nesting_violation(zones, lv, margin)
        if i is not None:
            raise ConfigError(f"bad value for refinement.zones.{i}: a level-{lv} zone must lie inside the "
                              f"level-{lv - 1} zones, at least {margin:.4g} m from their boundary (its "
                              "creation band plus the hybrid band of the level below)", f"refinement.zones.{i}")


# ---------------------------------------------------------------------------
# Presentation: `sphale show`
# ---------------------------------------------------------------------------
def describe_config(loaded: Loaded) -> str:
    """The resolved configuration as commented TOML: every key with its value, unit,
    meaning and origin (default, case file, --set, derived by the template).

    The output is itself a valid case file. Unset keys are shown commented out, and so are the
    derived ones, with their value: loading the file derives them again from what it sets, so
    that editing it (a new length in a template's section) gives what ``--set`` gives on the
    original case. A table whose every key is derived (a refinement zone the template adds) is
    commented whole.
    """
    from .schema import toml_value, allowed, unit_of, walk

    cfg = loaded.config
    before = loaded.validated.flat()
    groups: list[list] = []  # [header, [(assignment, comment, commented, derived), ...]]
    current = None
    for key, value, info in walk(cfg):
        parts = key.split(".")
        if len(parts) == 3:  # array of tables: walls.0.start
            header = f"[[{parts[0]}]]"
            section = ".".join(parts[:2])
        elif len(parts) == 4:  # array of tables inside a section: refinement.zones.0.shape
            header = f"[[{parts[0]}.{parts[1]}]]"
            section = ".".join(parts[:3])
        else:
            header = f"[{parts[0]}]"
            section = parts[0]
        if section != current:
            groups.append([header, []])
            current = section
        leaf = parts[-1]
        derived = key not in before or before.get(key) != value
        if derived:
            origin = "derived again when this file loads; uncomment to fix it"
        else:  # keys no layer names explicitly are schema defaults
            src = loaded.sources.get(key)
            origin = ("default" if src in (None, "defaults") else
                      "--set" if src == "from --set" else "case file")
        unit = unit_of(info)
        rule = allowed(info)
        comment = f"[{unit}] " if unit else ""
        comment += info.description or ""
        if not rule.startswith("expected"):
            comment += f"; {rule}"
        comment += f" ({origin})"
        if value is None:
            groups[-1][1].append((f"# {leaf} = (unset)", comment, True, derived))
        elif derived:
            groups[-1][1].append((f"# {leaf} = {toml_value(value)}", comment, True, True))
        else:
            groups[-1][1].append((f"{leaf} = {toml_value(value)}", comment, False, False))
    width = min(max((len(r[0]) for _, rows in groups for r in rows), default=20), 40)
    out = [f"# {cfg.case.name}: resolved configuration (template '{cfg.case.template}')",
           "# keys marked 'derived' are commented out: the template derives them again on loading"]
    if loaded.path is not None:
        out.append(f"# case file: {loaded.path}")
    for header, rows in groups:
        whole = rows and all(r[2] for r in rows) and any(r[3] for r in rows)
        out += ["", f"# {header}  (derived by the template)" if whole else header]
        for assign, comment, _, _ in rows:
            out.append(f"{assign:<{width}}  # {comment}")
    return "\n".join(out) + "\n"
