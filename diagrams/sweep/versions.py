"""What makes a worker's numbers differ from the client's: the versions of the project and of
the libraries its runs compute with. The client checks the workers present when a sweep
starts (``diagrams.sweep.execute.check_versions``); each task checks the worker it runs on
(`refusal`), so that one that joins later (a SLURM job that starts late) is checked too."""

import functools
import importlib.metadata

VERSIONED = ("ibvs-drake", "drake", "numpy", "numba", "opencv-python-headless", "scipy")


def package_versions() -> dict[str, str]:
    """The installed version of each VERSIONED package ("none" when it is not installed)."""
    versions = {}
    for name in VERSIONED:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "none"
    return versions


def version_differences(theirs: dict, ours: dict) -> list[str]:
    """Each package whose version in ``theirs`` is not the one in ``ours``, in words."""
    return [f"{name} {theirs.get(name)} (here {version})" for name, version in ours.items()
            if theirs.get(name) != version]


@functools.cache
def own_versions() -> tuple:
    return tuple(sorted(package_versions().items()))


def refusal(expected: dict | None) -> str | None:
    """Why this worker refuses a task of a client with the versions ``expected`` (None: the
    client runs any), or None."""
    if expected is None:
        return None
    differing = version_differences(dict(own_versions()), expected)
    if not differing:
        return None
    return (f"this worker runs {', '.join(differing)}: its runs' numbers may differ "
            "(--other-versions runs them anyway)")
