"""Values typed on the command line, without rclpy: YAML into a message's fields
(``ros2 service call``), and parameter values to and from text (``ros2 param``).

rosidl_runtime_py (what ros2cli uses) is not installed here; these walk a message the way
:mod:`ros2_lite.yamlfmt` does, from ``get_fields_and_field_types()``. They are stricter than
ros2cli in one way: a value of the wrong kind is refused by name (``true`` for a string,
``"yes"`` for a bool) instead of being converted into something else.
"""

from __future__ import annotations

import importlib
import re
from typing import Any

from ros2_lite.yamlfmt import element_type, is_message, message_fields


class BadValue(ValueError):
    """A value that does not fit its field; the message names the field."""


def _yaml():
    import yaml
    return yaml


def load_mapping(text: str, what: str = "VALUES") -> dict:
    """``text`` as a YAML mapping (``"{data: true}"``); empty text or ``{}`` is an empty one."""
    yaml = _yaml()
    try:
        value = yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BadValue(f"{what} {text!r} is not YAML ({first}); write it like \"{{data: true}}\"") from None
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise BadValue(f"{what} {text!r} is not a YAML mapping of field names to values; "
                          f"write it like \"{{data: true}}\"")
    return value


# -- YAML into message fields -------------------------------------------------------------

# rosidl's generated setters check ranges only with ROS_PYTHON_CHECK_FIELDS set; this does always.
_INTEGERS = {"byte": (0, 255), "char": (0, 255),
             **{f"{u}int{bits}": ((0, (1 << bits) - 1) if u else (-(1 << bits - 1), (1 << bits - 1) - 1))
                for bits in (8, 16, 32, 64) for u in ("", "u")}}
_FLOATS = {"float", "double", "float32", "float64"}
_STRINGS = {"string", "wstring"}
_BOUNDED = re.compile(r"(w?string)<\d+>")


def _message_class(type_str: str):
    """``geometry_msgs/Point`` (a field's type string) -> the class."""
    package, _, name = type_str.rpartition("/")
    package = package.split("/")[0]
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _scalar(value: Any, type_str: str, where: str) -> Any:
    base = _BOUNDED.sub(r"\1", type_str)
    if base == "boolean":
        if not isinstance(value, bool):
            raise BadValue(f"{where} is a bool: give true or false, not {value!r}")
        return value
    if base in _INTEGERS:
        if base == "char" and isinstance(value, str) and len(value) == 1:
            return ord(value)
        low, high = _INTEGERS[base]
        if isinstance(value, bool) or not isinstance(value, int):
            raise BadValue(f"{where} is an integer ({base}), not {value!r}")
        if not low <= value <= high:
            raise BadValue(f"{where} is a {base}: {value} is not in [{low}, {high}]")
        return value
    if base == "octet":
        if isinstance(value, bytes) and len(value) == 1:
            return value
        if isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 255:
            return bytes([value])
        raise BadValue(f"{where} is a byte: give a number 0..255, not {value!r}")
    if base in _FLOATS:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise BadValue(f"{where} is a number ({base}), not {value!r}")
        return float(value)
    if base in _STRINGS:
        if not isinstance(value, str):
            raise BadValue(f"{where} is a string: quote the value, e.g. '{value}'")
        return value
    raise BadValue(f"{where} has a type this command cannot fill ({type_str})")


def _is_array_type(type_str: str) -> bool:
    return type_str.startswith("sequence<") or type_str.endswith("]")


def _field_value(current: Any, value: Any, type_str: str, where: str) -> Any:
    if is_message(current):
        if not isinstance(value, dict):
            raise BadValue(f"{where} is a {type(current).__name__} message: give a mapping of its fields, "
                              f"e.g. {{{', '.join(n + ': ...' for n, _, _ in message_fields(current)[:2])}}}")
        fill_message(current, value, where)
        return current
    if _is_array_type(type_str):
        etype = element_type(type_str)
        if isinstance(value, (bytes, bytearray)) and etype in ("uint8", "octet", "char"):
            return bytes(value) if etype == "octet" else list(value)
        if not isinstance(value, list):
            raise BadValue(f"{where} is an array ({type_str}): give a list, e.g. [1, 2]")
        if "/" in etype:
            cls = _message_class(etype)
            items = []
            for i, item in enumerate(value):
                element = cls()
                if not isinstance(item, dict):
                    raise BadValue(f"{where}[{i}] is a {cls.__name__} message: give a mapping of its fields")
                fill_message(element, item, f"{where}[{i}]")
                items.append(element)
            return items
        return [_scalar(item, etype, f"{where}[{i}]") for i, item in enumerate(value)]
    return _scalar(value, type_str, where)


def fill_message(msg: Any, values: dict, where: str = "") -> Any:
    """Set the fields of ``msg`` named in ``values`` (nested mappings for nested messages)."""
    types = type(msg).get_fields_and_field_types()
    for name, value in values.items():
        path = f"{where}.{name}" if where else str(name)
        if name not in types:
            owner = where or type(msg).__name__
            raise BadValue(f"{owner} has no field '{name}'; its fields: {', '.join(types) or '(none)'}")
        converted = _field_value(getattr(msg, name), value, types[name], path)
        try:
            setattr(msg, name, converted)
        except (AssertionError, TypeError, ValueError) as exc:  # the generated setter's own checks
            raise BadValue(f"{path}: {exc}") from None
    return msg


# -- parameter values ----------------------------------------------------------------------

