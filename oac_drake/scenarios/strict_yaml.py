"""Reading scenario files strictly: no duplicate keys, no alias bombs, bounded nesting."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from oac_drake.errors import ScenarioError, excerpt

#: Scenario files: at most this many bytes, values (aliases expanded) and
#: levels of nesting.
MAX_FILE_BYTES = 1_000_000
MAX_NODES = 100_000
MAX_DEPTH = 20


class _StrictLoader(yaml.SafeLoader):
    """A safe loader refusing duplicate keys, alias bombs and deep nesting.

    Aliases (``*name``) are bounded by the size of the data they expand to:
    nested aliases grow it exponentially from a few hundred bytes.
    """

    def __init__(self, stream):
        super().__init__(stream)
        self._sizes: dict[int, int] = {}
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise yaml.YAMLError(f"nested deeper than {MAX_DEPTH} levels")
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if isinstance(node, yaml.MappingNode):
            children = [child for pair in node.value for child in pair]
        else:
            children = node.value if isinstance(node, yaml.SequenceNode) else []
        size = 1 + sum(self._sizes[id(child)] for child in children)
        if size > MAX_NODES:
            raise yaml.YAMLError(
                f"the data expands to more than {MAX_NODES} values (through aliases *name?)"
            )
        self._sizes[id(node)] = size
        return node

    def construct_mapping(self, node, deep=False):
        keys = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in keys
            except TypeError:  # unhashable: the base class reports it
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {excerpt(key)}", key_node.start_mark
                )
            keys.add(key)
        return super().construct_mapping(node, deep)


# PyYAML reads YAML 1.1, whose plain scalars surprise: ``1:30`` is 90
# (sexagesimal), ``010`` is 8 (octal), ``on``/``yes`` are true and ``1e-3`` is
# a string. Scenario files are read with YAML 1.2's core schema instead, as
# every other reader a user writes them for does: only these forms are null,
# booleans and numbers; everything else is a string, which the field types
# then refuse. Digits may still be grouped with "_" (``1_000``).
_CORE_SCHEMA = (
    ("tag:yaml.org,2002:null", r"~|null|Null|NULL|", ["~", "n", "N", ""]),
    ("tag:yaml.org,2002:bool", r"true|True|TRUE|false|False|FALSE", list("tTfF")),
    (
        "tag:yaml.org,2002:int",
        r"[-+]?[0-9][0-9_]*|0o[0-7_]+|0x[0-9a-fA-F_]+",
        list("-+0123456789"),
    ),
    (
        "tag:yaml.org,2002:float",
        r"[-+]?(?:\.[0-9][0-9_]*|[0-9][0-9_]*(?:\.[0-9_]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)",
        list("-+.0123456789"),
    ),
)
# YAML 1.1's other implicit types (timestamps, "=" values, "<<" merge keys)
# are not in the core schema either: they read as strings.
_StrictLoader.yaml_implicit_resolvers = {}
for _tag, _pattern, _first in _CORE_SCHEMA:
    _StrictLoader.add_implicit_resolver(_tag, re.compile(f"^(?:{_pattern})$"), _first)


def _construct_int(loader: _StrictLoader, node) -> int:
    """A YAML 1.2 integer: decimal (leading zeros too), ``0o`` octal or ``0x`` hex."""
    text = loader.construct_scalar(node).replace("_", "")
    sign = -1 if text[:1] == "-" else 1
    digits = text[1:] if text[:1] in ("-", "+") else text
    base = {"0o": 8, "0x": 16}.get(digits[:2], 10)
    try:
        return sign * int(digits[2:] if base != 10 else digits, base)
    except ValueError:  # only an explicit !!int tag gets here with other text
        raise yaml.constructor.ConstructorError(
            None, None, f"{excerpt(text)} is not an integer", node.start_mark
        ) from None


_StrictLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)


def read_yaml(path: Path):
    """The data of a scenario file, read strictly (see :class:`_StrictLoader`)."""
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise ScenarioError(f"{path}: cannot read: {error.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(
            f"{path}: {len(raw)} bytes; a scenario file has at most {MAX_FILE_BYTES}"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte {error.start} is {raw[error.start]:#04x})"
        ) from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as error:
        message = " ".join(str(error).split())
        if len(message) > 200:
            message = message[:197] + "..."
        raise ScenarioError(f"{path}: not valid YAML: {message}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: nested deeper than {MAX_DEPTH} levels") from None
