"""Loading a case: find its file, import its template, validate, derive (``sphale run CASE``).

The layers, last wins (the template-free ones are in :mod:`sphale.config.load`)::

    config/defaults.toml  ->  case TOML  ->  overrides (--set KEY=VALUE)
        ->  the template imported (its own section's schema known)
        ->  schema validation (before any compute)  ->  the template's resolve(cfg)  ->  finish

A case file is validated with :class:`Config` (sphale's sections and every built-in
template's), with a user template's own section added (:func:`template_model`). A resolved
configuration remembers what it was before the template's derivations: its
:meth:`~sphale.config.schema.Config.with_updates` applies the updates there and derives again
(:func:`resolve_config`), so ``cfg.with_updates({"jet.speed": 20})`` gets the c0 and
averaging window of a 20 m/s jet.
"""
from __future__ import annotations

import difflib
from pathlib import Path

from ..config.load import Loaded, finish, layered, parse_overrides, read_toml, source_lookup
from ..config.schema import ConfigError, config_model, section_type, validate
from . import BUILTIN, builtin_readers, builtin_sections, builtin_toml_path, case_names, get_case_module


class Config(config_model(builtin_sections())):
    """A case configuration: sphale's sections and every built-in template's own."""

    @classmethod
    def from_toml(cls, text: str) -> "Config":
        """A configuration written by a run, with its template's section (:func:`config_from_toml`)."""
        return config_from_toml(text)


def find_case(name_or_path: str | Path) -> tuple[Path, str]:
    """(case file, default case name) for a built-in/registered case name or a TOML path."""
    s = str(name_or_path)
    if s in case_names():
        return builtin_toml_path(s), s
    path = Path(s)
    if path.is_file():
        return path, path.stem
    if path.suffix == ".toml" or "/" in s or path.exists():
        raise ConfigError(f"case file not found: {s}")
    names = case_names()
    near = difflib.get_close_matches(s, names, n=1, cutoff=0.5)
    hint = f"; did you mean '{near[0]}'?" if near else ""
    raise ConfigError(f"unknown case '{s}'{hint} (built-in cases: {', '.join(names) or 'none'}; "
                      "or give the path of a .toml case file)")


def template_model(template: str) -> type[Config]:
    """The model a case file of ``template`` is validated with: :class:`Config`, with the
    template's own section added (``SECTION = "pelton"``, ``SCHEMA = PeltonSection``) when it
    is none of those."""
    module = get_case_module(template)
    schema = getattr(module, "SCHEMA", None)
    if schema is None:
        return Config
    section = getattr(module, "SECTION", None)
    if not section:
        raise ConfigError(f"template '{template}' declares SCHEMA but no SECTION (the section's name)",
                          "case.template")
    if section in Config.model_fields:
        return Config
    return config_model({section: schema}, base=Config)


def load(name_or_path: str | Path | None = None, overrides=None, *, data: dict | None = None,
         resolve: bool = True) -> Loaded:
    """Run every layer. ``data`` replaces the case file by an in-memory dict."""
    path = None
    default_name = "unnamed"
    builtin_module = None
    if data is None:
        path, default_name = find_case(name_or_path)
        builtin_module = BUILTIN.get(str(name_or_path))
        if builtin_module is not None and not path.exists():
            layer = {}  # a built-in case whose TOML is not written yet: module defaults only
        else:
            layer = read_toml(path)
        label = f"in {path}"
    else:
        layer = data
        label = "in the case dict"
    layer = dict(layer)
    case = layer.get("case", {})
    if isinstance(case, dict):
        case = dict(case)
        case.setdefault("name", default_name)
        if builtin_module is not None:
            case.setdefault("template", builtin_module)
        layer["case"] = case
    raw, sources = layered(layer, label, overrides, Config)
    _resolve_files(raw, None if path is None else Path(path).parent)
    template = raw.get("case", {}).get("template") if isinstance(raw.get("case"), dict) else None
    # before validation: the template may bring a section of its own
    model = template_model(template) if isinstance(template, str) else Config
    source_of = source_lookup(sources)
    validated = validate(raw, source_of, model=model)
    try:
        cfg = resolve_config(validated, source_of) if resolve else validated
    except ConfigError as e:
        raise _derived_error(e, overrides, template) from None
    except (ArithmeticError, ValueError) as e:  # a derivation past the float range (1e300 m, ...)
        given = _given(overrides)
        raise ConfigError(f"bad value: template '{template}' cannot derive the case from these values "
                          f"({type(e).__name__}: {e}); check {given or 'the case file'}",
                          next(iter(parse_overrides(overrides, Config)), None) if given else None) from None
    return Loaded(config=cfg, validated=validated, sources=sources, path=path)


