"""Left-right vertex correspondence computed from the geometry."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def symmetry_map(vertices: np.ndarray) -> np.ndarray:
    """Mirror partner of every vertex -> (N,) int64.

    ``vertices`` (N,3) cm of a (near) left-right symmetric mesh in model space
    (mirror plane x = 0).  Vertex i's partner is the vertex nearest to i mirrored
    (x -> -x); vertices on the mid-plane are their own partners.
    """
    v = np.asarray(vertices, np.float64)
    mirrored = v * np.array([-1.0, 1.0, 1.0])
    _, partner = cKDTree(v).query(mirrored, k=1)
    return partner.astype(np.int64)
