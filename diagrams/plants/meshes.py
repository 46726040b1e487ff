"""Robot models whose meshes Drake cannot read, made readable: Drake 1.51 refuses STL and
COLLADA (.dae) meshes at parse time (it makes convex hulls of .obj, .vtk and .gltf only) and
its renderers skip them, while vendors ship them.

``readable_model(path, package_map)`` converts each such mesh once, with trimesh (and pycollada
for .dae), into an OBJ (with its normals and one colour per material) in a cache keyed by the
mesh file's content, and returns a copy of the model file whose mesh references name the
copies (every other reference, of meshes, textures and included files, made absolute, so
that the copy reads as the original: the model is read as XML, comments skipped, any quoting,
MJCF's ``<compiler meshdir texturedir>`` followed, SDF's ``<uri>`` inside ``<mesh>`` only),
without URDF's ``<safety_controller>`` tags (ROS's soft limits, which Drake ignores with a warning per
joint at each parse). A model with nothing to convert is returned as it is; the user's files
are never modified. The cache is
``$XDG_CACHE_HOME/ibvs/meshes`` (``~/.cache/ibvs/meshes``).
"""

from __future__ import annotations

import hashlib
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


def file_references(data: bytes) -> list[Reference] | None:
    """The files the XML model ``data`` names (comments, any quoting and character references
    as XML reads them), or None when it is not well-formed XML (Drake then says why)."""
    parser = expat.ParserCreate(encoding="UTF-8")
    found, stack, texts, folders = [], [], {}, {}

    def start(name, attributes):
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
    return found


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
    references = file_references(data)
    if references is None:  # not XML: Drake says what is wrong, on the user's file
        return path
    pieces, last, converted = [], 0, False
    for reference in sorted(references, key=lambda reference: reference.start):
        value = reference.value
        if "://" in value and not value.startswith(("package://", "file://")):
            continue  # model://, http://: Drake's to resolve
        found = resolve(value, path.parent / reference.folder, package_map, field,
                        reference.kind)
        if found is None:
            continue  # a file other than a mesh that is missing: Drake's to say
        if reference.kind == "mesh" and found.suffix.lower() in CONVERTED:
            found = converted_mesh(found, field)
            converted = True
        written = found.as_uri() if reference.uri else escape(str(found), {'"': "&quot;",
                                                                            "'": "&apos;"})
        pieces += [data[last:reference.start], written.encode()]
        last = reference.end
    if not converted:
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
