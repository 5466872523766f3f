"""One configuration system for every recipe: OmegaConf structured configs from the library's dataclasses.

A recipe kind (train, synth, transfer, eval) is a dataclass whose fields are the settings, nested dataclasses its
sections. `load_config(schema, path, overrides)` reads the YAML file, merges it and the dotted ``key=value``
overrides into ``OmegaConf.structured(schema)`` (so every value is converted to, or refused as, its field's type, and an
unknown key is refused), then builds the dataclass (its ``__post_init__`` checks run) and checks the ranges declared
with `setting` on each field. Every failure is a `ConfigError` naming the key, the value and what is valid, raised
before any work starts.

A field declares its range with `setting`::

    @dataclasses.dataclass(frozen=True)
    class Optim:
        lr: float = setting(3e-4, gt=0)  # a learning rate
        batch: int = setting(32, ge=1)
        kind: str = setting("adam", choices=("adam", "sgd"))

Shipped recipes are package data (``crossgrasp.recipes``, the repository's top-level ``recipes/`` folder): `recipe_path`
resolves ``train/smoke``, ``smoke`` (with a kind), or any path of the user's.

Example:
    >>> import dataclasses
    >>> @dataclasses.dataclass(frozen=True)
    ... class Run:
    ...     steps: int = setting(10, ge=0)
    ...     lr: float = setting(1e-3, gt=0)
    >>> load_config(Run, overrides=["lr=3e-4"]).lr
    0.0003
    >>> load_config(Run, overrides=["steps=-1"])
    Traceback (most recent call last):
    ...
    crossgrasp.config.ConfigError: steps: -1 is out of range: valid values are >= 0
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml

__all__ = [
    "RECIPE_KINDS",
    "ConfigError",
    "as_dict",
    "check_config",
    "list_recipes",
    "load_config",
    "recipe_path",
    "setting",
]

T = TypeVar("T")
RECIPE_KINDS = ("train", "synth", "transfer", "eval")


class ConfigError(ValueError):
    """A recipe or an override that does not fit its schema (the message names the key, the value and what is valid)."""


def setting(
    default: Any = dataclasses.MISSING,
    *,
    factory: Any = dataclasses.MISSING,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: Sequence[Any] | None = None,
) -> Any:
    """A dataclass field with a declared range (`ge` <= x, `gt` < x, x <= `le`, x < `lt`) or a set of `choices`.

    None is always allowed where the field's type allows it; for a list or tuple the range applies to every element.
    """
    meta = {"check": {k: v for k, v in {"ge": ge, "gt": gt, "le": le, "lt": lt}.items() if v is not None}}
    if choices is not None:
        meta["choices"] = tuple(choices)
    if factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


# -- recipes as package data ---------------------------------------------------------------------------------------
def _recipes_root() -> Path:
    return Path(str(importlib.resources.files("crossgrasp.recipes")))


def list_recipes(kind: str) -> list[str]:
    """The shipped recipes of `kind` (names without ``.yaml``)."""
    _check_kind(kind)
    return sorted(p.stem for p in (_recipes_root() / kind).glob("*.yaml"))


def _check_kind(kind: str) -> None:
    if kind not in RECIPE_KINDS:
        raise ConfigError(f"unknown recipe kind {kind!r}; valid: {', '.join(RECIPE_KINDS)}")


def recipe_path(name: str | Path, kind: str | None = None) -> Path:
    """A recipe file: an existing path as it is, else a shipped recipe (``train/smoke``, or ``smoke`` with `kind`).

    Raises:
        ConfigError: no such file; the message lists the shipped recipes of the kind.
    """
    path = Path(name)
    if path.is_file():
        return path
    parts = Path(str(name).removesuffix(".yaml")).parts
    if len(parts) == 2 and parts[0] in RECIPE_KINDS:
        kind, stem = parts
    elif len(parts) >= 3 and parts[-2] in RECIPE_KINDS and parts[-3] == "recipes":  # recipes/train/smoke.yaml
        kind, stem = parts[-2], parts[-1]
    else:
        stem = parts[-1] if parts else ""
    if kind is not None:
        _check_kind(kind)
        shipped = _recipes_root() / kind / f"{stem}.yaml"
        if shipped.is_file():
            return shipped
        raise ConfigError(f"recipe {name} not found; the shipped {kind} recipes are: {', '.join(list_recipes(kind))}")
    raise ConfigError(f"recipe {name} not found (a YAML file, or a shipped recipe such as train/smoke)")


# -- loading -------------------------------------------------------------------------------------------------------
def load_config(
    schema: type[T],
    path: str | Path | None = None,
    overrides: Sequence[str] = (),
    *,
    data: dict | None = None,
) -> T:
    """The `schema` dataclass from a YAML recipe (or `data`, a mapping) and dotted ``key=value`` overrides.

    Raises:
        ConfigError: a file that is not a YAML mapping, an unknown key, a value that is not of its field's type, out of
            its declared range or refused by the dataclass's own checks.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    where = f"{path}: " if path is not None else ""
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"recipe {path} not found")
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from exc
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError(f"{where}a recipe is a mapping of settings, got {type(data).__name__}")
    base = OmegaConf.structured(schema)
    _writable(base)
    _check_sections(schema, data, where)
    try:
        merged = OmegaConf.merge(base, OmegaConf.create(data))
    except OmegaConfBaseException as exc:
        raise ConfigError(where + _describe(exc, schema)) from None
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form key=value (e.g. seed=3 or sac.lr_actor=1e-3)")
        _check_sections(schema, OmegaConf.to_container(OmegaConf.from_dotlist([item])), f"override {item!r}: ")
        try:
            merged = OmegaConf.merge(merged, OmegaConf.from_dotlist([item]))
        except OmegaConfBaseException as exc:
            raise ConfigError(f"override {item!r}: {_describe(exc, schema)}") from None
    if overrides:  # the file alone first, so that an error is blamed on the file or on the overrides
        _finish(schema, OmegaConf.merge(base, OmegaConf.create(data)), where)
        where = f"{where}with the overrides {' '.join(overrides)}: "
    obj = _finish(schema, merged, where)
    return obj


