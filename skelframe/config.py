"""Pipeline configuration: one table per stage kind, ``name`` plus that stage's parameters.

.. code-block:: toml

    [field]
    name = "harmonic"

    [graph]
    name = "reeb"
    sigma = 0.01

A config can be read from TOML, from JSON, or from a previous ``skeleton.json`` (its
``config`` member: the exact config that ran), and overridden with ``KEY=VALUE`` strings
(``field.name=harmonic``, ``graph.sigma=0.01``).
"""
from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["DEFAULT_CONFIG", "STAGE_TABLES", "load_config", "apply_overrides", "merge", "parse_value"]

#: the stage kinds a pipeline runs, in order, with the table that configures each
STAGE_TABLES = ("head", "repair", "endpoints", "field", "graph", "embedder", "template", "skinning")

DEFAULT_CONFIG: dict[str, dict[str, Any]] = {
    "head": {"name": "shape"},
    "repair": {"name": "auto"},
    "endpoints": {"name": "auto"},
    "field": {"name": "harmonic"},
    "graph": {"name": "reeb"},
    "embedder": {"name": "contour-centres"},
    "template": {"name": "auto"},
    "skinning": {"name": "rigid"},
    "export": {"formats": "default"},
}

_TABLES = set(DEFAULT_CONFIG)


def merge(base: dict, override: dict) -> dict:
    """Table-wise merge: a table that changes ``name`` drops the base table's parameters."""
    out = copy.deepcopy(base)
    for table, values in override.items():
        if not isinstance(values, dict):
            raise ConfigError(f"config: [{table}] must be a table, got {values!r}")
        if table not in _TABLES:
            raise ConfigError(f"config: unknown table [{table}]; tables: {', '.join(sorted(_TABLES))}")
        cur = out.setdefault(table, {})
        if "name" in values and values["name"] != cur.get("name"):
            cur = out[table] = {}
        _deep_update(cur, values)
    return out


def _deep_update(cur: dict, values: dict) -> None:
    for k, v in values.items():
        if isinstance(v, dict) and isinstance(cur.get(k), dict):
            _deep_update(cur[k], v)
        else:
            cur[k] = copy.deepcopy(v)


def load_config(path: str | Path) -> dict:
    """Read a TOML or JSON config (or a ``skeleton.json``) into a dict of tables."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file {p}: {exc}") from None
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
            if isinstance(data, dict) and isinstance(data.get("config"), dict) and "joints" in data:
                data = data["config"]
        else:
            data = tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"config file {p} is not valid {'JSON' if p.suffix.lower() == '.json' else 'TOML'}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file {p} must hold tables, got {type(data).__name__}")
    return merge({}, data)


def parse_value(text: str) -> Any:
    """A TOML literal (``0.01``, ``true``, ``[1, 2]``, ``"x"``), or the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(config: dict, items: list[str]) -> dict:
    """Apply ``TABLE.KEY=VALUE`` overrides, in order."""
    out = copy.deepcopy(config)
    for item in items or []:
        key, sep, value = item.partition("=")
        table, dot, param = key.strip().partition(".")
        if not sep or not dot or not table or not param:
            raise ConfigError(f"--set expects TABLE.KEY=VALUE (e.g. graph.sigma=0.01), got {item!r}")
        nested: Any = parse_value(value.strip())
        for part in reversed(param.split(".")):
            nested = {part: nested}
        out = merge(out, {table: nested})
    return out
