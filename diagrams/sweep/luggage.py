"""The user's files a sweep's runs read, carried to workers that may not see the client's disk:
a robot's model (``robot``, ``controller.robot``) with the files it names (meshes, an OBJ's
materials and their images, included files) and its ``package.xml`` files, and a
photometric texture. Calibration files need no carrying: a scenario reads them into its
values as it loads, on the client.

``packed(scenario)`` (the client) gathers them, as bytes by their absolute paths there;
``unpacked(scenario, luggage)`` (a worker) points the scenario's fields at them: at the
client's own paths when the worker sees the same files there (a shared filesystem: nothing
is written), else at a copy under ``$XDG_CACHE_HOME/ibvs/luggage/<digest>/`` that keeps
their layout, so that relative and ``package://`` references read as on the client.
Luggage over ``LIMIT_MB`` stays behind: a worker that cannot see a file then refuses the
run, naming the field and the file (a row ``error``). Files that come with the installed
packages (Drake's, example-robot-data's, this project's models) never travel: a worker has
its own, of the same versions.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from ibvs.files import cache_dir, write_atomically, writing_cache
from ibvs.validation import FieldError

LIMIT_MB = 64.0
# What an OBJ mesh reads beside itself: its materials and their images.
OBJ_COMPANIONS = (".mtl", ".png", ".jpg", ".jpeg", ".tga", ".bmp")
INSTALLED = tuple(str(Path(prefix).resolve()) for prefix in {sys.prefix, sys.base_prefix})


@dataclass(frozen=True)
class Luggage:
    """``paths``: each field's value as written -> the absolute path it names on the client;
    ``files``: absolute path -> content; ``folders``: the package folders named (they must
    exist, even when empty of what the run reads)."""

    paths: dict
    files: dict
    folders: tuple
    digest: str

    @property
    def megabytes(self) -> float:
        return sum(len(data) for data in self.files.values()) / 2**20


def file_fields(scenario):
    """(owner, attribute, key) of each field of ``scenario`` (at any depth) that names a
    user's file or folder: a robot's ``model`` (but a ``package://`` one, found through its
    packages), ``package_xml`` entries and ``packages`` folders, a photometric ``texture``.
    ``key``: the list index or dict key, None for the attribute itself."""
    from cameras.photometric_camera import PhotometricConfig
    from diagrams.plants.robots import RobotConfig
    if isinstance(scenario, RobotConfig):
        if not scenario.builtin and not scenario.model.startswith("package://"):
            yield scenario, "model", None
        yield from ((scenario, "package_xml", index) for index in range(len(scenario.package_xml)))
        yield from ((scenario, "packages", name) for name in scenario.packages)
        return
    if isinstance(scenario, PhotometricConfig):
        from cameras.textures import BUILT_IN
        if scenario.texture != BUILT_IN:
            yield scenario, "texture", None
        return
    if dataclasses.is_dataclass(scenario):
        for field in dataclasses.fields(scenario):
            yield from file_fields(getattr(scenario, field.name))


def named_files(scenario) -> tuple:
    """What decides which files ``scenario``'s runs read, as written: its file fields, each
    by its name and key (a package's name) and value (`file_fields`), and its robots' models
    (a ``package://`` one too)."""
    return (tuple((attribute, key, value_of(owner, attribute, key))
                  for owner, attribute, key in file_fields(scenario))
            + tuple(robot.model for robot in robots(scenario)))


def robots(scenario):
    """Every RobotConfig of ``scenario``, at any depth."""
    from diagrams.plants.robots import RobotConfig
    if isinstance(scenario, RobotConfig):
        yield scenario
    elif dataclasses.is_dataclass(scenario):
        for field in dataclasses.fields(scenario):
            yield from robots(getattr(scenario, field.name))


def value_of(owner, attribute: str, key):
    value = getattr(owner, attribute)
    return value if key is None else value[key]


def set_value(owner, attribute: str, key, value: str) -> None:
    if key is None:
        setattr(owner, attribute, value)
    else:
        getattr(owner, attribute)[key] = value


def absolute(value: str) -> str:
    return os.path.normpath(os.path.join(os.getcwd(), os.path.expanduser(value)))


def installed(path: str) -> bool:
    return path.startswith(INSTALLED) or path.startswith(str(project_models()))


def project_models() -> Path:
    from diagrams.plants.robots import MODELS
    return MODELS.resolve()


def packed(scenario) -> Luggage | None:
    """The files ``scenario``'s runs read, or None when it reads none of the user's (or they
    weigh more than LIMIT_MB: the workers must then see them where the client does)."""
    from diagrams.plants.robots import RobotConfig
    paths, files, folders = {}, {}, []
    robots = []
    for owner, attribute, key in file_fields(scenario):
        value = value_of(owner, attribute, key)
        path = absolute(value)
        if installed(path):
            continue
        paths[value] = path
        if attribute == "packages":
            folders.append(path)
        elif Path(path).is_file():
            files[path] = Path(path).read_bytes()
        if isinstance(owner, RobotConfig) and owner not in robots:
            robots.append(owner)
    for robot in robots:
        for path in robot_files(robot):
            if not installed(str(path)):
                files[str(path)] = path.read_bytes()
    if not paths:
        return None
    digest = hashlib.sha256()
    for path in sorted(files):
        digest.update(path.encode() + b"\0" + hashlib.sha256(files[path]).digest())
    for name in sorted(paths) + sorted(folders):
        digest.update(name.encode() + b"\0")
    luggage = Luggage(paths, files, tuple(folders), digest.hexdigest()[:16])
    return luggage if luggage.megabytes <= LIMIT_MB else None


def robot_files(robot) -> list[Path]:
    """The files ``robot``'s model reads: itself, the files it names (meshes, textures,
    included files, followed into those), an OBJ's materials and images beside it; what
    cannot be found is left to the run to name."""
    from pydrake.multibody.parsing import PackageMap

    from diagrams.plants.meshes import file_references, resolve
    from diagrams.plants.robots import add_packages, model_file
    packages = PackageMap()
    try:
        add_packages(packages, robot)
        models = [model_file(robot.model, packages)] if not robot.builtin else []
    except FieldError:
        return []
    found, seen = [], set()
    while models:
        model = models.pop().resolve()
        if model in seen:
            continue
        seen.add(model)
        found.append(model)
        read = file_references(model.read_bytes())
        for reference in (read[0] if read else []):
            try:
                path = resolve(reference.value, model.parent / reference.folder, packages,
                               "robot.model", reference.kind)
            except FieldError:
                continue
            if path is None:
                continue
            if reference.kind == "include":
                models.append(path)
                continue
            found.append(path)
            if path.suffix.lower() == ".obj":
                found += [companion for companion in path.parent.iterdir()
                          if companion.suffix.lower() in OBJ_COMPANIONS and companion.is_file()]
    return found


def as_given(luggage: Luggage) -> Luggage:
    """``luggage`` itself: the task whose result it is, on a cluster."""
    return luggage


_ARRIVED: dict = {}  # digest -> the root the luggage's paths are under here ('' : as is)


def arrived(luggage: Luggage) -> str:
    """Where ``luggage``'s paths are on this worker: '' when every file is where the client
    has it, with the same content; else a copy's root in the cache (written once)."""
    if luggage.digest in _ARRIVED:
        return _ARRIVED[luggage.digest]
    same = all(Path(path).is_file() and Path(path).read_bytes() == data
               for path, data in luggage.files.items()) \
        and all(Path(folder).is_dir() for folder in luggage.folders)
    root = "" if same else str(cache_dir("luggage") / luggage.digest)
    if root:
        with writing_cache(cache_dir("luggage")):
            for path, data in luggage.files.items():
                copy = Path(root + path)
                if not (copy.is_file() and copy.read_bytes() == data):
                    copy.parent.mkdir(parents=True, exist_ok=True)
                    write_atomically(copy, lambda file, data=data: file.write(data))
            for folder in luggage.folders:
                Path(root + folder).mkdir(parents=True, exist_ok=True)
    _ARRIVED[luggage.digest] = root
    return root


def unpacked(scenario, luggage: Luggage | None):
    """``scenario`` (changed in place, and returned) with each file field naming where its
    file is on this worker (`arrived`)."""
    if luggage is None:
        return scenario
    root = arrived(luggage)
    for owner, attribute, key in list(file_fields(scenario)):
        path = luggage.paths.get(value_of(owner, attribute, key))
        if path is not None:
            set_value(owner, attribute, key, root + path)
    return scenario
