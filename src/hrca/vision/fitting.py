"""The fits of hole localisation (`hrca.vision.localize`): a robust plane through the points
seen around a mask, rays cast onto that plane, and a circle in it.

`fit_plane` cuts the points into angular sectors around the mask; the median point of each
sector is a robust sample, every triple of sector medians is a plane hypothesis, the one with
the most points within the threshold wins and is refined by least squares on its inliers
(deterministic: no random sampling). `fit_circle_taubin` is the algebraic circle fit with
Taubin's gradient normalisation; `fit_circle_in_plane` applies it in a plane, then once more
without the points off by more than three robust standard deviations.

Frame: the camera's optical frame (x right, y down, z forward), its origin the centre of
projection. Units: m.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.errors import InvalidInputError

#: Sectors of the ring around a mask for the plane hypotheses.
_SECTORS = 12


@dataclass(frozen=True)
class Plane:
    """A plane fitted to points seen by the camera.

    Parameters
    ----------
    normal : (3,) array
        Unit normal, towards the camera (the camera frame's origin on its positive side).
    offset : float
        normal · p = offset for points p on the plane [m] (< 0).
    inliers : int
        Points within the threshold of the plane.
    fraction : float
        Their fraction of all points.
    rms : float
        Rms distance of the inliers from the plane [m].
    """

    normal: NDArray
    offset: float
    inliers: int
    fraction: float
    rms: float


def fit_plane(points: NDArray, angles: NDArray, threshold: float) -> Plane | None:
    """Robust plane through points seen around a mask (see the module docstring).

    Parameters
    ----------
    points : (N, 3) array
        Points in the camera frame [m].
    angles : (N,) array
        Their image angles around the mask's centre [rad], which pick their sectors.
    threshold : float
        Inlier distance [m].

    Returns
    -------
    Plane or None
        None with fewer than three sectors of three points, no plane through the sector
        medians, or fewer than three inliers.
    """
    sector = np.floor((angles + np.pi) / (2 * np.pi) * _SECTORS).astype(int) % _SECTORS
    counts = np.bincount(sector, minlength=_SECTORS)
    samples = [np.median(points[sector == k], axis=0) for k in np.flatnonzero(counts >= 3)]
    if len(samples) < 3:
        return None
    triples = np.array(list(itertools.combinations(samples, 3)))  # (T, 3, 3)
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-12
    if not np.any(good):
        return None
    normals = normals[good] / norms[good, None]
    offsets = np.einsum("ij,ij->i", normals, triples[good, 0])
    support = np.count_nonzero(np.abs(points @ normals.T - offsets) < threshold, axis=0)
    normal, offset = normals[np.argmax(support)], offsets[np.argmax(support)]
    for _ in range(2):  # least squares on the inliers, then once more on its own inliers
        inliers = points[np.abs(points @ normal - offset) < threshold]
        if len(inliers) < 3:
            return None
        centroid = inliers.mean(axis=0)
        normal = np.linalg.svd(inliers - centroid, full_matrices=False)[2][-1]
        offset = float(normal @ centroid)
    if offset > 0.0:  # the camera (origin) on the positive side: out of the bar
        normal, offset = -normal, -offset
    residuals = points @ normal - offset
    inside = np.abs(residuals) < threshold
    return Plane(
        normal=normal,
        offset=offset,
        inliers=int(inside.sum()),
        fraction=float(inside.mean()),
        rms=float(np.sqrt(np.mean(residuals[inside] ** 2))),
    )


def rays_onto_plane(rays: NDArray, plane: Plane) -> NDArray | None:
    """Where view rays from the camera's origin meet a plane.

    Parameters
    ----------
    rays : (N, 3) array
        Ray directions in the camera frame (any length, e.g. `CameraIntrinsics.rays`).
    plane : Plane
        Seen from the camera (its normal towards it).

    Returns
    -------
    (N, 3) array or None
        The points [m]; None if a ray does not meet the plane's front (seen edge-on).
    """
    towards = rays @ plane.normal
    if np.any(towards >= 0.0):
        return None
    return rays * (plane.offset / towards)[:, None]


def fit_circle_taubin(points: NDArray) -> tuple[NDArray, float]:
    """Algebraic circle fit with Taubin's normalisation.

    Minimises Σ (A (x² + y²) + B x + C y + D)² subject to the mean squared gradient of the
    algebraic distance being 1, which for centred data reduces to the smallest right
    singular vector of [(z - z̄) / (2 √z̄), x, y] with z = x² + y².

    Parameters
    ----------
    points : (N, 2) array
        Points near a circle, N ≥ 3 (any unit).

    Returns
    -------
    centre : (2,) array
    radius : float

    Raises
    ------
    InvalidInputError
        With fewer than 3 points, or points on a line (no finite circle).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < 3:
        raise InvalidInputError(f"a circle fit needs (N ≥ 3, 2) points, got {points.shape}")
    mean = points.mean(axis=0)
    xy = points - mean
    scale = np.sqrt(np.mean(np.sum(xy * xy, axis=1)))
    if scale == 0.0:
        raise InvalidInputError("a circle fit needs distinct points")
    xy = xy / scale
    z = np.sum(xy * xy, axis=1)
    z_mean = z.mean()
    design = np.column_stack(((z - z_mean) / (2.0 * np.sqrt(z_mean)), xy))
    a_scaled, b, c = np.linalg.svd(design, full_matrices=False)[2][-1]
    a = a_scaled / (2.0 * np.sqrt(z_mean))
    if abs(a) < 1e-9:
        raise InvalidInputError("the points lie on a line: no circle")
    d = -a * z_mean
    centre = np.array([-b, -c]) / (2.0 * a)
    radius = np.sqrt(max(b * b + c * c - 4.0 * a * d, 0.0)) / (2.0 * abs(a))
    return mean + scale * centre, float(scale * radius)


def fit_circle_in_plane(points: NDArray, normal: NDArray) -> tuple[NDArray, float, NDArray]:
    """Circle through points of a plane: `fit_circle_taubin` in the plane, then once more
    without the points off by more than three robust standard deviations (1.4826 × the
    median residual), e.g. where the rim is hidden.

    Parameters
    ----------
    points : (N, 3) array
        Points in the plane [m].
    normal : (3,) array
        The plane's unit normal.

    Returns
    -------
    centre : (3,) array
        The circle's centre [m], in the points' frame.
    radius : float
        [m].
    residuals : (M,) array
        Distances [m] of the points of the last fit from the circle, in the plane.

    Raises
    ------
    InvalidInputError
        If the points give no circle (see `fit_circle_taubin`).
    """
    helper = [0.0, 1.0, 0.0] if abs(normal[1]) < 0.9 else [1.0, 0.0, 0.0]
    e1 = np.cross(normal, helper)  # any basis (e1, e2) of the plane
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    origin = points.mean(axis=0)
    flat = (points - origin) @ np.column_stack((e1, e2))
    centre, radius = fit_circle_taubin(flat)
    residuals = np.abs(np.linalg.norm(flat - centre, axis=1) - radius)
    keep = residuals <= 3.0 * 1.4826 * np.median(residuals) + 1e-9
    if 3 <= np.count_nonzero(keep) < len(flat):
        centre, radius = fit_circle_taubin(flat[keep])
        residuals = np.abs(np.linalg.norm(flat[keep] - centre, axis=1) - radius)
    return origin + centre[0] * e1 + centre[1] * e2, radius, residuals
