"""Camera model and ground footprint (paper eq. 15-17, docs/design.md section 4).

A pinhole camera with sensor ``s_w x s_h`` and focal length ``f`` sees the image corners
``v = (+/- s_w/2, f, +/- s_h/2)`` in its own frame, optical axis on +y. The tilt
``R_t(phi)`` of eq. 15 turns the axis down by ``phi`` (``phi = pi/2`` is nadir); the pan
is ``R_p(psi - pi/2)`` rather than the paper's ``R_p(psi)``, so that the camera looks where
eq. 14 flies the drone forward (docs/design.md section 4). Each corner is projected to the ground
by ``p0 = C + d v_pt`` with ``d = -z / v_pt_z`` (eq. 17).

Everything is vectorised over leading axes of a state array ``(..., 6)`` ordered
``(x, y, z, psi, phi, f)``.
"""

from __future__ import annotations

import numpy as np

#: Image corners as (horizontal sign, vertical sign) in the order that makes the ground
#: quadrilateral counter-clockwise seen from above: near-right, far-right, far-left,
#: near-left (right = +x of the image, far = +y of the image, i.e. towards the horizon).
CORNER_SIGNS = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]])


def footprint(states: np.ndarray, sensor_width: float, sensor_height: float) -> np.ndarray:
    """Ground corners of the camera footprint.

    Args:
        states: ``(..., 6)`` drone states ``(x, y, z, psi, phi, f)``; ``f`` in the same
            unit as the sensor sizes.
        sensor_width: s_w, the image side across the heading.
        sensor_height: s_h, the image side along the heading.

    Returns:
        ``(..., 4, 2)`` ground points (metres), counter-clockwise seen from above.
        Corners at or above the horizon give non-finite values; configurations are
        validated so that no state in range has one.
    """
    states = np.asarray(states, dtype=np.float64)
    x, y, z, psi, phi, f = (states[..., i, None] for i in range(6))
    vx = CORNER_SIGNS[:, 0] * (sensor_width / 2.0)
    vz = CORNER_SIGNS[:, 1] * (sensor_height / 2.0)
    cos_t, sin_t = np.cos(phi), np.sin(phi)
    # Tilt, eq. 15: R_t(phi) is the rotation about the camera x axis by -phi.
    ty = f * cos_t + vz * sin_t
    tz = -f * sin_t + vz * cos_t
    # Pan by psi - pi/2: cos(psi - pi/2) = sin(psi), sin(psi - pi/2) = -cos(psi).
    cos_p, sin_p = np.cos(psi), np.sin(psi)
    wx = sin_p * vx + cos_p * ty
    wy = -cos_p * vx + sin_p * ty
    d = -z / tz
    return np.stack([x + d * wx, y + d * wy], axis=-1)


def polygon_area(corners: np.ndarray) -> np.ndarray:
    """Area of simple polygons ``(..., V, 2)`` by the shoelace formula (always >= 0)."""
    corners = np.asarray(corners, dtype=np.float64)
    x, y = corners[..., 0], corners[..., 1]
    x_next, y_next = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    return 0.5 * np.abs(np.sum(x * y_next - x_next * y, axis=-1))
