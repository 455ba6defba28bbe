"""Message classes by type name, and messages as the YAML `ros2 topic echo` prints.

rosidl_runtime_py (what ros2cli uses) is not among the wheels, so this walks the generated
Python classes itself (`__slots__` and `SLOT_TYPES`, in .msg order) and gives the same text:
block YAML in field order, sequences truncated after `truncate_length` items with '...', and
with `no_arr` `'<sequence type: T, length: N>'` / `'<array type: T[N]>'` in place of arrays.
"""

from __future__ import annotations

import array
import importlib
import sys
from typing import Any

import numpy as np
from rosidl_parser import definition
import yaml


def message_class(type_name: str) -> type:
    """The class of 'pkg/msg/Type' (or 'pkg/Type'); ValueError naming what is wrong."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != 'msg':
        raise ValueError(f"The message type '{type_name}' is invalid (expected pkg/msg/Type)")
    package, _, name = parts
    try:
        module = importlib.import_module(f'{package}.msg')
    except ImportError as exc:
        raise ValueError(f"The message type '{type_name}' is invalid: {exc}") from None
    cls = getattr(module, name, None)
    if cls is None or not hasattr(cls, 'get_fields_and_field_types'):
        raise ValueError(f"The message type '{type_name}' is invalid: no {name} in {package}")
    return cls


def is_message(value: Any) -> bool:
    return hasattr(type(value), 'get_fields_and_field_types')


def _type_name(value_type: Any) -> str:
    if isinstance(value_type, definition.BasicType):
        return value_type.typename
    if isinstance(value_type, definition.AbstractWString):
        return 'wstring'
    if isinstance(value_type, definition.AbstractString):
        return 'string'
    if isinstance(value_type, definition.NamespacedType):
        return '/'.join(value_type.namespaced_name())
    if isinstance(value_type, definition.NamedType):
        return value_type.name
    return 'unknown'


def abbreviated_array(value: Any, field_type: Any) -> str:
    """ros2cli's `--no-arr` text of an array or sequence field."""
    item = _type_name(field_type.value_type)
    if isinstance(field_type, definition.Array):
        return f'<array type: {item}[{field_type.size}]>'
    if isinstance(field_type, definition.BoundedSequence):
        return f'<sequence type: {item}[{field_type.maximum_size}], length: {len(value)}>'
    return f'<sequence type: {item}, length: {len(value)}>'


def to_plain(value: Any, field_type: Any = None, *, truncate_length: int | None = None,
             no_arr: bool = False, no_str: bool = False) -> Any:
    """`value` (a message, sequence or scalar) as plain dicts, lists and Python scalars."""
    options = {'truncate_length': truncate_length, 'no_arr': no_arr, 'no_str': no_str}
    if is_message(value):
        return {slot[1:]: to_plain(getattr(value, slot), slot_type, **options)
                for slot, slot_type in zip(value.__slots__, value.SLOT_TYPES, strict=False)}
    if isinstance(value, str):
        if no_str:
            return f'<string length: <{len(value)}>>'
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + '...'
        return value
    if isinstance(value, bytes):
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + b'...'
        return value
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        if no_arr and isinstance(field_type, definition.AbstractNestedType):
            return abbreviated_array(value, field_type)
        items = value.tolist() if isinstance(value, (array.array, np.ndarray)) else list(value)
        item_type = getattr(field_type, 'value_type', None)
        truncated = truncate_length is not None and len(items) > truncate_length
        if truncated:
            items = items[:truncate_length]
        plain = [to_plain(item, item_type, **options) for item in items]
        return plain + ['...'] if truncated else plain
    if isinstance(value, np.generic):
        return value.item()
    return value


def message_to_yaml(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """The YAML text of a message (ends with a newline), as rosidl_runtime_py writes it."""
    plain = to_plain(msg, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
    return yaml.dump(plain, allow_unicode=True, width=sys.maxsize, sort_keys=False,
                     default_flow_style=flow_style)
