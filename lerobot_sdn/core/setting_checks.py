"""Checks that every settings dataclass shares: values its field types cannot hold, and settings that only
apply together with another one.

draccus decodes ``null`` into any field and ``nan`` / ``inf`` into any float field, and no range check catches
NaN (it compares false with everything): :func:`check_field_values` refuses both by walking the dataclass's
fields, so a new field is covered without a check of its own. :func:`refuse_unused` refuses a setting given
where nothing reads it, so that it is never silently ignored.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Iterable
from typing import Any

from lerobot_sdn.plumbing.errors import SDNConfigError


def check_field_values(config: Any, prefix: str, flag_prefix: str = "--policy.") -> None:
    """Raise :class:`SDNConfigError` for the first field of the dataclass ``config`` that is ``None`` although
    its type does not allow it, or a float that is NaN or infinite.

    ``prefix`` names the fields as the user spells them after ``flag_prefix`` (``sdn.`` for ``sdn.knn_k``,
    given as ``--policy.sdn.knn_k``); the policy server's own flags have no prefix and ``flag_prefix="--"``.
    """
    hints = typing.get_type_hints(type(config))
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        name = f"{prefix}{field.name}"
        if value is None and not _allows_none(hints.get(field.name, Any)):
            kind, default = type_name(hints[field.name]), _default(field)
            if dataclasses.is_dataclass(default):
                fix = f"set its fields ({flag_prefix}{name}.<field>), or leave it out for their defaults"
            else:
                fix = f"set {flag_prefix}{name} to {kind}, or leave it out for the default {_spelled(default)}"
            raise SDNConfigError(name, f"must be {kind}, got null", fix)
        if isinstance(value, float) and not math.isfinite(value):
            raise SDNConfigError(name, f"must be a finite number, got {value}",
                                 f"set {flag_prefix}{name} to a finite number")


def refuse_unused(config: Any, prefix: str, names: Iterable[str] | None, needs: str, now: str) -> None:
    """Raise :class:`SDNConfigError` for the first of ``names`` (``None``: every field) whose value in the
    dataclass ``config`` is not its default. Called where those settings are not read: they only apply with
    ``needs`` (spelled as a flag's value, ``sdn.enable=true``), and the settings say ``now`` (``enable=false``).
    """
    fields = {field.name: field for field in dataclasses.fields(config)}
    for name in fields if names is None else names:
        value = getattr(config, name)
        if value != _default(fields[name]):
            raise SDNConfigError(f"{prefix}{name}", f"is set to {_spelled(value)} but only applies with "
                                 f"{needs}, and here {now}, so it would be ignored",
                                 f"add --policy.{needs} or drop --policy.{prefix}{name}")


def _allows_none(hint: Any) -> bool:
    union = typing.get_origin(hint) in (typing.Union, types.UnionType)
    return hint is Any or hint is type(None) or (union and type(None) in typing.get_args(hint))


def _default(field: dataclasses.Field) -> Any:
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return field.default


def _spelled(value: Any) -> str:
    """``value`` as a flag or ``sdn_config.json`` spells it (``true``, ``null``, ``["cube"]``)."""
    try:
        return json.dumps(value)
    except TypeError:
        return repr(value)


def type_name(hint: Any) -> str:
    """How an error names the type ``hint``: ``an int``, ``a list of int``, ``one of ('full', 'grounding')``."""
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return f"one of {typing.get_args(hint)}"
    name = getattr(origin or hint, "__name__", str(hint))
    if origin is not None:
        name += " of " + ", ".join(getattr(arg, "__name__", str(arg)) for arg in typing.get_args(hint))
    return f"{'an' if name[0] in 'aeiou' else 'a'} {name}"
