"""Robot models whose meshes Drake cannot read, made readable: Drake 1.51 refuses STL and
COLLADA (.dae) meshes at parse time (it makes convex hulls of .obj, .vtk and .gltf only) and
its renderers skip them, while vendors ship them.

``readable_model(path, package_map)`` converts each such mesh once, with trimesh (and pycollada
for .dae), into an OBJ (with its normals and one colour per material) in a cache keyed by the
mesh file's content, and returns a copy of the model file whose mesh references name the
copies (every other reference made absolute, so that the copy reads as the original), without
URDF's ``<safety_controller>`` tags (ROS's soft limits, which Drake ignores with a warning per
joint at each parse). A model with nothing to convert is returned as it is; the user's files
are never modified. The cache is
``$XDG_CACHE_HOME/ibvs/meshes`` (``~/.cache/ibvs/meshes``).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from ibvs.files import cache_dir as project_cache, read_text_file, write_atomically, writing_cache
from ibvs.validation import FieldError

CONVERTED = (".stl", ".dae")
# A mesh reference: URDF's <mesh filename="...">, SDF's <uri>...</uri>, MJCF's <mesh file="...">.
REFERENCES = (re.compile(r'(<mesh\b[^>]*?\bfilename\s*=\s*")([^"]+)(")'),
              re.compile(r"(<uri>\s*)([^<\s]+)(\s*</uri>)"),
              re.compile(r'(<mesh\b[^>]*?\bfile\s*=\s*")([^"]+)(")'))
# Left out of the copy, its line breaks kept: Drake's messages give the user's line numbers.
SAFETY_CONTROLLER = re.compile(r"[ \t]*<safety_controller\b[^>]*/>[ \t]*")


def cache_dir() -> Path:
    return project_cache("meshes")


def readable_model(path: Path, package_map, field: str = "robot.model") -> Path:
    """``path``, or a copy of it in the cache whose STL and DAE meshes are OBJ copies.
    ``package_map``: Drake's PackageMap, to find `package://` meshes. A mesh that is missing or
    cannot be converted raises a FieldError naming ``field`` and the mesh file."""
    text = read_text_file(path, field)
    converted = []

    def replace(match: re.Match) -> str:
        reference = match[2]
        if reference.startswith("model://") or "://" in reference and not reference.startswith(
                ("package://", "file://")):
            return match[0]
        mesh = resolve(reference, path.parent, package_map, field)
        if mesh.suffix.lower() in CONVERTED:
            mesh = converted_mesh(mesh, field)
            converted.append(mesh)
        return f"{match[1]}{mesh.as_uri() if match.re is REFERENCES[1] else mesh}{match[3]}"

    rewritten = text
    for pattern in REFERENCES:
        rewritten = pattern.sub(replace, rewritten)
    if not converted:
        return path
    rewritten = SAFETY_CONTROLLER.sub("", rewritten)
    digest = hashlib.sha256(rewritten.encode()).hexdigest()[:16]
    copy = cache_dir() / "models" / f"{path.stem}-{digest}{path.suffix}"
    if not copy.is_file():
        with writing_cache(cache_dir()):
            write_atomically(copy, lambda file: file.write(rewritten.encode()))
    return copy


def resolve(reference: str, folder: Path, package_map, field: str) -> Path:
    """The file a mesh reference names: `package://name/...`, `file://...`, or a path (relative
    to the model's folder)."""
    if reference.startswith("package://"):
        mesh = package_path(reference, package_map, field, "a mesh ")
    elif reference.startswith("file://"):
        mesh = Path(reference[len("file://"):])
    else:
        mesh = folder / reference
    if not mesh.is_file():
        raise FieldError(field, f"a mesh file is missing: {mesh} (named {reference})")
    return mesh.resolve()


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
