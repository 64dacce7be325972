"""``ros2msg`` schema text and type hash of a ROS 2 message type, from the installed share dirs.

The text is what rosbag2's MCAP storage stores as a schema: the root type's ``.msg`` text, then
for every nested dependency (depth first, each once, dependencies of one type in sorted order)
a newline, a line of 80 ``=``, ``MSG: pkg/msg/Name`` and that type's text. No rclpy and no
rosidl_runtime_py: the ``.msg`` files are parsed here.
"""

from __future__ import annotations

import json
import re
from functools import lru_cache
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

PRIMITIVE_TYPES: frozenset[str] = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)
SEPARATOR = "=" * 80
_NAME_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")
_MAX_DEPTH = 50


class SchemaError(ValueError):
    """A message type could not be resolved to a definition."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """(package, Name) of ``pkg/msg/Name`` or ``pkg/Name``.

    Raises
    ------
    SchemaError
        When the name has neither form.
    """
    m = _NAME_RE.match(type_name)
    if m is None:
        raise SchemaError(f"not a message type name: {type_name!r} (expected pkg/msg/Name)")
    return m.group(1), m.group(2)


def full_type_name(type_name: str) -> str:
    """The ``pkg/msg/Name`` spelling of a type name."""
    pkg, name = split_type_name(type_name)
    return f"{pkg}/msg/{name}"


def _share_file(type_name: str, suffix: str) -> Path:
    pkg, name = split_type_name(type_name)
    try:
        share = Path(get_package_share_directory(pkg))
    except (PackageNotFoundError, ValueError) as exc:
        raise SchemaError(f"package {pkg!r} of type {type_name!r} is not installed") from exc
    path = share / "msg" / f"{name}{suffix}"
    if not path.is_file():
        raise SchemaError(f"no definition {path} for type {type_name!r}")
    return path


@lru_cache(maxsize=256)
def msg_text(type_name: str) -> str:
    """Verbatim text of the ``.msg`` file of ``type_name``."""
    return _share_file(type_name, ".msg").read_text(encoding="utf-8")


def field_base_type(token: str) -> str:
    """The element type of a field type token: array and string bounds removed.

    ``float64[]`` -> ``float64``, ``int32[<=3]`` -> ``int32``, ``string<=8[2]`` -> ``string``.
    """
    base = token.split("[", 1)[0]
    return base.split("<=", 1)[0]


def resolve_field_type(base: str, package: str) -> str | None:
    """``pkg/msg/Name`` of a non-builtin field type, None for a builtin one.

    ``Header`` means ``std_msgs/msg/Header``; a bare ``Name`` lives in ``package``.
    """
    if base in PRIMITIVE_TYPES:
        return None
    if "/" in base:
        return full_type_name(base)
    if base == "Header":
        return "std_msgs/msg/Header"
    return full_type_name(f"{package}/{base}")


def dependencies(text: str, package: str) -> list[str]:
    """Sorted ``pkg/msg/Name`` of the non-builtin field types of one ``.msg`` text."""
    deps: set[str] = set()
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        resolved = resolve_field_type(field_base_type(token), package)
        if resolved is not None:
            deps.add(resolved)
    return sorted(deps)


@lru_cache(maxsize=256)
def schema_text(type_name: str) -> str:
    """The full ``ros2msg`` schema text of ``type_name`` (root text + nested definitions).

    Raises
    ------
    SchemaError
        When the type or one of its dependencies has no installed definition.
    """
    root = full_type_name(type_name)
    seen: set[str] = {root}

    def append(name: str, depth: int) -> str:
        if depth > _MAX_DEPTH:
            raise SchemaError(f"definition of {root!r} nests deeper than {_MAX_DEPTH} levels")
        text = msg_text(name)
        out = text
        for dep in dependencies(text, split_type_name(name)[0]):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{SEPARATOR}\nMSG: {dep}\n" + append(dep, depth + 1)
        return out

    return append(root, 0)


@lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type description hash of ``type_name`` from its installed ``.json``.

    Returns an empty string when the installed package carries no type description (rosbag2
    then records an empty ``type_description_hash`` too).
    """
    root = full_type_name(type_name)
    try:
        path = _share_file(root, ".json")
    except SchemaError:
        return ""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        for entry in data.get("type_hashes", []):
            if entry.get("type_name") == root:
                return str(entry.get("hash_string", ""))
    except (ValueError, AttributeError):
        return ""
    return ""
