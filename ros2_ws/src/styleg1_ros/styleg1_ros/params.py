"""Node options as declared ROS parameters: one dataclass per node, read the ROS way.

Each field of an options dataclass made with :func:`option` becomes a read-only parameter with its
description and range, so ``ros2 param describe``, ``--ros-args -p name:=value`` and ``--params-file
node.yaml`` work as on any ROS 2 node, and a value out of range or not among the choices is refused with
the parameter's name before the node serves. The dataclass is the one declaration: the node reads its
options from the returned instance, and :func:`ros_params` writes the matching command line for the
launcher and the tests.

Types: ``bool``, ``int``, ``float``, ``str``; ``list[int]`` / ``list[str]`` (an empty list is the
default "none"); a ``Path | None`` option is a string parameter where "" means None.
"""
from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")



class ParameterError(ValueError):
    """A ROS parameter a node cannot take (out of range, wrong type, not one of its choices): said in one line."""

def option(default: Any, description: str, *, lo: float | None = None, hi: float | None = None,
           choices: tuple | None = None, dynamic: bool = False) -> Any:
    """A dataclass field that is also a ROS parameter (``dynamic``: the value's type may vary, e.g. a
    priority given as "auto" or as 20)."""
    meta = {"description": description, "lo": lo, "hi": hi, "choices": choices, "dynamic": dynamic}
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _kind(tp) -> str:
    """'bool' | 'int' | 'float' | 'str' | 'path' | 'int_list' | 'str_list' for an annotation."""
    if tp in (bool, int, float, str):
        return tp.__name__
    if tp is Path:
        return "path"
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is list:
        return "int_list" if args == (int,) else "str_list"
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)) and Path in args:
        return "path"
    raise TypeError(f"unsupported option type {tp!r}")


def declare_options(node, cls: type[T]) -> T:
    """Declare every option of ``cls`` on ``node`` and return the values (defaults overridden by
    ``--ros-args -p`` / ``--params-file``). ValueError naming the parameter for a bad value."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        kind, m = _kind(hints[f.name]), f.metadata
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        desc = m.get("description", "")
        if m.get("choices"):
            desc += f" (one of {', '.join(map(str, m['choices']))})"
        d = ParameterDescriptor(description=desc, read_only=True, dynamic_typing=bool(m.get("dynamic")))
        lo, hi = m.get("lo"), m.get("hi")
        if kind == "float" and lo is not None and hi is not None:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        elif kind == "int" and lo is not None and hi is not None:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        if kind == "path":
            default = "" if default is None else str(default)
        elif kind == "float":
            default = float(default)
        if kind in ("int_list", "str_list") and not default:
            # an empty array carries no type for rclpy; declare it typed
            from rclpy.parameter import Parameter

            ptype = Parameter.Type.INTEGER_ARRAY if kind == "int_list" else Parameter.Type.STRING_ARRAY
            value = node.declare_parameter(f.name, ptype, d).value
            value = [] if value is None else value
        else:
            try:
                value = node.declare_parameter(f.name, default, d).value
            except Exception as e:  # rclpy raises its own types for out-of-range / wrong-type overrides
                raise ParameterError(f"{node.get_name()}: parameter {f.name!r}: {e}") from None
        if kind == "float" and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if m.get("choices") and value not in m["choices"]:
            raise ParameterError(f"{node.get_name()}: parameter {f.name!r} is {value!r}; expected one of {m['choices']}")
        if kind == "path":
            value = Path(value) if value else None
        elif kind in ("int_list", "str_list"):
            value = list(value)
        values[f.name] = value
    return cls(**values)


def ros_params(**values: Any) -> list[str]:
    """``mode="realtime", stats_out=Path("x.json")`` -> ``["--ros-args", "-p", "mode:=realtime", ...]``.
    None values are left out (the node keeps its default)."""
    out = ["--ros-args"]
    for k, v in values.items():
        if v is None:
            continue
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            text = "[" + ",".join(str(x) for x in v) + "]"
        else:
            text = str(v)
        out += ["-p", f"{k}:={text}"]
    return out if len(out) > 1 else []


def options_help(cls) -> str:
    """One line per option (for ``--help`` of an entry script)."""
    hints = typing.get_type_hints(cls)
    lines = []
    for f in dataclasses.fields(cls):
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        lines.append(f"  {f.name} ({_kind(hints[f.name])}, default {default!r}): {f.metadata.get('description', '')}")
    return "\n".join(lines)