def _finish(schema, merged, where: str):
    """The dataclass of a merged config, its own checks and the declared ranges run; errors prefixed by `where`."""
    from omegaconf import OmegaConf

    try:
        obj = _build(schema, OmegaConf.to_container(merged, resolve=True), "")
        check_config(obj)
    except (ValueError, TypeError) as exc:
        raise ConfigError(where + str(exc)) from None
    return obj


def _check_sections(schema, data: dict, where: str, prefix: str = "") -> None:
    """A section (a nested dataclass) must be given a mapping: say so, naming it, before OmegaConf's merge error."""
    if not dataclasses.is_dataclass(schema) or not isinstance(data, dict):
        return
    hints = typing.get_type_hints(schema)
    for key, value in data.items():
        tp = _strip_optional(hints.get(key))
        if dataclasses.is_dataclass(tp):
            if value is not None and not isinstance(value, dict):
                valid = ", ".join(f.name for f in dataclasses.fields(tp))
                raise ConfigError(f"{where}{prefix}{key}: a section (a mapping of {valid}), got {value!r}")
            _check_sections(tp, value or {}, where, f"{prefix}{key}.")


def _writable(node) -> None:
    """Frozen dataclasses make read-only nodes; merging needs them writable (the result is frozen again)."""
    from omegaconf import DictConfig, ListConfig

    node._set_flag("readonly", None)
    if isinstance(node, DictConfig):
        for k in node:
            _writable(node._get_node(k))
    elif isinstance(node, ListConfig):
        for i in range(len(node)):
            _writable(node._get_node(i))


