"""Case configuration: schema (pydantic), defaults.toml, layered loading."""
from .schema import Config, ConfigError  # noqa: F401
