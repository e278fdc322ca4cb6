"""Nested mappings (a YAML node, a checkpoint's config) <-> the settings dataclasses, checked against their types.

:func:`from_mapping` builds a dataclass from a mapping, recursing into the fields whose type is a dataclass; the
field annotations (strings under ``from __future__ import annotations``, resolved with ``typing.get_type_hints``)
say what each value must be:

- a dataclass: a mapping (``None``, an empty YAML node, gives the defaults) or an instance;
- ``bool`` / ``int`` / ``float`` / ``str``: a value of that type (``int`` is accepted for ``float`` and converted;
  ``bool`` is never taken for a number);
- ``Optional[X]``: ``None`` or an ``X``; ``Literal[...]``: one of the literals; an ``Enum``: a member, its name or
  its value;
- ``Tuple[X, ...]`` / ``Tuple[X, Y]`` / ``List[X]``: a list, tuple or other sequence (becomes a tuple / list),
  each item an ``X``;
- ``Dict[str, X]`` / ``Mapping[str, X]``: a mapping; ``Any``: anything.

Absent keys take the field defaults. A nested mapping fills in the enclosing field's default, not the nested
dataclass's own: where ``CoreConfig.forecast`` defaults to ``ForecastConfig(decelerating_agents=True)``,
``{"forecast": {"hold_steps": 3}}`` keeps ``decelerating_agents=True``. Every error is a ``ValueError`` that names
the dotted path (``CoreConfig.sampling.num_steps``), what was expected and what arrived; an unknown key names the
allowed keys.
Callers convert OmegaConf nodes with ``OmegaConf.to_container(node, resolve=True)``; a ``DictConfig`` / ``ListConfig``
is accepted as it is too (a mapping / a sequence; interpolations resolve on access).

:func:`check_types` applies the same rules to an instance built directly (the settings dataclasses call it first in
``__post_init__``, then check their ranges with :mod:`flowdrive_planner.validation`). :func:`to_mapping` is the
inverse of :func:`from_mapping` (tuples as lists, enums as names), ready for YAML and JSON.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import enum
import numbers
import typing
from typing import Any, Dict, Mapping, Type, TypeVar

__all__ = ["check_types", "from_mapping", "to_mapping"]

T = TypeVar("T")
_NONE = type(None)
_HINTS: Dict[type, Dict[str, Any]] = {}


def _value_text(value: object) -> str:
    """``value`` for an error message: its repr (shortened) and its type."""
    text = repr(value)
    if len(text) > 80:
        text = text[:77] + "..."
    return f"{text} ({type(value).__name__})"


_SCALARS = {bool: "a bool", int: "an int", float: "a number", str: "a str"}


def _type_name(hint: Any) -> str:
    """A readable name of a type hint (``an int``, ``Tuple[float, ...]``, ``SamplingConfig``)."""
    if hint in _SCALARS:
        return _SCALARS[hint]
    if isinstance(hint, type) and not typing.get_args(hint):
        return hint.__name__
    return str(hint).replace("typing.", "")


def _fail(path: str, hint: Any, value: object) -> ValueError:
    hint_text = ""
    if isinstance(value, str) and "${" in value:
        hint_text = "; an unresolved interpolation: convert with OmegaConf.to_container(node, resolve=True)"
    return ValueError(f"{path}: expected {_type_name(hint)}, got {_value_text(value)}{hint_text}")


def _convert(path: str, hint: Any, value: Any) -> Any:
    """``value`` checked (and converted) against the type hint ``hint``; errors name ``path``."""
    if hint is Any:
        return value
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Union:
        if value is None and _NONE in args:
            return None
        members = [member for member in args if member is not _NONE]
        if len(members) == 1:
            return _convert(path, members[0], value)
        for member in members:
            try:
                return _convert(path, member, value)
            except ValueError:
                continue
        raise _fail(path, hint, value)
    if origin is typing.Literal:
        if any(type(value) is type(literal) and value == literal for literal in args):
            return value
        raise ValueError(f"{path}: expected one of {list(args)}, got {_value_text(value)}")
    if origin in (tuple, list):
        if isinstance(value, (str, bytes)) or not isinstance(value, collections.abc.Sequence):  # also a ListConfig
            raise _fail(path, hint, value)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ValueError(f"{path}: expected {len(args)} values ({_type_name(hint)}), got {len(value)}")
            items = [_convert(f"{path}[{i}]", item_hint, item) for i, (item_hint, item) in enumerate(zip(args, value))]
        else:
            item_hint = args[0] if args else Any
            items = [_convert(f"{path}[{i}]", item_hint, item) for i, item in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if isinstance(origin, type) and issubclass(origin, collections.abc.Mapping):  # Dict, Mapping
        if not isinstance(value, Mapping):
            raise _fail(path, hint, value)
        value_hint = args[1] if len(args) == 2 else Any
        return {key: _convert(f"{path}[{key!r}]", value_hint, item) for key, item in value.items()}
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        if value is None:
            value = {}
        if not isinstance(value, Mapping):
            raise ValueError(f"{path}: expected a mapping for {hint.__name__}, got {_value_text(value)}")
        return from_mapping(hint, value, path)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return _enum(path, hint, value)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise _fail(path, hint, value)
    if hint is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
        raise _fail(path, hint, value)
    if hint is float:
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
        raise _fail(path, hint, value)
    if isinstance(hint, type):
        if isinstance(value, hint):
            return value
        raise _fail(path, hint, value)
    return value  # a hint this helper does not model (a TypeVar, a Callable, ...): the dataclass checks it


def _enum(path: str, enum_type: Type[enum.Enum], value: Any) -> enum.Enum:
    if isinstance(value, enum_type):
        return value
    if isinstance(value, str) and value in enum_type.__members__:
        return enum_type[value]
    if not isinstance(value, bool):
        try:
            return enum_type(value)
        except ValueError:
            pass
    names = list(enum_type.__members__)
    raise ValueError(f"{path}: expected one of {names} ({enum_type.__name__}), got {_value_text(value)}")


def _field_types(config_type: type) -> Dict[str, Any]:
    """The resolved annotations of a dataclass (string annotations evaluated in the class's module; cached)."""
    hints = _HINTS.get(config_type)
    if hints is None:
        hints = _HINTS[config_type] = typing.get_type_hints(config_type)
    return hints


def check_types(config: Any) -> None:
    """Check every init field of the dataclass instance ``config`` against its annotation, converting like
    :func:`from_mapping` (a list becomes a tuple, an int a float, a nested mapping its dataclass); the converted
    values are stored back (frozen dataclasses too). Errors name ``Type.field``.

    Raises:
        ValueError: a value of the wrong type.
    """
    config_type = type(config)
    hints = _field_types(config_type)
    for item in dataclasses.fields(config):
        if not item.init:
            continue
        value = getattr(config, item.name)
        converted = _convert(f"{config_type.__name__}.{item.name}", hints[item.name], value)
        if converted is not value:
            object.__setattr__(config, item.name, converted)


def from_mapping(config_type: Type[T], values: Mapping[str, Any], path: str = "") -> T:
    """An instance of the dataclass ``config_type`` from the nested mapping ``values`` (module docstring).

    Args:
        config_type: a dataclass (frozen or not).
        values: ``{field: value}``; nested dataclass fields as nested mappings. Absent fields take their defaults.
        path: the dotted name of ``values`` in error messages (default: ``config_type.__name__``).

    Raises:
        ValueError: an unknown key (naming the allowed ones), a value of the wrong type (naming the expected type
            and the value), or whatever the dataclass's own checks raise.
    """
    if not (isinstance(config_type, type) and dataclasses.is_dataclass(config_type)):
        raise TypeError(f"from_mapping: expected a dataclass type, got {config_type!r}")
    path = path or config_type.__name__
    if not isinstance(values, Mapping):
        raise ValueError(f"{path}: expected a mapping, got {_value_text(values)}")
    fields = {item.name: item for item in dataclasses.fields(config_type) if item.init}
    unknown = sorted(str(key) for key in values if key not in fields)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; expected a subset of {sorted(fields)}")
    hints = _field_types(config_type)
    arguments = {
        name: _convert(f"{path}.{name}", hints[name], _onto_field_default(fields[name], hints[name], value))
        for name, value in values.items()
    }
    return config_type(**arguments)


def _merged(base: Mapping[str, Any], update: Mapping[str, Any]) -> Dict[str, Any]:
    """``base`` with ``update``'s keys replaced, nested mappings merged key by key."""
    merged = dict(base)
    for key, value in update.items():
        below = merged.get(key)
        merged[key] = _merged(below, value) if isinstance(below, dict) and isinstance(value, Mapping) else value
    return merged


def _onto_field_default(item: dataclasses.Field, hint: Any, value: Any) -> Any:
    """A mapping given for a field whose default is a dataclass instance, merged onto that default (the enclosing
    class's choice, which may differ from the nested class's own defaults); ``None`` for a (non-optional) dataclass
    field is that default; any other value as it is."""
    if value is None and isinstance(hint, type) and dataclasses.is_dataclass(hint):
        value = {}
    if not isinstance(value, Mapping):
        return value
    if item.default_factory is not dataclasses.MISSING:
        default = item.default_factory()
    elif item.default is not dataclasses.MISSING:
        default = item.default
    else:
        return value
    if not (dataclasses.is_dataclass(default) and not isinstance(default, type)):
        return value
    return _merged(to_mapping(default), value)


def _plain_value(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_mapping(value)
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, Mapping):
        return {key: _plain_value(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain_value(item) for item in value]
    return value


def to_mapping(config: Any) -> Dict[str, Any]:
    """The dataclass instance ``config`` as a plain nested dict (tuples as lists, enums as names) that
    :func:`from_mapping` turns back into an equal instance."""
    if not (dataclasses.is_dataclass(config) and not isinstance(config, type)):
        raise TypeError(f"to_mapping: expected a dataclass instance, got {type(config).__name__}")
    return {item.name: _plain_value(getattr(config, item.name)) for item in dataclasses.fields(config)}
