"""Hypothesis strategies for rotations, with the hard cases drawn on purpose: angles near 0 and
near π (half-angles near π/2), either sign of the quaternion, and a sign-aware comparison."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)

#: Unit axes (3,).
axes = (
    arrays(np.float64, 3, elements=finite)
    .filter(lambda v: np.linalg.norm(v) > 1e-3)
    .map(lambda v: v / np.linalg.norm(v))
)

#: Rotation angles [rad] in [0, π], a third of them within 1e-7 of 0 and a third of π.
angles = st.one_of(
    st.floats(0.0, 1e-7),
    st.floats(0.0, np.pi),
    st.floats(np.pi - 1e-7, np.pi),
)


@st.composite
def unit_quaternions(draw) -> np.ndarray:
    """Unit quaternions (4,) (w, x, y, z) of any rotation, either sign."""
    axis, angle = draw(axes), draw(angles)
    q = np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) * axis))
    q /= np.linalg.norm(q)
    return -q if draw(st.booleans()) else q


#: Vectors (3,) with components in [−10, 10].
vectors = arrays(np.float64, 3, elements=st.floats(-10.0, 10.0))


def half_rotation_vectors(max_norm: float):
    """Half rotation vectors v (3,) (the argument of exp) with ‖v‖ in [0, max_norm], many of
    them near 0 and near max_norm."""
    norms = st.one_of(
        st.floats(0.0, 1e-7), st.floats(0.0, max_norm), st.floats(max_norm - 1e-7, max_norm)
    )
    return st.tuples(axes, norms).map(lambda pair: pair[0] * pair[1])


def assert_same_rotation(a, b, atol: float) -> None:
    """Sign-aware: a equals b or −b (unit quaternions (..., 4)) to within atol per component."""
    a, b = np.asarray(a), np.asarray(b)
    error = np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))
    assert np.all(error <= atol), f"not the same rotation to {atol}: {a} vs {b} ({error.max()})"
