"""Checks of a scenario's YAML text against its dataclass before it is loaded, so that every
mistake is named by its dotted field: a wrong type or shape, NaN or infinity, a duplicate or
unknown key (with the allowed ones), a rotation axis of zero length, a random value where a
fixed one is needed. Errors read ``<field>: <what is wrong> (got <value>)``.

Only the structure is checked here; what the values mean (positive focal lengths, a target
that defines the task) is each kind's ``validate``.
"""

import dataclasses
import math
import types
import typing

import yaml
from pydrake.common.schema import Transform
from ibvs.validation import FieldError

ROTATION_TAGS = {"!Rpy": {"deg"}, "!AngleAxis": {"angle_deg", "axis"}}
RANDOM_TAGS = ("!Uniform", "!UniformVector", "!Gaussian", "!GaussianVector", "!Deterministic",
               "!DeterministicVector")
MAX_SHOWN = 60  # characters of a bad value shown in a message
STRING, NULL = "tag:yaml.org,2002:str", "tag:yaml.org,2002:null"  # the tags YAML resolves


def check_yaml(schema: type, text: str, source: str) -> None:
    """Raises ValueError naming the first field of ``text`` that does not fit ``schema``."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise FieldError(f"{source}", f"not valid YAML{where}: "
                         f"{getattr(error, 'problem', None) or error}") from None
    if root is None or isinstance(root, yaml.ScalarNode) and root.value == "":
        return
    check_node(root, schema, "")


def fail(path: str, what: str, node) -> None:
    shown = node_text(node)
    if len(shown) > MAX_SHOWN:
        shown = shown[:MAX_SHOWN] + "..."
    raise FieldError(path or "scenario", f"{what} (got {shown})")


def node_text(node, room: int = MAX_SHOWN, holding: frozenset = frozenset()) -> str:
    """The node in YAML's flow style, ended once longer than ``room`` characters (a value
    that aliases repeat is not written out in full); an alias inside the node it names
    (``holding``: the nodes being written) is ``...``."""
    if isinstance(node, yaml.ScalarNode):
        return node.value if node.value else "null"
    if id(node) in holding:
        return "..."
    holding = holding | {id(node)}
    sequence = isinstance(node, yaml.SequenceNode)
    text = ""
    for item in node.value:
        if len(text) > room:
            break
        text += (", " if text else "") + (
            node_text(item, room - len(text), holding) if sequence else
            f"{item[0].value}: {node_text(item[1], room - len(text), holding)}")
    return ("[" if sequence else "{") + text + ("]" if sequence else "}")


def join(path: str, name) -> str:
    return f"{path}.{name}" if path else str(name)


def fields_of(schema) -> dict:
    """{name: type} of a dataclass or of a pydrake struct (its ``__fields__``)."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {field.name: hints[field.name] for field in dataclasses.fields(schema)}
    return {field.name: field.type for field in schema.__fields__}


def is_struct(schema) -> bool:
    """Whether ``schema`` is a dataclass or a pydrake struct (a mapping of fields)."""
    return dataclasses.is_dataclass(schema) or hasattr(schema, "__fields__")


def optional_type(schema):
    """The type an Optional ``schema`` holds (None aside)."""
    return next(option for option in typing.get_args(schema) if option is not type(None))


def check_node(node, schema, path: str) -> None:
    origin = typing.get_origin(schema)
    if schema is Transform:
        return check_transform(node, path)
    if origin is list:
        return check_list(node, typing.get_args(schema)[0], path)
    if origin is dict:
        return check_mapping(node, typing.get_args(schema)[1], path)
    if origin in (typing.Union, types.UnionType):
        if node.tag == NULL:  # an Optional field's None
            return None
        return check_node(node, optional_type(schema), path)
    if is_struct(schema):
        return check_struct(node, schema, path)
    if schema is bool:
        if not (isinstance(node, yaml.ScalarNode) and node.value.lower() in ("true", "false")):
            fail(path, "must be true or false", node)
    elif schema is int:
        check_number(node, path, integer=True)
    elif schema is float:
        check_number(node, path)
    elif schema is str:
        if node.tag != STRING:  # unquoted, 42 and true are not strings to YAML
            quoted = isinstance(node, yaml.ScalarNode) and node.tag != NULL
            fail(path, "must be a string" + (", in quotes for YAML to read it as one"
                                             if quoted else ""), node)


def check_struct(node, schema, path: str) -> None:
    fields = fields_of(schema)
    if not isinstance(node, yaml.MappingNode) or node.tag.startswith("!"):
        fail(path, f"must be a mapping of {', '.join(fields)}", node)
    for name, value in named_items(node, path):
        if name not in fields:
            fail(join(path, name), f"unknown field; allowed: {', '.join(fields)}", value)
        check_node(value, fields[name], join(path, name))


