"""Textures for photometric servoing: the built-in ``value-noise`` (seeded multi-octave value
noise, generated here, bit-reproducible anywhere) or a user's image file, as grey levels.

The value noise uses only IEEE double + - * / and integers: an LCG (state 20240607,
``state = (1103515245 state + 12345) mod 2^31``, each draw ``state / 2^31``) fills, for each
octave (n, a) in (4, 1.0), (16, 1.0), (64, 1.0), (128, 0.7), an (n + 1) x (n + 1) grid row by
row; each pixel adds ``a`` times the grid's smoothstep-weighted bilinear value of its cell of
256/n pixels; the sum is mapped to grey levels 10 ... 245 (rounded half up). Its spectrum has
energy from the image's scale to two pixels, which is what the photometric task's gradients
need, and no repeat that could alias.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from ibvs.validation import FieldError

BUILT_IN = "value-noise"
SIZE = 256
SEED = 20240607
OCTAVES = ((4, 1.0), (16, 1.0), (64, 1.0), (128, 0.7))
MIN_TEXTURE_PX = 16  # per side
MIN_CONTRAST = 1.0  # grey levels of standard deviation: below it a texture is flat


@lru_cache(maxsize=1)
def value_noise() -> np.ndarray:
    """The built-in texture: 256 x 256 grey levels (uint8), read-only."""
    state = SEED

    def draws(count: int) -> np.ndarray:
        nonlocal state
        values = np.empty(count)
        for k in range(count):
            state = (1103515245 * state + 12345) % 2147483648
            values[k] = state / 2147483648.0
        return values

    f = np.zeros((SIZE, SIZE))
    index = np.arange(SIZE)
    for n, amplitude in OCTAVES:
        grid = draws((n + 1) ** 2).reshape(n + 1, n + 1)
        cell = SIZE / n
        position = index / cell
        whole = position.astype(int)
        t = position - whole
        t = t * t * (3 - 2 * t)
        ti, tj = t[:, None], t[None, :]
        i0, j0 = whole[:, None], whole[None, :]
        value = ((grid[i0, j0] * (1 - tj) + grid[i0, j0 + 1] * tj) * (1 - ti)
                 + (grid[i0 + 1, j0] * (1 - tj) + grid[i0 + 1, j0 + 1] * tj) * ti)
        f += amplitude * value
    grey = np.floor(10 + 235 * (f - f.min()) / (f.max() - f.min()) + 0.5).astype(np.uint8)
    grey.setflags(write=False)
    return grey


def load_texture(texture: str, base: Path | None = None) -> np.ndarray:
    """The texture named by ``texture`` as grey levels (float, 0 ... 255): the built-in
    ``value-noise`` or an image file (a relative path from ``base``); a FieldError names
    ``texture`` when the file cannot be read, is smaller than 16 x 16 or is flat."""
    if texture == BUILT_IN:
        grey = value_noise()
    else:
        path = Path(texture).expanduser()
        if not path.is_absolute() and base is not None:
            path = base / path
        grey = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
        if grey is None:
            why = "unreadable" if path.is_file() else "not a file"
            raise FieldError("texture", f"must be {BUILT_IN} or an image file OpenCV reads "
                             f"(got {texture!r}, {why})")
    if min(grey.shape) < MIN_TEXTURE_PX:
        raise FieldError("texture", f"must be at least {MIN_TEXTURE_PX} x {MIN_TEXTURE_PX} "
                         f"pixels (got {grey.shape[1]} x {grey.shape[0]})")
    if grey.std() < MIN_CONTRAST:
        raise FieldError("texture", f"has no texture to servo on: its grey levels vary by "
                         f"{grey.std():.3g} (standard deviation; at least {MIN_CONTRAST:g} "
                         "needed)")
    return grey.astype(float)
