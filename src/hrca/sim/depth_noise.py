"""Depth errors of a stereo depth camera (an Intel RealSense D435 at close range), applied to
the noise-free depth the twin's renderer gives.

`DepthNoise` models the axial noise (σ ∝ z²), the quantisation to the depth unit, and the
pixels a stereo camera reports as invalid: at steep view angles, behind depth edges, at
random (dropouts) and outside the working range. `D435_NOISE` is the default.

Depth is the z coordinate of the seen point in the optical frame (x right, y down, z forward),
in m, 0 where invalid; pixel conventions as `hrca.devices.CameraIntrinsics`.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError

#: Depth unit of a D435 (and of the 16-bit depth PNGs hrca writes) [m].
DEPTH_UNIT = 0.001


@dataclass(frozen=True)
class DepthNoise:
    """A stereo depth camera's errors, modelled after an Intel RealSense D435 at close range.

    The axial noise is an approximation from Intel's depth-error model (Grunnet-Jepsen et
    al., "Best-known methods for tuning Intel RealSense D400 depth cameras for best
    performance", Intel white paper): the RMS depth error of a stereo pair is
    ``z² · s / (f · b)`` with subpixel disparity error s ≈ 0.08 px, baseline b = 50 mm and
    depth focal length f = (width / 2) / tan(87° / 2) ≈ 450 px at 848 × 480 and ≈ 670 px at
    1280 × 720, i.e. σ(z) ≈ 0.0036 m⁻¹ · z² and ≈ 0.0024 m⁻¹ · z²: 0.6–0.9 mm at 0.5 m. The
    default c = 0.003 m⁻¹ lies between. Pixels are independent here (a real D435's error is
    spatially correlated and depends on texture and the projector).

    Parameters
    ----------
    axial_coefficient : float
        c in σ(z) = c · z² [1/m] (σ and z in m); 0.003 gives σ = 0.75 mm at 0.5 m.
    quantization : float
        Depth unit [m]: reported depths are whole multiples of it (0: none). A D435 reports
        16-bit depth in 1 mm units by default.
    max_incidence_deg : float
        Pixels that see their surface at a steeper angle [deg] (between the view ray and the
        surface normal, estimated from the gradient of the true depth) are invalid (90: none).
    edge_jump : float
        A pixel whose true depth is more than this [m] behind a 4-neighbour's is invalid:
        the band beside a foreground edge where a stereo camera finds no match or gives
        flying pixels between the two surfaces. The foreground side keeps its depth (inf:
        none).
    dropout : float
        Fraction of pixels dropped at random (speckle where the stereo match fails).
    min_depth, max_depth : float
        Working range [m]; depth outside it is invalid (a D435's minimum is ≈ 0.1–0.3 m,
        depending on the resolution; max_depth may be inf).

    Raises
    ------
    InvalidInputError
        If a parameter is NaN or out of its range.
    """

    axial_coefficient: float = 0.003
    quantization: float = DEPTH_UNIT
    max_incidence_deg: float = 75.0
    edge_jump: float = 0.008
    dropout: float = 0.002
    min_depth: float = 0.1
    max_depth: float = 10.0

    def __post_init__(self) -> None:
        ranges = {
            "axial_coefficient": (0.0 <= self.axial_coefficient < np.inf, "a finite c ≥ 0"),
            "quantization": (0.0 <= self.quantization < np.inf, "a finite unit ≥ 0"),
            "max_incidence_deg": (0.0 < self.max_incidence_deg <= 90.0, "in (0, 90]"),
            "edge_jump": (self.edge_jump > 0.0, "> 0 (inf: off)"),
            "dropout": (0.0 <= self.dropout < 1.0, "in [0, 1)"),
            "min_depth": (0.0 <= self.min_depth < np.inf, "a finite depth ≥ 0"),
            "max_depth": (self.max_depth > self.min_depth, "> min_depth"),
        }
        for name, (ok, expected) in ranges.items():
            if not ok:  # NaN fails every comparison
                raise InvalidInputError(
                    f"DepthNoise.{name} must be {expected}, got {getattr(self, name)!r}"
                )

    @classmethod
    def none(cls) -> DepthNoise:
        """Perfect depth: no noise, no quantisation, nothing invalid but what is not seen."""
        return cls(
            axial_coefficient=0.0,
            quantization=0.0,
            max_incidence_deg=90.0,
            edge_jump=np.inf,
            dropout=0.0,
            min_depth=0.0,
            max_depth=np.inf,
        )

    def to_dict(self) -> dict[str, float | None]:
        """The parameters as a JSON-ready dict.

        Returns
        -------
        dict
            {field name: value} in SI units, inf written as None.
        """
        return {
            name: (None if np.isinf(value) else float(value))
            for name, value in asdict(self).items()
        }

    def sigma(self, depth: NDArray | float) -> NDArray:
        """Standard deviation of the axial noise (before quantisation).

        Parameters
        ----------
        depth : float or array
            Depth [m].

        Returns
        -------
        array
            σ [m], of the shape of `depth`.
        """
        return self.axial_coefficient * np.square(depth)

    def invalid(self, depth_true: NDArray, intrinsics: CameraIntrinsics) -> NDArray:
        """Where the camera reports no depth, from the view angle, depth edges and the working
        range (not the random dropouts).

        Parameters
        ----------
        depth_true : (H, W) array
            Noise-free depth [m], 0 where nothing is seen.
        intrinsics : CameraIntrinsics
            Of the depth image.

        Returns
        -------
        (H, W) bool array
            True where the depth is invalid.
        """
        z = np.asarray(depth_true, dtype=np.float32)
        invalid = (z <= self.min_depth) | (z > self.max_depth)
        if self.max_incidence_deg < 90.0:
            invalid |= _steep(z, intrinsics, self.max_incidence_deg)
        if np.isfinite(self.edge_jump):
            invalid |= _behind_edge(z, self.edge_jump)
        return invalid

    def apply(
        self, depth_true: NDArray, intrinsics: CameraIntrinsics, rng: np.random.Generator
    ) -> NDArray:
        """The depth the camera measures.

        Parameters
        ----------
        depth_true : (H, W) array
            Noise-free depth [m], 0 where nothing is seen.
        intrinsics : CameraIntrinsics
            Of the depth image.
        rng : numpy.random.Generator
            Source of the dropouts and the axial noise.

        Returns
        -------
        (H, W) float32 array
            Measured depth [m], 0 where invalid.
        """
        z = np.asarray(depth_true, dtype=np.float32)
        invalid = self.invalid(z, intrinsics)
        if self.dropout > 0.0:
            # Binomially many pixels at random places (a rare repeat drops one pixel less).
            count = rng.binomial(z.size, self.dropout)
            invalid.reshape(-1)[rng.integers(0, z.size, count)] = True
        if self.axial_coefficient > 0.0:
            measured = rng.standard_normal(z.shape, dtype=np.float32)
            measured *= np.square(z)
            measured *= np.float32(self.axial_coefficient)
            measured += z
        else:
            measured = z.copy()
        if self.quantization > 0.0:
            measured *= np.float32(1.0 / self.quantization)
            np.rint(measured, out=measured)
            measured *= np.float32(self.quantization)
        invalid |= measured <= 0.0
        measured[invalid] = 0.0
        return measured


#: The default depth errors: a D435 at close range (see `DepthNoise`).
D435_NOISE = DepthNoise()


def _steep(z: NDArray, intrinsics: CameraIntrinsics, max_incidence_deg: float) -> NDArray:
    """Pixels seeing their surface at more than `max_incidence_deg` from its normal.

    With the view ray q = (a, b, 1) = ((u - cx)/fx, (v - cy)/fy, 1) and p = z q, the normal of
    the surface p(u, v) is ∂p/∂u × ∂p/∂v ∝ n = (-fx z_u, -fy z_v, a fx z_u + b fy z_v + z),
    and n·q = z, so cos θ = z / (|n| |q|). z_u, z_v are one-sided differences towards the
    neighbour of closer depth, so that a pixel at the edge of a surface sees its own slope.
    """
    a, b, ray2 = _ray_grid(intrinsics, z.shape)
    gu, gv = _slopes(z)
    gu *= np.float32(intrinsics.fx)
    gv *= np.float32(intrinsics.fy)
    nz = a * gu
    nz += b * gv
    nz += z
    np.square(gu, out=gu)
    np.square(gv, out=gv)
    np.square(nz, out=nz)
    nz += gu
    nz += gv  # |n|²
    nz *= ray2
    nz *= np.float32(np.cos(np.radians(max_incidence_deg)) ** 2)
    return np.square(z) < nz


def _slopes(z: NDArray) -> tuple[NDArray, NDArray]:
    """Derivatives (z_u, z_v) of z (H, W) per pixel along columns and rows: of the two
    one-sided differences, the smaller (one-sided at the borders)."""
    du = z[:, 1:] - z[:, :-1]
    z_u = np.empty_like(z)
    z_u[:, 0], z_u[:, -1] = du[:, 0], du[:, -1]
    z_u[:, 1:-1] = du[:, 1:]
    size = np.abs(du)
    np.copyto(z_u[:, 1:-1], du[:, :-1], where=size[:, :-1] < size[:, 1:])
    dv = z[1:] - z[:-1]
    z_v = np.empty_like(z)
    z_v[0], z_v[-1] = dv[0], dv[-1]
    z_v[1:-1] = dv[1:]
    size = np.abs(dv)
    np.copyto(z_v[1:-1], dv[:-1], where=size[:-1] < size[1:])
    return z_u, z_v


@functools.lru_cache(maxsize=4)
def _ray_grid(intrinsics: CameraIntrinsics, shape: tuple[int, int]) -> tuple[NDArray, ...]:
    """a, b and |q|² = a² + b² + 1 (H, W) float32 of the view rays q = (a, b, 1) of every
    pixel (`CameraIntrinsics.rays`)."""
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    rays = intrinsics.rays(cols, rows).astype(np.float32)
    a, b = rays[..., 0], rays[..., 1]
    ray2 = a * a + b * b + np.float32(1.0)
    for array in (a, b, ray2):
        array.setflags(write=False)
    return a, b, ray2


def _behind_edge(z: NDArray, jump: float) -> NDArray:
    """Pixels more than `jump` [m] behind a 4-neighbour (pixels that see nothing, z = 0, count
    as infinitely far: the seen pixels beside them keep their depth)."""
    far = np.where(z > 0.0, z, np.float32(np.inf))
    behind = np.zeros(z.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        step = far[:, 1:] - far[:, :-1]  # right minus left
        behind[:, 1:] |= step > jump
        behind[:, :-1] |= step < -jump
        step = far[1:, :] - far[:-1, :]  # lower minus upper
        behind[1:, :] |= step > jump
        behind[:-1, :] |= step < -jump
    return behind