def check_list(node, item_schema, path: str) -> None:
    """A list of ``item_schema``; a list of lists must be a table (rows of one length)."""
    if not isinstance(node, yaml.SequenceNode) or node.tag.startswith("!"):
        fail(path, "must be a list", node)
    for i, item in enumerate(node.value):
        check_node(item, item_schema, f"{path}[{i}]")
    if typing.get_origin(item_schema) is list and len({len(row.value) for row in node.value}) > 1:
        fail(path, "must have rows of one length", node)


def check_mapping(node, value_schema, path: str) -> None:
    """A mapping of names to ``value_schema`` (``robot.packages``: name -> folder)."""
    if not isinstance(node, yaml.MappingNode) or node.tag.startswith("!"):
        fail(path, "must be a mapping of names to values", node)
    for name, value in named_items(node, path):
        check_node(value, value_schema, join(path, name))


def named_items(node, path: str):
    """The (name, value node) pairs of a mapping node; a name given twice, or a key that is
    not a name, is refused."""
    seen = set()
    for key, value in node.value:
        if not isinstance(key, yaml.ScalarNode) or not key.value:
            fail(path, "must have names as keys", node)
        if key.value in seen:
            fail(join(path, key.value), "is given twice", value)
        seen.add(key.value)
        yield key.value, value


def check_number(node, path: str, integer: bool = False) -> float:
    kind = "an integer" if integer else "a number"
    if not isinstance(node, yaml.ScalarNode) or node.tag.startswith("!"):
        fail(path, f"must be {kind}", node)
    if node.value.lower().lstrip("+-") in (".nan", ".inf"):  # YAML's spellings
        fail(path, "must be a finite number", node)
    try:
        value = float(node.value)
    except ValueError:
        fail(path, f"must be {kind}", node)
    if not math.isfinite(value):
        fail(path, "must be a finite number", node)
    if integer:
        try:
            int(node.value)
        except ValueError:
            fail(path, "must be an integer, written as one", node)
    return value


def check_vector(node, path: str, size: int) -> list[float]:
    if not isinstance(node, yaml.SequenceNode) or len(node.value) != size \
            or node.tag.startswith("!"):
        fail(path, f"must be {size} numbers", node)
    return [check_number(item, f"{path}[{i}]") for i, item in enumerate(node.value)]


def check_transform(node, path: str) -> None:
    """A fixed pose: ``translation`` (3 numbers) and ``rotation`` (!Rpy {deg: [3]} or
    !AngleAxis {angle_deg, axis: [3], not zero})."""
    if not isinstance(node, yaml.MappingNode) or node.tag.startswith("!"):
        fail(path, "must be a pose: {translation: [x, y, z], rotation: !Rpy {deg: [r, p, y]}}",
             node)
    for key, value in node.value:
        name, where = key.value, join(path, key.value)
        if name == "base_frame":
            continue
        if name == "translation":
            if value.tag in RANDOM_TAGS:
                fail(where, "must be a fixed translation, 3 numbers", value)
            check_vector(value, where, 3)
        elif name == "rotation":
            check_rotation(value, where)
        else:
            fail(where, "unknown field; allowed: translation, rotation, base_frame", value)


def check_rotation(node, path: str) -> None:
    if node.tag not in ROTATION_TAGS:
        fail(path, "must be !Rpy {deg: [roll, pitch, yaw]} or !AngleAxis {angle_deg: a, "
             "axis: [x, y, z]}", node)
    if not isinstance(node, yaml.MappingNode):
        fail(path, f"{node.tag} must be a mapping of {', '.join(ROTATION_TAGS[node.tag])}", node)
    values = {key.value: value for key, value in node.value}
    unknown = set(values) - ROTATION_TAGS[node.tag]
    if unknown:
        fail(join(path, sorted(unknown)[0]), f"unknown field of {node.tag}; allowed: "
             f"{', '.join(sorted(ROTATION_TAGS[node.tag]))}", node)
    if node.tag == "!Rpy":
        if "deg" in values:
            check_vector(values["deg"], join(path, "deg"), 3)
        return
    if "angle_deg" in values:
        check_number(values["angle_deg"], join(path, "angle_deg"))
    if "axis" in values:
        axis = check_vector(values["axis"], join(path, "axis"), 3)
        if math.hypot(*axis) < 1e-12:
            fail(join(path, "axis"), "must not be zero (a rotation needs a direction)",
                 values["axis"])
