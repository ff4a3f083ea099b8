"""Geodetic positions of the whole fleet at once: pymap3d, the library ``usvctl.core.frames`` wraps.

``usvctl.core.frames.geodetic_from_local`` is the scalar reference (one pymap3d call per point, ~250 us);
the simulator needs N positions up to 50 times a second, so it calls the same pymap3d function
(``enu2geodetic``, WGS84) once on arrays. ``tests/sitl/test_sitl_frames.py`` checks both agree.
"""

from __future__ import annotations

import numpy as np
import pymap3d


class Geodetic:
    def __init__(self, origin: tuple[float, float, float]):
        self.origin = origin

    def __call__(self, east: np.ndarray, north: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lat, lon, _ = pymap3d.enu2geodetic(east, north, np.zeros_like(east), *self.origin)
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
