"""Dotted paths (``controller.gain``, ``camera_pose_initial.translation.2``): how sweeps,
overrides and the command line's options name a field below the top of a scenario.

In YAML text a dotted key stands for the nested mappings it names (`undotted`, which every
scenario's text goes through as it loads: a sweep's base, cases and grid, overrides, files);
on a loaded scenario a path is walked field by field, a list's entries by index (`value_at`,
`set_at`).
"""

import types
import typing

import numpy as np
import yaml

from diagrams.scenarios.checks import fields_of, is_struct, optional_type
from ibvs.validation import FieldError

MAP = "tag:yaml.org,2002:map"
STR = "tag:yaml.org,2002:str"


def undotted(text: str, source: str, schema=None) -> str:
    """The YAML ``text`` with its dotted keys (``controller.gain: 1.2``) made nested mappings,
    in any mapping of fields, merged with a mapping of the same name given beside them (in
    either order); tags and how each value is written are kept. The keys of a mapping of
    names (a field of ``schema``, a dataclass, typed ``dict``: ``robot.packages``) are names,
    and kept whole. A field given twice, and a list's entry set alone (``translation.2``: give
    the whole list), are refused naming the field."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError:
        return text  # check_yaml names the problem
    if not has_dotted_key(root):
        return text
    root.value = nested_pairs(root.value, source, "", schema, {id(root)})
    return yaml.serialize(root)


def has_dotted_key(node, seen=None) -> bool:
    """Whether a key of the mapping ``node``, or of a mapping below it, has a dot; each
    mapping looked at once (an alias names one again, or one that holds it)."""
    seen = set() if seen is None else seen
    if not isinstance(node, yaml.MappingNode) or id(node) in seen:
        return False
    seen.add(id(node))
    return any(dotted(key) or has_dotted_key(value, seen) for key, value in node.value)


def dotted(key) -> bool:
    return isinstance(key, yaml.ScalarNode) and key.tag == STR and "." in key.value


def nested_pairs(pairs: list, source: str, path: str, schema, seen: set) -> list:
    """A mapping node's (key, value) pairs with ``a.b: v`` written ``a: {b: v}``; ``schema``:
    the mapping's dataclass, None when unknown; ``seen``: the mappings walked into so far (a
    mapping an alias names again is kept as it is)."""
    heads: dict = {}  # head -> [its key node, its value node given whole, the pairs under it,
    # whether a mapping of it was given whole]
    for key, value in pairs:
        if not isinstance(key, yaml.ScalarNode) or key.tag != STR:
            heads[id(key)] = [key, value, [], False]
            continue
        head, dot, rest = key.value.partition(".")
        field = f"{path}.{head}" if path else head
        if head.isdigit() and path:
            raise FieldError(f"{field}", f"a list's entry cannot be set alone in {source}; "
                             "give the whole list")
        entry = heads.setdefault(head, [key if not dot else None, None, [], False])
        if dot:
            entry[2].append((yaml.ScalarNode(STR, rest), value))
        elif isinstance(value, yaml.MappingNode) and value.tag == MAP and entry[1] is None \
                and not entry[3] and id(value) not in seen:
            seen.add(id(value))
            entry[2], entry[3] = value.value + entry[2], True
        elif entry[1] is not None or entry[2] or entry[3]:
            raise FieldError(field, f"is given twice in {source}")
        else:
            entry[1] = value
    out = []
    for head, (key, value, inner, _) in heads.items():
        field = f"{path}.{head}" if path else str(head)
        if value is not None and inner:
            raise FieldError(field, f"is given twice in {source} (as a value and as fields)")
        key = key or yaml.ScalarNode(STR, head)
        if value is None:
            below = field_schema(schema, head)
            names = typing.get_origin(below) is dict  # a mapping of names: its keys are kept
            value = yaml.MappingNode(MAP, inner if names else nested_pairs(
                inner, source, field, below, seen))
        out.append((key, value))
    return out


def field_schema(schema, name: str):
    """The type of the field ``name`` of the dataclass ``schema`` (an Optional's type), or
    None when either is unknown."""
    if schema is None or not is_struct(schema):
        return None
    kind = fields_of(schema).get(name)
    return optional_type(kind) if typing.get_origin(kind) in (typing.Union, types.UnionType) \
        else kind


def value_at(node, path: str):
    """The value at the dotted ``path`` of ``node`` (a scenario, or any of its fields)."""
    for key in path.split("."):
        node = child(node, key, path)[1]
    return node


def set_at(node, path: str, value):
    """``node`` with ``value`` at the dotted ``path`` (a field's name at each level, a list's
    entry by index, and a rotation's ``deg``: the Rpy or AngleAxis it holds), returned; each
    level is written back, since pydrake's schema objects hand out copies."""
    return set_keys(node, path.split("."), value, path)


def set_keys(node, keys: list[str], value, path: str):
    key, rest = keys[0], keys[1:]
    holder, old = child(node, key, path)
    new = set_keys(old, rest, value, path) if rest else value
    if isinstance(old, np.ndarray):
        new = np.asarray(new, dtype=float)
    if isinstance(holder, (list, np.ndarray)):
        holder = np.array(holder, dtype=float) if isinstance(holder, np.ndarray) \
            else list(holder)
        holder[int(key)] = new
        return holder
    setattr(holder, key, new)
    if holder is not node:
        node.value = holder
    return node


def child(node, key: str, path: str):
    """(the object holding field ``key`` of ``node``, that field's value): a list's entry, a
    field, or a field of the alternative a variant (schema.Rotation) holds."""
    if isinstance(node, (list, np.ndarray)):
        if not key.isdigit() or int(key) >= len(node):
            raise FieldError(f"{path}", f"{key!r} is not an index of a list of {len(node)}")
        return node, node[int(key)]
    holder = node.value if hasattr(node, "value") and hasattr(node.value, key) else node
    if not hasattr(holder, key) or key.startswith("_"):
        raise FieldError(f"{path}", f"{type(holder).__name__} has no field {key!r}")
    return holder, getattr(holder, key)