def _given(overrides) -> str:
    """The --set values as ``key = value`` (the values a user typed)."""
    try:
        upd = parse_overrides(overrides, Config)
    except ConfigError:
        return ""
    return ", ".join(f"{k} = {v!r}" for k, v in upd.items())


def _derived_error(e: ConfigError, overrides, template) -> ConfigError:
    """A refusal of a key the template derived (not one the user set): the values set with --set
    named beside it, which the template derived it from."""
    try:
        upd = parse_overrides(overrides, Config)
    except ConfigError:
        return e
    key = e.key or ""
    if not upd or any(key == k or key.startswith(k + ".") or k.startswith(key + ".") for k in upd) \
            or all(k in e.message for k in upd):
        return e
    return ConfigError(f"{e.message}\n  ({key or 'this'} is derived by template '{template}' from the case's values; "
                       f"set here: {_given(overrides)})", e.key)


def _resolve_files(raw: dict, base) -> None:
    """Mesh walls' files as absolute paths (the resolved config.toml of a run folder then finds
    them from anywhere): a relative path from the case file's folder, or else from the current one."""
    walls = raw.get("walls")
    if not isinstance(walls, list):
        return
    for w in walls:
        if isinstance(w, dict) and w.get("shape") == "mesh" and isinstance(w.get("file"), str) and w["file"].strip():
            p = Path(w["file"]).expanduser()
            if not p.is_absolute():
                here = base / p if base is not None else p
                p = here if here.exists() or not p.exists() else p
            w["file"] = str(p.resolve())


def section_readers(model: type[Config]) -> dict[str, tuple[str, ...]]:
    """Each template section of ``model`` -> the templates that read it (a user template's own
    section: the module of its schema)."""
    out = dict(builtin_readers())
    for name, info in model.model_fields.items():
        if name not in Config.model_fields:
            out[name] = (section_type(info.annotation).__module__,)
    return out


def resolve_config(cfg: Config, source_of=None) -> Config:
    """The case module's ``resolve(cfg)`` (derived values), then :func:`finish`, on a
    configuration of the template's model (:func:`template_model`).

    The result remembers ``cfg`` and this function (:meth:`Config.with_updates` derives again
    from there)."""
    module = get_case_module(cfg.case.template)
    model = template_model(cfg.case.template)
    section = template_section(module)
    # a template may read other templates' sections too (jet-vane: [vane] and [jet])
    extra = tuple(getattr(module, "EXTRA_SECTIONS", ()))
    for other, readers in sorted(section_readers(type(cfg)).items()):
        if other != section and other not in extra and getattr(cfg, other, None) is not None:
            raise ConfigError(f"section [{other}] is read by the template {' / '.join(sorted(readers))} only; this "
                              f"case's template is '{cfg.case.template}', which would ignore it: remove it (or "
                              "set case.template)", other)
    base = cfg
    if type(cfg) is not model:  # case.template changed to or from a template with a section of its own
        data = {k: v for k, v in cfg.model_dump().items() if v is not None or k in model.model_fields}
        cfg = validate(data, source_of, model=model)
    for sec in (section,) + extra:
        if sec is not None and getattr(cfg, sec, None) is None:
            cfg = cfg.with_updates({sec: {}})  # the template's section, all defaults
    fn = getattr(module, "resolve", None)
    if fn is not None:
        out = fn(cfg)
        if not isinstance(out, Config):
            raise TypeError(f"{module.__name__}.resolve(cfg) must return a Config, got "
                            f"{type(out).__name__}")
        cfg = out
    cfg = finish(cfg)
    return cfg.derived_from(base, resolve_config)


def template_section(module) -> str | None:
    """The config section a template module reads: its ``SECTION`` attribute."""
    return getattr(module, "SECTION", None)


def config_from_toml(text: str) -> Config:
    """A resolved configuration written by a run (config.toml, a checkpoint), with its
    template's section (:func:`template_model`). Not derived again: it is what the run used."""
    import tomllib

    data = tomllib.loads(text)  # parsed once: the template first, then the validation
    template = data.get("case", {}).get("template")
    model = template_model(template) if isinstance(template, str) else Config
    return validate(data, model=model)


def load_case(name_or_path: str | Path, overrides: dict | list[str] | None = None) -> Config:
    """The resolved configuration of a built-in case name or a case TOML path."""
    return load(name_or_path, overrides).config
