"""Robot models whose meshes Drake cannot read, made readable: Drake 1.51 refuses STL and
COLLADA (.dae) meshes at parse time (it makes convex hulls of .obj, .vtk and .gltf only) and
its renderers skip them, while vendors ship them.

``readable_model(path, package_map)`` converts each such mesh once, with trimesh (and pycollada
for .dae), into an OBJ (with its normals and one colour per material) in a cache keyed by the
mesh file's content, and returns a copy of the model file whose mesh references name the
copies (every other reference, of meshes, textures and included files, made absolute, so
that the copy reads as the original: the model is read as XML, comments skipped, any quoting,
MJCF's ``<compiler meshdir texturedir>`` followed, SDF's ``<uri>`` inside ``<mesh>`` only),
without URDF's ``<safety_controller>`` tags (ROS's soft limits, which Drake ignores with a
warning per joint at each parse). A model with nothing to convert is returned as it is; the user's files
are never modified. The cache is
``$XDG_CACHE_HOME/ibvs/meshes`` (``~/.cache/ibvs/meshes``).
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote, urlparse
from xml.parsers import expat
from xml.sax.saxutils import escape

from ibvs.files import cache_dir as project_cache, read_text_file, write_atomically, writing_cache
from ibvs.validation import FieldError

CONVERTED = (".stl", ".dae")
# Left out of the copy, its line breaks kept: Drake's messages give the user's line numbers.
SAFETY_CONTROLLER = re.compile(rb"[ \t]*<safety_controller\b[^>]*/>[ \t]*")
# What names a file, by element: (the attribute, or None for the element's text; what it is;
# the MJCF compiler's folder it is relative to). SDF's <uri> counts inside <mesh> only (a
# Gazebo material's <script><uri> is not a file of the model).
FILE_ATTRIBUTES = {("mesh", "filename"): "mesh",  # URDF
                   ("texture", "filename"): "texture",  # URDF
                   ("mesh", "file"): "mesh",  # MJCF, relative to <compiler meshdir>
                   ("texture", "file"): "texture",  # MJCF, relative to <compiler texturedir>
                   ("hfield", "file"): "texture",  # MJCF, as textures
                   ("include", "file"): "include"}  # MJCF
FILE_TEXTS = {("mesh", "uri"): "mesh", ("include", "uri"): "include",  # SDF
              ("material", "drake:diffuse_map"): "texture"}
MJCF_FOLDERS = {"mesh": "meshdir", "texture": "texturedir"}
QUOTES = {'"': "&quot;", "'": "&apos;"}
LOGGER = logging.getLogger("ibvs")


def shown_look(look: tuple) -> str:
    """A material's <color> and <texture> as a person reads them."""
    return ", ".join(f"{element} " + " ".join(f"{key}={value}" for key, value in attributes)
                     for element, *attributes in look)


@dataclass(frozen=True)
class Reference:
    """A file the model names, at bytes [start, end) of its text: ``kind`` (mesh, texture,
    include), ``value`` as written, ``folder`` (an MJCF compiler's meshdir or texturedir,
    else empty), ``uri`` (SDF's: written back as a file:// URI)."""

    start: int
    end: int
    kind: str
    value: str
    folder: str
    uri: bool


@dataclass(frozen=True)
class Mend:
    """A repair of a rule of Drake's parser that a vendor file breaks, with one obvious fix:
    bytes [start, end) of the model (from ``line``) become ``replacement`` (its line breaks
    kept), and ``said`` tells the user what was done."""

    start: int
    end: int
    replacement: str
    line: int
    said: str


