"""The repository root and its configuration files (TOML), with errors that
name the file and the key."""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path

#: Environment variable naming the repository root (the Makefile and the
#: launcher set it); unset: the repository this package is in.
ROOT_ENV = "PHOENIX_ROOT"


class ConfigError(ValueError):
    """A configuration file is missing, unreadable, or lacks a value or holds
    an impossible one; the message names the file and the key."""


def repo_root() -> Path:
    """The repository root: ``$PHOENIX_ROOT`` if set and not empty, else the
    folder this package is in."""
    root = os.environ.get(ROOT_ENV)
    return Path(root) if root else Path(__file__).resolve().parent.parent


def config_path(name: str) -> Path:
    """``config/<name>`` under `repo_root`, e.g. ``config_path("vehicle.toml")``."""
    return repo_root() / "config" / name


def read_toml(path: str | os.PathLike) -> dict:
    """The parsed TOML file at ``path``.

    Raises
    ------
    ConfigError
        The file cannot be read or is not TOML (the message names it).
    """
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None


def toml_number(doc: dict, table: str, key: str, source: str = "config/vehicle.toml") -> float:
    """``doc[table][key]`` as a float.

    Raises
    ------
    ConfigError
        ``[table] key`` is missing or not a finite number (bools are not
        numbers); the message names ``source``, the table and the key.
    """
    try:
        value = doc[table][key]
    except (KeyError, TypeError):
        raise ConfigError(f"{source}: missing [{table}] {key}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{source}: [{table}] {key} must be a finite number, got {value!r}")
    return float(value)


def parse_assignment(item: str, flag: str = "--param") -> tuple[str, object]:
    """``'NAME=VALUE'`` -> ``(NAME, value)``, the value read as TOML (numbers,
    ``inf``, ``true``/``false``, quoted strings); a bare word is a string.

    Raises
    ------
    SystemExit
        ``item`` is not NAME=VALUE (the message names ``flag`` and the item).
    """
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SystemExit(f"{flag} {item!r}: expected NAME=VALUE")
    try:
        return key, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        return key, value.strip()
