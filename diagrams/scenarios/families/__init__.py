"""The feature families an IBVS scenario servos on (``features:``), one module each, and their
registry. A family owns what differs between them: its checks of the other settings, its law,
its stopping rule, its target, its measurement (extractor, or an image source of its own), and
what it supports (the batch engine, feed-forward, LCM). A scenario asks its family
(`family_of`) and never compares the names. A new family: its math in ``ibvs/``, its
measurement in ``cameras/``, a module here and a line in ``FAMILIES`` (or `register`)."""

from diagrams.scenarios.families.base import Family
from diagrams.scenarios.families.lines import LINES
from diagrams.scenarios.families.moments import MOMENTS
from diagrams.scenarios.families.photometric import PHOTOMETRIC
from diagrams.scenarios.families.points import POINTS
from ibvs.validation import require_choice

FAMILIES: dict[str, Family] = {family.name: family
                               for family in (POINTS, LINES, MOMENTS, PHOTOMETRIC)}


def family_of(name: str) -> Family:
    """The family ``features: name`` names; a FieldError naming ``features`` otherwise."""
    require_choice("features", name, tuple(FAMILIES))
    return FAMILIES[name]


def register(family: Family) -> None:
    """Adds ``family`` to the registry (a family of a module of one's own)."""
    FAMILIES[family.name] = family