# rcl_interfaces/msg/ParameterType numbers
NOT_SET, BOOL, INTEGER, DOUBLE, STRING, BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = range(10)
TYPE_NAMES = {NOT_SET: "not set", BOOL: "boolean", INTEGER: "integer", DOUBLE: "double", STRING: "string",
              BYTE_ARRAY: "byte array", BOOL_ARRAY: "boolean array", INTEGER_ARRAY: "integer array",
              DOUBLE_ARRAY: "double array", STRING_ARRAY: "string array"}
_FIELDS = {BOOL: "bool_value", INTEGER: "integer_value", DOUBLE: "double_value", STRING: "string_value",
           BYTE_ARRAY: "byte_array_value", BOOL_ARRAY: "bool_array_value",
           INTEGER_ARRAY: "integer_array_value", DOUBLE_ARRAY: "double_array_value",
           STRING_ARRAY: "string_array_value"}
# What `ros2 param get` says before the value.
_LABELS = {BOOL: "Boolean value is:", INTEGER: "Integer value is:", DOUBLE: "Double value is:",
           STRING: "String value is:", BYTE_ARRAY: "Byte values are:", BOOL_ARRAY: "Boolean values are:",
           INTEGER_ARRAY: "Integer values are:", DOUBLE_ARRAY: "Double values are:",
           STRING_ARRAY: "String values are:"}
INT64 = (-(1 << 63), (1 << 63) - 1)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def parse_parameter(text: str, declared: int | None = None) -> tuple[int, Any]:
    """The (ParameterType, Python value) that ``text`` means, read as YAML like ros2cli does
    (``15`` an integer, ``15.0`` a double, ``true`` a bool, ``[1, 2]`` an integer array,
    anything else the text as a string).

    With the parameter's ``declared`` type, a value that fits it is given that type: an
    integer for a double parameter, ``[]`` for any array, an integer list for a double array.
    """
    yaml = _yaml()
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    if isinstance(value, bool):
        kind = BOOL
    elif _is_int(value):
        kind = INTEGER
    elif isinstance(value, float):
        kind = DOUBLE
    elif isinstance(value, str):
        kind = STRING
    elif isinstance(value, list) and value:
        if all(isinstance(v, bool) for v in value):
            kind = BOOL_ARRAY
        elif all(_is_int(v) for v in value):
            kind = INTEGER_ARRAY
        elif all(_is_int(v) or isinstance(v, float) for v in value):
            kind, value = DOUBLE_ARRAY, [float(v) for v in value]
        elif all(isinstance(v, str) for v in value):
            kind = STRING_ARRAY
        else:
            raise BadValue(f"{text!r} mixes types; a parameter array holds one type "
                              "(bools, integers, doubles or strings)")
    elif isinstance(value, list):
        kind = declared if declared in (BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY) \
            else STRING_ARRAY
    else:  # null, a mapping...: the text itself, as ros2cli does
        kind, value = STRING, text
    if kind == INTEGER and not INT64[0] <= value <= INT64[1]:
        raise BadValue(f"{text} does not fit a parameter integer (64 bits)")
    if kind == INTEGER_ARRAY and not all(INT64[0] <= v <= INT64[1] for v in value):
        raise BadValue(f"{text} has numbers that do not fit a parameter integer (64 bits)")
    # Fit the declared type where that changes nothing of the value.
    if declared == DOUBLE and kind == INTEGER:
        kind, value = DOUBLE, float(value)
    elif declared == DOUBLE_ARRAY and kind == INTEGER_ARRAY:
        kind, value = DOUBLE_ARRAY, [float(v) for v in value]
    elif declared == STRING and kind != STRING and not isinstance(value, list):
        kind, value = STRING, text
    return kind, value


def parameter_value(kind: int, value: Any):
    """An rcl_interfaces/msg/ParameterValue."""
    from rcl_interfaces.msg import ParameterValue

    msg = ParameterValue(type=kind)
    if kind != NOT_SET:
        setattr(msg, _FIELDS[kind], bytes(value) if kind == BYTE_ARRAY else value)
    return msg


def python_value(msg) -> Any:
    """A ParameterValue's value as plain Python (lists for arrays, None when not set)."""
    if msg.type == NOT_SET:
        return None
    value = getattr(msg, _FIELDS[msg.type])
    if msg.type == BYTE_ARRAY:
        return [b if isinstance(b, int) else b[0] for b in value]
    if msg.type in (BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY):
        return [v.item() if hasattr(v, "item") else v for v in value]
    return value


def get_text(msg, hide_type: bool = False) -> str:
    """What ``ros2 param get`` prints for a value: ``Integer value is: 15``."""
    value = python_value(msg)
    if msg.type == NOT_SET:
        return "None" if hide_type else "Parameter not set."
    return str(value) if hide_type else f"{_LABELS[msg.type]} {value}"


def dump_text(node_name: str, values: dict[str, Any]) -> str:
    """A parameter file (``--params-file``) for ``node_name``: names with dots nest, as
    ``ros2 param dump`` writes them."""
    tree: dict[str, Any] = {}
    for name, value in values.items():
        if value is None:
            continue  # an unset parameter has no value a file could give
        parts = name.split(".")
        where = tree
        for part in parts[:-1]:
            where = where.setdefault(part, {})
        where[parts[-1]] = value
    return _yaml().safe_dump({node_name: {"ros__parameters": tree}}, default_flow_style=False)
