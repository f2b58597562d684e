"""Build frozen settings dataclasses from plain mappings, with errors that name the key.

highway-env silently ignores a mistyped config key; we don't. Every settings class in
the project is a frozen dataclass holding its own defaults (one source of truth), and
:func:`build` turns a YAML/dict override into an instance, checking unknown keys and
value types on the way. Range checks live in each class's ``__post_init__``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


def build(cls: type[T], data: Mapping[str, Any] | None, path: str = "", *, fixed: Mapping[str, Any] | None = None) -> T:
    """Instantiate the dataclass ``cls`` from ``data``, validating every key.

    Args:
        cls: a (frozen) dataclass type whose fields carry the defaults.
        data: overrides; keys not in ``cls`` raise :class:`ConfigError`.
        path: dotted prefix used in error messages (e.g. ``"road"``).
        fixed: values of fields that are not config keys (``metadata={"config": False}``),
            passed to the constructor as they are.

    Example:
        >>> from dataclasses import dataclass
        >>> @dataclass(frozen=True)
        ... class Car:
        ...     length: float = 5.0
        >>> build(Car, {"length": 4}).length
        4.0
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path or 'config'}: expected a mapping, got {type(data).__name__}")
    hints, names = _fields(cls)  # type: ignore[arg-type]  # classes are hashable
    for key in data:
        if key not in names:
            raise ConfigError(f"unknown config key '{_join(path, str(key))}' (valid keys: {', '.join(names)})")
    kwargs = {key: coerce(hints[key], value, _join(path, key)) for key, value in data.items()}
    kwargs.update(fixed or {})
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise ConfigError(_prefix(path, str(err))) from None


@functools.cache
def _fields(cls: type) -> tuple[dict[str, Any], list[str]]:
    """The type hints and config keys of a settings dataclass, read once per class
    (``get_type_hints`` evaluates every annotation anew: most of an env's construction)."""
    names = [f.name for f in dataclasses.fields(cls) if f.metadata.get("config", True)]
    return get_type_hints(cls), names


def coerce(hint: Any, value: Any, path: str) -> Any:
    """Convert ``value`` to the annotated type ``hint`` or raise naming ``path``."""
    origin = get_origin(hint)
    if origin in (Union, types.UnionType):
        return _coerce_union(hint, value, path)
    if origin is Literal:
        allowed = get_args(hint)
        if value not in allowed:
            raise ConfigError(f"{path}: {value!r} is not one of {', '.join(map(repr, allowed))}")
        return value
    if origin is tuple:
        return _coerce_tuple(hint, value, path)
    if origin is dict:  # a free-form section, validated by its owner (e.g. a family's scenario)
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        return dict(value)
    if dataclasses.is_dataclass(hint):
        if isinstance(value, hint):  # type: ignore[arg-type]
            return value
        return build(typing.cast(type, hint), value, path)
    return _coerce_scalar(hint, value, path)


def _coerce_union(hint: Any, value: Any, path: str) -> Any:
    options = get_args(hint)
    if value is None:
        if type(None) in options:
            return None
        raise ConfigError(f"{path}: must not be null")
    errors = []
    for option in options:
        if option is type(None):
            continue
        try:
            return coerce(option, value, path)
        except ConfigError as err:
            errors.append(str(err))
    raise ConfigError(errors[0] if len(errors) == 1 else f"{path}: {value!r} fits none of {hint}")


def _coerce_scalar(hint: Any, value: Any, path: str) -> Any:
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: must be finite, got {value!r}")
        return float(value)
    if hint is int:
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value != int(value)
        ):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return int(value)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    raise TypeError(f"{path}: unsupported annotation {hint!r}")  # a bug in a settings class


def _coerce_tuple(hint: Any, value: Any, path: str) -> tuple[Any, ...]:
    if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__iter__"):
        raise ConfigError(f"{path}: expected a list, got {value!r}")
    items = list(value)
    args = get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(coerce(args[0], item, f"{path}[{i}]") for i, item in enumerate(items))
    if len(items) != len(args):
        raise ConfigError(f"{path}: expected {len(args)} values, got {len(items)}")
    return tuple(coerce(arg, item, f"{path}[{i}]") for i, (arg, item) in enumerate(zip(args, items, strict=False)))


def check(condition: bool, field: str, message: str) -> None:
    """Raise :class:`ConfigError` ``"<field>: <message>"`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(f"{field}: {message}")


def check_interval(bounds: tuple[float, float], field: str, *, strict: bool = True) -> None:
    """Check that ``bounds = (low, high)`` is ordered (``low < high`` when strict)."""
    low, high = bounds
    ok = low < high if strict else low <= high
    check(ok, field, f"lower bound must be {'<' if strict else '<='} upper bound, got {bounds}")


def as_dict(settings: Any) -> dict[str, Any]:
    """Plain nested dict/list form of a settings dataclass (YAML- and JSON-friendly), without
    its fields that are not config keys (``metadata={"config": False}``)."""
    data = _plain(dataclasses.asdict(settings))
    for f in dataclasses.fields(settings):
        if not f.metadata.get("config", True):
            data.pop(f.name, None)
    return data


def deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Recursively merge ``override`` into a copy of ``base`` (lists are replaced)."""
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    return obj


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _prefix(path: str, message: str) -> str:
    if not path or message.startswith(path):
        return message
    return f"{path}.{message}"
