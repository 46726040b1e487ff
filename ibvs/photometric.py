"""Photometric visual servoing: the image's intensities themselves as the features (Collewet,
Marchand & Chaumette, "Visual servoing set free from image processing", ICRA 2008; ViSP's
``vpFeatureLuminance``), pure numpy.

s = the grey levels I(u, v) of the pixels at least ``border`` from the image's edge, row by
row; e = s - s* in grey levels. Each pixel's row of L is the luminance's under the temporal
constancy of a Lambertian scene, ``L_I = -grad(I)^T L_x`` with L_x the point's interaction
matrix at a constant depth Z_c (as ViSP's examples, which give every pixel Z = 1):

``[Ix/Z, Iy/Z, -(x Ix + y Iy)/Z, -x y Ix - (1 + y^2) Iy, (1 + x^2) Ix + x y Iy, x Iy - y Ix]``

with (x, y) the pixel's normalized coordinates and Ix, Iy the gradient in normalized units:
``fx`` times ViSP's 7-tap derivative ``(2047 d1 + 913 d2 + 112 d3) / 8418`` (d_k = I(u + k) -
I(u - k)), fy likewise along the columns. So ``current`` is L of the current image,
``desired`` of the desired one, ``mean`` their mean; ``constant_depth`` is ``current`` (every
estimate uses Z_c).

The step is solved through the 6 x 6 normal equations H = L^T L, g = L^T e (L has one row per
pixel): ``pinv(L) e`` (the singular values of L are the roots of H's eigenvalues), or, with
``mu > 0``, ViSP's Levenberg-Marquardt-like law ``(H + mu diag(H))^-1 g``.
"""

from __future__ import annotations

import math

import numpy as np

from ibvs.ibvs_law import NO_JACOBIAN, IbvsLaw, IbvsSettings, IbvsStep, servo_command
from ibvs.validation import FieldError, require_non_negative

DERIVATIVE = ((1, 2047.0), (2, 913.0), (3, 112.0))  # ViSP's vpImageFilter::derivativeFilterX
DERIVATIVE_NORM = 8418.0
MIN_BORDER = 3  # the derivative's reach
MIN_INTERIOR = 8  # pixels per side of the region servoed on


def interior(image: np.ndarray, border: int) -> np.ndarray:
    """The region servoed on: ``image`` without ``border`` pixels at each edge."""
    return image[border:image.shape[0] - border, border:image.shape[1] - border]


def gradients(image: np.ndarray, border: int) -> tuple[np.ndarray, np.ndarray]:
    """(dI/du, dI/dv) in grey levels per pixel over the interior, by ViSP's derivative."""
    h, w = image.shape
    b = border
    du = sum(c * (image[b:h - b, b + k:w - b + k] - image[b:h - b, b - k:w - b - k])
             for k, c in DERIVATIVE)
    dv = sum(c * (image[b + k:h - b + k, b:w - b] - image[b - k:h - b - k, b:w - b])
             for k, c in DERIVATIVE)
    return du / DERIVATIVE_NORM, dv / DERIVATIVE_NORM


def luminance_interaction(image: np.ndarray, x: np.ndarray, y: np.ndarray, fx: float,
                          fy: float, depth: float, border: int) -> np.ndarray:
    """L_I (P, 6) of the interior pixels of ``image``, whose normalized coordinates are
    ``x``, ``y`` (P,), at the constant ``depth``."""
    du, dv = gradients(image, border)
    Ix, Iy = fx * du.reshape(-1), fy * dv.reshape(-1)
    inverse_depth = 1.0 / depth
    L = np.empty((len(Ix), 6))
    L[:, 0] = Ix * inverse_depth
    L[:, 1] = Iy * inverse_depth
    L[:, 2] = -(x * Ix + y * Iy) * inverse_depth
    L[:, 3] = -x * y * Ix - (1 + y * y) * Iy
    L[:, 4] = (1 + x * x) * Ix + x * y * Iy
    L[:, 5] = x * Iy - y * Ix
    return L


def normal_solve(H: np.ndarray, g: np.ndarray, rank_threshold: float, damping: float = 0.0,
                 mu: float = 0.0) -> tuple[np.ndarray, np.ndarray, int]:
    """``pinv(A) b`` from A's normal equations H = A^T A, g = A^T b, and A's singular values
    (descending) and rank (those above ``rank_threshold`` times the largest), as
    `ibvs.ibvs_law.pseudo_inverse_solve` gives them from A; ``damping`` as there; ``mu > 0``:
    ``(H + mu diag(H))^-1 g`` instead (Levenberg-Marquardt)."""
    eigenvalues, V = np.linalg.eigh(H)
    sigma = np.sqrt(np.clip(eigenvalues[::-1], 0.0, None))
    rank = int(np.count_nonzero(sigma > rank_threshold * sigma[0]))
    if mu > 0:
        return np.linalg.solve(H + mu * np.diag(np.diag(H)), g), sigma, rank
    coefficients = V.T @ g
    if damping > 0:
        coefficients /= eigenvalues + damping * damping
    else:
        kept = np.sqrt(np.clip(eigenvalues, 0.0, None)) > rank_threshold * sigma[0]
        coefficients = np.where(kept, coefficients / np.where(kept, eigenvalues, 1.0), 0.0)
    return V @ coefficients, sigma, rank


