"""A vector made of named parts, defined once: where each part lies in a system's stacked
output, a state vector or a logged row, so that no code slices it by a computed index."""

from __future__ import annotations

import numpy as np


class Layout:
    """Named parts of a flat vector, in order, with their sizes (``Layout(twist=6, error=8)``).

    ``layout["error"]`` is the part's slice; ``layout.split(v)`` gives every part of ``v``
    (views; along the last axis, so a table of rows splits into columns); ``layout.stack(...)``
    builds a vector from its parts, by name."""

    def __init__(self, **sizes: int):
        self.sizes = {name: int(size) for name, size in sizes.items()}
        self.slices, start = {}, 0
        for name, size in self.sizes.items():
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]

    def __contains__(self, name: str) -> bool:
        return name in self.slices

    def __iter__(self):
        return iter(self.sizes)

    def offset(self, name: str) -> int:
        """Where the part ``name`` starts (for compiled code, which takes plain integers)."""
        return self.slices[name].start

    def split(self, vector: np.ndarray) -> dict[str, np.ndarray]:
        """Each part of ``vector`` (..., size), by name."""
        return {name: vector[..., part] for name, part in self.slices.items()}

    def stack(self, **parts) -> np.ndarray:
        """The vector of the given parts (each of its size; a part left out is zeros)."""
        unknown = set(parts) - set(self.sizes)
        if unknown:
            raise KeyError(f"not parts of this layout: {', '.join(sorted(unknown))}")
        vector = np.zeros(self.size)
        for name, value in parts.items():
            vector[self.slices[name]] = value
        return vector