def file_references(data: bytes):
    """(the files the XML model ``data`` names, the `Mend`s it needs: a URDF material defined
    again with another look becomes a reference to its first definition; a <mimic> on a
    fixed joint, which cannot move, is left out), comments, any quoting and character
    references as XML reads them; None when it is not well-formed XML (Drake then says
    why)."""
    parser = expat.ParserCreate(encoding="UTF-8")
    found, stack, texts, folders = [], [], {}, {}
    materials, mends, open_material, joint_types = {}, [], [], []

    def element_end() -> int:  # the byte after the element that ends here
        return data.index(b">", parser.CurrentByteIndex) + 1

    def start(name, attributes):
        if open_material and name in ("color", "texture"):
            open_material[-1]["look"].append((name, *sorted(attributes.items())))
        if name == "material" and "name" in attributes and stack and stack[-1] == "visual":
            open_material.append({"name": attributes["name"], "look": [],
                                  "start": parser.CurrentByteIndex,
                                  "line": parser.CurrentLineNumber})
        if name == "joint" and stack and stack[-1] == "robot":
            joint_types.append((attributes.get("name", ""), attributes.get("type", "")))
        if name == "mimic" and stack and stack[-1] == "joint" and joint_types \
                and joint_types[-1][1] == "fixed":
            mends.append(Mend(parser.CurrentByteIndex, element_end(), "",
                              parser.CurrentLineNumber,
                              f"the fixed joint {joint_types[-1][0]!r} mimics "
                              f"{attributes.get('joint', '')!r}, which a joint that cannot "
                              "move cannot do: the copy Drake reads leaves the <mimic> out"))
        if name == "compiler":
            folders.update({key: attributes[key] for key in ("meshdir", "texturedir")
                            if key in attributes})
        here = parser.CurrentByteIndex
        tag_end = data.index(b">", here)
        for attribute, value in attributes.items():
            kind = FILE_ATTRIBUTES.get((name, attribute))
            if kind is None:
                continue
            match = re.compile(rb"\b" + attribute.encode() + rb"\s*=\s*(['\"])(.*?)\1",
                               re.S).search(data, here, tag_end)
            folder = folders.get(MJCF_FOLDERS.get(kind, ""), "") if attribute == "file" else ""
            found.append(Reference(match.start(2), match.end(2), kind, value, folder, False))
        parent = stack[-1] if stack else ""
        stack.append(name)
        if (parent, name) in FILE_TEXTS:
            texts[len(stack)] = [FILE_TEXTS[(parent, name)], tag_end + 1]

    def end(name):
        opened = texts.pop(len(stack), None)
        stack.pop()
        if name == "material" and open_material and len(stack) and stack[-1] == "visual":
            material = open_material.pop()
            look = tuple(material["look"])
            first = materials.setdefault(material["name"], (look, material["line"]))
            if look and first[0] and look != first[0]:
                mends.append(Mend(
                    material["start"], element_end(),
                    f'<material name="{escape(material["name"], QUOTES)}"/>', material["line"],
                    f"the material {material['name']!r} is defined again with another look "
                    f"({shown_look(look)}): the copy Drake reads keeps its first definition, "
                    f"line {first[1]}"))
        if opened is not None:
            kind, begin = opened
            finish = parser.CurrentByteIndex
            raw = data[begin:finish]
            value = raw.strip().decode()
            if value and b"<" not in raw and b"&" not in raw:
                offset = begin + len(raw) - len(raw.lstrip())
                found.append(Reference(offset, offset + len(raw.strip()), kind, value, "",
                                       True))

    parser.StartElementHandler, parser.EndElementHandler = start, end
    try:
        parser.Parse(data, True)
    except expat.ExpatError:
        return None
    return found, mends


def cache_dir() -> Path:
    return project_cache("meshes")


def readable_model(path: Path, package_map, field: str = "robot.model") -> Path:
    """``path``, or a copy of it in the cache whose STL and DAE meshes are OBJ copies and
    whose every other file reference (meshes, textures, included files) is absolute, so that
    the copy reads as the original. ``package_map``: Drake's PackageMap, to find `package://`
    files. A mesh that is missing or cannot be converted raises a FieldError naming ``field``
    and the mesh file."""
    text = read_text_file(path, field)
    data = text.encode("utf-8")
    read = file_references(data)
    if read is None:  # not XML: Drake says what is wrong, on the user's file
        return path
    references, mends = read
    pieces, last, copied = [], 0, bool(mends)  # a copy is needed
    for mend in mends:
        LOGGER.warning("%s:%d: %s", path, mend.line, mend.said)
    for reference in sorted([*references, *mends], key=lambda edit: edit.start):
        if isinstance(reference, Mend):
            lines = data.count(b"\n", reference.start, reference.end)
            pieces += [data[last:reference.start],
                       reference.replacement.encode() + b"\n" * lines]
            last = reference.end
            continue
        if reference.start < last:
            continue  # inside what a mend left out
        value = reference.value
        if "://" in value and not value.startswith(("package://", "file://")):
            continue  # model://, http://: Drake's to resolve
        found = resolve(value, path.parent / reference.folder, package_map, field,
                        reference.kind)
        if found is None:
            continue  # a file other than a mesh that is missing: Drake's to say
        if reference.kind == "mesh" and found.suffix.lower() in CONVERTED:
            found = converted_mesh(found, field)
            copied = True
        written = found.as_uri() if reference.uri else escape(str(found), QUOTES)
        pieces += [data[last:reference.start], written.encode()]
        last = reference.end
    if not copied:
        return path
    rewritten = SAFETY_CONTROLLER.sub(b"", b"".join(pieces) + data[last:])
    digest = hashlib.sha256(rewritten).hexdigest()[:16]
    copy = cache_dir() / "models" / f"{path.stem}-{digest}{path.suffix}"
    if not copy.is_file():
        with writing_cache(cache_dir()):
            write_atomically(copy, lambda file: file.write(rewritten))
    return copy