class PhotometricLaw(IbvsLaw):
    """IBVS on the image's intensities (``features: photometric``). ``image_desired`` (H, W)
    is the image the camera should see, in grey levels; ``camera`` = (fx, fy, cx, cy) are the
    intrinsics believed for that image (after any downsampling); ``border`` pixels at each
    edge are left out; ``mu > 0`` uses the Levenberg-Marquardt-like law. ``s_desired`` and
    ``Z_desired`` are the target's corners at the desired pose (the records and the truth);
    Z_c is ``constant_depth``, else their mean depth.

    `step` reads the image row by row (``features``, H W values) and one visible flag (1: an
    image was taken); the depths are not read."""

    servos_on_image = False
    publishes_error = False  # a value per pixel: its norm is what a run records

    def __init__(self, settings: IbvsSettings, s_desired, Z_desired, image_desired,
                 camera: tuple[float, float, float, float], border: int, mu: float = 0.0):
        super().__init__(settings, s_desired, Z_desired)
        require_non_negative("mu", mu)
        self.image_desired = np.asarray(image_desired, dtype=float)
        self.shape = self.image_desired.shape
        self.border, self.mu = int(border), float(mu)
        if self.border < MIN_BORDER:
            raise FieldError("border", f"must be at least {MIN_BORDER} pixels (the gradient's "
                             f"reach; got {border})")
        if min(self.shape) - 2 * self.border < MIN_INTERIOR:
            raise FieldError("downsample", f"leaves an image too small to servo on: "
                             f"{self.shape[1]} x {self.shape[0]} pixels, less than "
                             f"{MIN_INTERIOR} inside a border of {self.border}")
        fx, fy, cx, cy = camera
        self.fx, self.fy = float(fx), float(fy)
        rows, columns = np.mgrid[self.border:self.shape[0] - self.border,
                                 self.border:self.shape[1] - self.border]
        self.x = ((columns - cx) / fx).reshape(-1).astype(float)
        self.y = ((rows - cy) / fy).reshape(-1).astype(float)
        self.intensities_desired = interior(self.image_desired, self.border).reshape(-1).copy()
        self.L_desired_image = self.interaction(self.image_desired)
        self.H_desired = self.L_desired_image.T @ self.L_desired_image
        sigma = np.sqrt(np.clip(np.linalg.eigvalsh(self.H_desired), 0.0, None))
        if not sigma[0] > 1e-9 * sigma[-1]:
            raise FieldError("texture", "gives the desired image an interaction matrix of rank "
                             "below 6 (too little texture in view to fix the camera; got "
                             f"singular values {np.array2string(sigma[::-1], precision=3)})")

    @property
    def error_size(self) -> int:
        return len(self.intensities_desired)

    @property
    def input_sizes(self) -> tuple[int, int, int]:
        return self.shape[0] * self.shape[1], 1, 1

    def interaction(self, image: np.ndarray) -> np.ndarray:
        """L_I (P, 6) of ``image`` at the constant depth."""
        return luminance_interaction(image, self.x, self.y, self.fx, self.fy, self.depth_c,
                                     self.border)

    def step(self, s: np.ndarray, Z: np.ndarray, visible: np.ndarray | None = None,
             camera_jacobian: np.ndarray | None = None,
             error_offset: np.ndarray | None = None, pose=None) -> IbvsStep:
        """The camera twist for the image ``s`` (H W grey levels, row by row); `IbvsLaw.step`'s
        contract. No image (``visible`` 0): `not_enough_features`."""
        no_pixels = np.empty(0)
        if visible is not None and not np.all(visible):
            return self.stopped(no_pixels, "not_enough_features")
        image = np.asarray(s, dtype=float).reshape(self.shape)
        error = interior(image, self.border).reshape(-1) - self.intensities_desired
        if not math.isfinite(error @ error):
            return self.stopped(no_pixels, "invalid_depth")
        kind = self.settings.interaction
        if kind == "desired":
            L, H = self.L_desired_image, self.H_desired
        else:
            L = self.interaction(image)
            if kind == "mean":
                L = 0.5 * (L + self.L_desired_image)
            H = L.T @ L
        e = error if error_offset is None else error - error_offset
        g = L.T @ e
        gradient = np.append(g, math.sqrt(float(e @ e)))
        if camera_jacobian is not None:
            H = camera_jacobian.T @ H @ camera_jacobian
            g = camera_jacobian.T @ g
        settings = self.settings
        direction, sigma, rank = normal_solve(
            H, g, settings.rank_threshold,
            settings.damping if settings.pseudo_inverse == "damped" else 0.0, self.mu)
        return self.servo(*servo_command(
            direction, sigma, rank, NO_JACOBIAN if camera_jacobian is None else camera_jacobian,
            self.servo_parameters), gradient, error, no_pixels, camera_jacobian)
