"""Per-episode draws of the scenario language: a number may be a range, any field a choice.

In a scenario (YAML or dict), a field of the EV (its initial state and reference speed,
:data:`EGO_DRAWABLE`), of a scripted TV, a queue or an event may be written as

- a range ``[lo, hi]`` of numbers: drawn uniformly per episode (integer fields: from
  ``lo`` to ``hi`` inclusive);
- ``{choice: [a, b, ...]}``: one option with equal chance; an option may itself be a
  range, e.g. ``speed: {choice: [0.0, [5.0, 15.0]]}`` (a stop, or a speed in 5-15 m/s).

:func:`extract` finds these specs in a config mapping and replaces each by a
representative value, so that the rest of the config validates as usual;
:func:`apply` draws them from the env's generator at reset, always in the same order
(the order of :func:`extract`), so the episode seed alone decides the draw. A config
without specs draws nothing and leaves the generator untouched.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

import numpy as np

from gridmpc_env._validation import ConfigError

CHOICE = "choice"
EGO_DRAWABLE = ("s", "d", "speed", "lateral_speed", "heading", "reference_speed")
"""EV fields a scenario may draw per episode: the planner and the action space are built
from the others (bounds, sizes, model) before the first reset."""

Path = tuple[str | int, ...]


@dataclass(frozen=True)
class Draw:
    """One field drawn per episode: where it is and what it may take."""

    path: Path
    """Keys down to the field, e.g. ``("tvs", 0, "s_ahead")``."""
    options: tuple[Any, ...]
    """The choices; a ``(lo, hi)`` tuple is a range. A plain range is one option."""
    integer: bool
    """Integer field: ranges are drawn inclusively as integers."""
    written: Any
    """The spec as written (for ``to_dict``)."""

    def sample(self, rng: np.random.Generator) -> Any:
        option = self.options[int(rng.integers(len(self.options)))] if len(self.options) > 1 else self.options[0]
        return self._value(option, rng)

    def low(self) -> Any:
        """The representative value a config is validated with (a range's low end)."""
        option = self.options[0]
        return option[0] if isinstance(option, tuple) else option

    def high(self) -> Any:
        option = self.options[-1]
        return option[1] if isinstance(option, tuple) else option

    def _value(self, option: Any, rng: np.random.Generator) -> Any:
        if not isinstance(option, tuple):
            return option
        lo, hi = option
        if self.integer:
            return int(rng.integers(int(lo), int(hi) + 1))
        return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def format_path(path: Path) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


# --- where specs may appear -----------------------------------------------------------------
def _scalar_kind(hint: Any) -> str | None:
    """'number', 'integer', 'other' for a scalar annotation (optional or not), None otherwise."""
    if get_origin(hint) in (Union, types.UnionType):
        kinds = {_scalar_kind(arg) for arg in get_args(hint) if arg is not type(None)}
        if None in kinds:
            return None
        return "number" if "number" in kinds else ("integer" if "integer" in kinds else "other")
    if hint is float:
        return "number"
    if hint is int:
        return "integer"
    if hint in (str, bool) or get_origin(hint) is Literal:
        return "other"
    return None


def _is_range(value: Any) -> bool:
    return (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    )


def _is_choice(value: Any) -> bool:
    return isinstance(value, Mapping) and set(value) == {CHOICE}


def _parse(value: Any, kind: str, key: str) -> tuple[Any, ...] | None:
    """The options of a spec, or None if ``value`` is a plain value."""
    if _is_choice(value):
        options = value[CHOICE]
        if not isinstance(options, list | tuple) or not options:
            raise ConfigError(f"{key}: {CHOICE} needs a non-empty list of options, got {options!r}")
        return tuple(_option(o, kind, f"{key}.{CHOICE}[{i}]") for i, o in enumerate(options))
    if isinstance(value, list | tuple):
        if kind in ("number", "integer"):
            return (_option(value, kind, key),)
        raise ConfigError(f"{key}: a list is a range [lo, hi] of numbers; for a choice write {{{CHOICE}: [...]}}")
    return None


def _option(option: Any, kind: str, key: str) -> Any:
    if isinstance(option, list | tuple):
        if kind not in ("number", "integer") or not _is_range(option):
            raise ConfigError(f"{key}: a range must be [lo, hi] of two numbers on a numeric field, got {option!r}")
        lo, hi = option
        if lo > hi:
            raise ConfigError(f"{key}: a range needs lo <= hi, got {list(option)}")
        if kind == "integer" and (lo != int(lo) or hi != int(hi)):
            raise ConfigError(f"{key}: an integer range needs whole numbers, got {list(option)}")
        return (lo, hi)
    if _is_choice(option):
        raise ConfigError(f"{key}: options of a {CHOICE} cannot be choices themselves")
    return option


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """``get_type_hints`` of a config dataclass, evaluated once per class (it evaluates every
    annotation anew: a fifth of a mixture env's reset)."""
    return get_type_hints(cls)


@functools.cache
def _sections(cls: type) -> dict[str, type]:
    """List-valued fields of ``cls`` whose items are dataclasses that may hold specs."""
    out = {}
    for name, hint in _hints(cls).items():
        if get_origin(hint) is tuple:
            args = get_args(hint)
            if len(args) == 2 and args[1] is Ellipsis and dataclasses.is_dataclass(args[0]):
                out[name] = typing.cast(type, args[0])
    return out


def _walk(data: Any, cls: type, path: Path, only: Sequence[str] | None, found: list[Draw]) -> None:
    """Collect the specs of a mapping ``data`` meant for dataclass ``cls``."""
    if not isinstance(data, Mapping):
        return  # build() reports the type error, naming the key
    hints = _hints(cls)
    sections = _sections(cls)
    for name, value in data.items():
        if name not in hints:
            continue  # build() reports the unknown key
        key = format_path((*path, name))
        if name in sections:
            if isinstance(value, list | tuple):
                for i, item in enumerate(value):
                    _walk(item, sections[name], (*path, name, i), None, found)
            continue
        kind = _scalar_kind(hints[name])
        if kind is None:
            continue
        options = _parse(value, kind, key)
        if options is None:
            continue
        if only is not None and name not in only:
            raise ConfigError(f"{key}: cannot be drawn per episode (the EV may draw {', '.join(only)})")
        found.append(Draw((*path, name), options, kind == "integer", copy.deepcopy(value)))


def extract(data: Mapping[str, Any], sections: Mapping[str, tuple[type, Sequence[str] | None]]) -> tuple[Draw, ...]:
    """The specs in ``data``'s ``sections`` (name -> (dataclass, drawable fields or None for
    all)); a section may be one mapping or a list of them. Bad specs raise naming the key."""
    found: list[Draw] = []
    for name, (cls, only) in sections.items():
        value = data.get(name)
        if isinstance(value, list | tuple):
            for i, item in enumerate(value):
                _walk(item, cls, (name, i), only, found)
        else:
            _walk(value, cls, (name,), only, found)
    return tuple(found)


def substitute(data: Mapping[str, Any], values: Mapping[Path, Any]) -> dict[str, Any]:
    """A deep copy of ``data`` with the value at each path replaced."""
    out = copy.deepcopy(dict(data))
    for path, value in values.items():
        node: Any = out
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value
    return out


def apply(data: Mapping[str, Any], draws: Sequence[Draw], rng: np.random.Generator) -> dict[str, Any]:
    """``data`` with every draw sampled from ``rng``, in order."""
    return substitute(data, {d.path: d.sample(rng) for d in draws})