def _describe(exc, schema) -> str:
    """One line for an OmegaConf error: the key, the value, what is valid."""
    from omegaconf.errors import ConfigKeyError, ValidationError

    key = getattr(exc, "full_key", None) or "?"
    msg = str(exc).splitlines()[0]
    if isinstance(exc, ConfigKeyError):
        parent = _field_at(schema, str(key).split(".")[:-1])
        valid = [f.name for f in dataclasses.fields(parent)] if dataclasses.is_dataclass(parent) else []
        return f"unknown key {key!r}" + (f"; valid keys here: {', '.join(valid)}" if valid else "")
    if isinstance(exc, ValidationError):
        kind = msg.rsplit(" to ", 1)[-1].rstrip(".") if "could not be converted to" in msg else None
        value = msg.split("'")[1] if msg.count("'") >= 2 else "?"
        want = {"Integer": "an integer", "Float": "a number", "Boolean": "true or false", "String": "a string"}
        if kind in want:
            hint = " (counts are whole numbers: write 1000, not 1e3)" if kind == "Integer" and _is_float(value) else ""
            return f"{key}: {value!r} is not {want[kind]}{hint}"
        return f"{key}: {msg}"
    return f"{key}: {str(exc).splitlines()[0]}"


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _field_at(schema, parts: list[str]):
    node = schema
    for p in parts:
        if not dataclasses.is_dataclass(node):
            return None
        hints = typing.get_type_hints(node)
        node = _strip_optional(hints.get(p))
    return node


def _strip_optional(tp):
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0] if len(args) == 1 else tp
    return tp


def _build(cls, data: dict, prefix: str):
    """`cls(**data)` with nested dataclasses built and lists turned into tuples where the field is a tuple."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data or not f.init:
            continue
        kwargs[f.name] = _value(hints[f.name], data[f.name], f"{prefix}{f.name}")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        key = prefix.rstrip(".")
        raise ConfigError(str(exc) if not key or key in str(exc) else f"{key}: {exc}") from None


def _value(tp, value, key: str):
    tp = _strip_optional(tp)
    if value is None:
        return None
    if dataclasses.is_dataclass(tp) and isinstance(value, dict):
        return _build(tp, value, key + ".")
    origin = typing.get_origin(tp)
    if origin is tuple and isinstance(value, list):
        args = typing.get_args(tp)
        inner = args[0] if args else Any
        return tuple(_value(inner, v, f"{key}[{i}]") for i, v in enumerate(value))
    if origin is list and isinstance(value, list):
        args = typing.get_args(tp)
        inner = args[0] if args else Any
        return [_value(inner, v, f"{key}[{i}]") for i, v in enumerate(value)]
    return value


def check_config(obj, prefix: str = "") -> None:
    """Check every field declared with `setting` (recursively); raises `ConfigError` on the first bad value."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            check_config(value, key + ".")
            continue
        if value is None:
            continue
        choices = f.metadata.get("choices")
        if choices is not None and value not in choices:
            raise ConfigError(f"{key}: {value!r} is not one of: {', '.join(map(repr, choices))}")
        bounds = f.metadata.get("check")
        if bounds:
            for item in value if isinstance(value, list | tuple) else [value]:
                _check_range(key, item, bounds)


_OPS = {
    "ge": (lambda x, b: x >= b, ">="),
    "gt": (lambda x, b: x > b, ">"),
    "le": (lambda x, b: x <= b, "<="),
    "lt": (lambda x, b: x < b, "<"),
}


def _check_range(key: str, value, bounds: dict) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return
    ok = not (isinstance(value, float) and math.isnan(value))
    ok = ok and all(_OPS[op][0](value, b) for op, b in bounds.items())
    if not ok:
        valid = " and ".join(f"{_OPS[op][1]} {b:g}" for op, b in bounds.items())
        raise ConfigError(f"{key}: {value:g} is out of range: valid values are {valid}")


def as_dict(obj) -> dict:
    """A config as plain data (tuples kept), e.g. for a checkpoint's meta."""
    return dataclasses.asdict(obj)
