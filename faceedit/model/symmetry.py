"""Left-right vertex correspondence computed from the geometry.

The mirror plane is x = 0 of model space (+x toward the subject's left).  A
vertex's partner is the vertex nearest to its mirror image, searched

- only among the vertices of the *mirrored geometry group* when groups are given
  (ICT's left eyeball pairs with the right eyeball, the face with the face, ...):
  several ICT groups touch or overlap (eyelashes, lacrimal fluid and eye occlusion
  meshes have vertices exactly on the face surface), and a plain nearest-neighbour
  search pairs a face vertex with an eyelash vertex there;
- in a feature space of position plus one-ring centroid when triangles are given:
  coincident vertices (seams, eyelash strips) have the same position but different
  neighbours, so the centroid picks the partner with the mirrored neighbourhood.

On the ICT Face Model Light both together give a bijective involution
(``partner[partner] == arange(N)``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

_MIRROR = np.array([-1.0, 1.0, 1.0])


def one_ring_centroids(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Mean position of each vertex's edge neighbours -> (N,3) float64 cm.

    ``vertices`` (N,3) cm, ``triangles`` (F,3) vertex ids.  A vertex used by no
    triangle gets its own position.
    """
    from scipy.sparse import coo_matrix

    v = np.asarray(vertices, np.float64)
    tri = np.asarray(triangles, np.int64).reshape(-1, 3)
    n = v.shape[0]
    a = np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2], tri[:, 1], tri[:, 2], tri[:, 0]])
    b = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0], tri[:, 0], tri[:, 1], tri[:, 2]])
    adjacency = coo_matrix((np.ones(a.size), (a, b)), shape=(n, n)).tocsr()  # duplicates summed
    adjacency.data[:] = 1.0  # each neighbour once
    count = np.diff(adjacency.indptr)
    out = v.copy()
    has = count > 0
    out[has] = (adjacency @ v)[has] / count[has, None]
    return out


def symmetry_map(
    vertices: np.ndarray,
    triangles: np.ndarray | None = None,
    groups: Sequence[tuple[int, int, int, int]] | None = None,
) -> np.ndarray:
    """Mirror partner of every vertex -> (N,) int64.

    ``vertices`` (N,3) cm of a (near) left-right symmetric mesh in model space
    (mirror plane x = 0).  Vertex i's partner is the vertex nearest to i mirrored
    (x -> -x); vertices on the mid-plane are their own partners.

    ``triangles`` (F,3), optional: break ties between coincident vertices by their
    neighbourhoods (see the module docstring).
    ``groups``, optional: ``(start, stop, mirror_start, mirror_stop)`` vertex ranges;
    partners of vertices in ``[start, stop)`` are searched in
    ``[mirror_start, mirror_stop)`` only.  Vertices outside every group are
    searched among all vertices.
    """
    v = np.asarray(vertices, np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must be (N,3), got {v.shape}")
    n = v.shape[0]
    if triangles is not None:
        feat = np.hstack([v, one_ring_centroids(v, triangles)])
        flip = np.concatenate([_MIRROR, _MIRROR])
    else:
        feat, flip = v, _MIRROR
    partner = np.full(n, -1, np.int64)
    for start, stop, m_start, m_stop in groups or ():
        if not (0 <= start < stop <= n and 0 <= m_start < m_stop <= n):
            raise ValueError(f"bad vertex group ({start}, {stop}, {m_start}, {m_stop}) for {n} vertices")
        _, p = cKDTree(feat[m_start:m_stop]).query(feat[start:stop] * flip, k=1)
        partner[start:stop] = p + m_start
    rest = np.flatnonzero(partner < 0)
    if rest.size:
        _, p = cKDTree(feat).query(feat[rest] * flip, k=1)
        partner[rest] = p
    return partner


def mirror_vectors(values: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """Mirror a per-vertex field of 3-vectors -> (..., N, 3), same dtype.

    ``values`` (..., N, 3) positions or displacements in model space, ``partner``
    (N,) from ``symmetry_map``.  Row i of the result is row ``partner[i]`` with x
    negated, e.g. mirroring the ``browDown_L`` displacements gives (nearly)
    ``browDown_R``.
    """
    values = np.asarray(values)
    out = values[..., np.asarray(partner), :].copy()
    out[..., 0] *= -1
    return out


def symmetric_error(vertices: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """Distance between each vertex's mirror image and its partner -> (N,) float64 cm."""
    v = np.asarray(vertices, np.float64)
    return np.linalg.norm(v[np.asarray(partner)] - v * _MIRROR, axis=1)