def resolve(reference: str, folder: Path, package_map, field: str, kind: str = "mesh"):
    """The file a reference names: `package://name/...`, `file://...`, or a path (relative
    to ``folder``: the model's, or its MJCF compiler's). A missing mesh is a FieldError; a
    missing file of another ``kind`` is None (Drake says what it makes of it)."""
    if reference.startswith("package://"):
        found = package_path(reference, package_map, field, f"a {kind} ")
    elif reference.startswith("file://"):
        found = Path(unquote(urlparse(reference).path))
    else:
        found = folder / reference
    if not found.is_file():
        if kind != "mesh":
            return None
        raise FieldError(field, f"a mesh file is missing: {found} (named {reference})")
    return found.resolve()


def package_path(url: str, package_map, field: str, what: str) -> Path:
    """The path a `package://name/...` URL names. A FieldError naming ``field`` when the
    package map does not hold the package; ``what`` (with its space, or empty for the field
    itself) says what named it."""
    name, _, rest = url[len("package://"):].partition("/")
    if not package_map.Contains(name):
        raise FieldError(field, f"{what}names the package {name!r}, which is not known: add it "
                         "with robot.package_xml or robot.packages (known: "
                         f"{', '.join(sorted(package_map.GetPackageNames()))}; got {url})")
    try:
        return Path(package_map.GetPath(name)) / rest
    except RuntimeError as error:  # a remote package (drake_models) Drake could not fetch
        if "download" not in str(error):
            raise
        raise FieldError(field, f"{what}names the package {name!r}, which Drake downloads "
                         "from the internet when first used, and this machine could not "
                         "download it: give a local copy under a name of your own "
                         "(robot.packages: {my_models: FOLDER}, the model as "
                         "package://my_models/...) or use a model of example-robot-data (got "
                         f"{url})") from None


def converted_mesh(mesh: Path, field: str) -> Path:
    """The OBJ copy of ``mesh`` in the cache, converted the first time its content is seen."""
    digest = hashlib.sha256(mesh.read_bytes()).hexdigest()[:16]
    folder = cache_dir() / f"{mesh.stem}-{digest}"
    obj = folder / f"{mesh.stem}.obj"
    if obj.is_file():
        return obj
    import trimesh  # only when something is converted
    try:
        loaded = trimesh.load(str(mesh), force="scene")
        geometry = [g for g in loaded.geometry.values() if isinstance(g, trimesh.Trimesh)]
        if not geometry:
            raise ValueError("no triangles")
        for index, part in enumerate(geometry):  # textures named per mesh, not material_0.png
            if hasattr(part.visual, "material"):
                part.visual.material.name = f"{mesh.stem}_{index}"
        combined = trimesh.Scene(geometry)
        data = trimesh.exchange.obj.export_obj(combined, include_normals=True,
                                               return_texture=True, mtl_name=f"{mesh.stem}.mtl")
    except Exception as error:  # trimesh raises many kinds on a bad file
        raise FieldError(field, f"the mesh {mesh} cannot be converted to OBJ "
                         f"({type(error).__name__}: {error})") from None
    text, files = data if isinstance(data, tuple) else (data, {})
    with writing_cache(cache_dir()):
        staging = folder.with_name(f".{folder.name}-{os.getpid()}")
        staging.mkdir(parents=True, exist_ok=True)
        for name, content in files.items():
            (staging / name).write_bytes(content)
        (staging / obj.name).write_text(text)
        try:
            staging.rename(folder)
        except OSError:  # another process converted it meanwhile
            for child in staging.iterdir():
                child.unlink()
            staging.rmdir()
    return obj
