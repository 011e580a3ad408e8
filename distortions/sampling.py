"""Seeded Poisson-disk sampling of a mesh surface with an exact sample count.

Weighted sample elimination (Yuksel 2015, "Sample Elimination for Generating Poisson Disk
Sample Sets"): draw ``oversample × count`` area-uniform candidates, then repeatedly drop the
candidate with the largest crowding weight ``Σ_j (1 − d_ij / 2r_max)^8`` over neighbours closer
than ``2·r_max``, until ``count`` remain. ``r_max = sqrt(area / (2·√3·count))`` is the disk
radius of the densest packing of ``count`` points on the surface area. Ties are broken by the
lower candidate index, so the result depends only on the mesh and the generator.
"""
from __future__ import annotations

import heapq

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.spatial import cKDTree

ALPHA = 8.0  # Yuksel's weight exponent
OVERSAMPLE = 5  # candidates per kept sample (Yuksel's recommended 3–5)


def poisson_disk_sample(
    mesh: trimesh.Trimesh, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``count`` surface points (float64, (count, 3)) and the face index of each."""
    if count < 1:
        raise ValueError(f"Poisson-disk sampling needs at least 1 point, got {count}")
    points, faces = trimesh.sample.sample_surface(mesh, OVERSAMPLE * count, seed=rng)
    points = np.asarray(points, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    keep = _eliminate(points, count, 2.0 * np.sqrt(mesh.area / (2.0 * np.sqrt(3.0) * count)))
    return points[keep], faces[keep]


def _eliminate(points: np.ndarray, count: int, radius: float) -> np.ndarray:
    """Indices (ascending) of the ``count`` points left after weighted elimination."""
    m = len(points)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    d = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
    w = (1.0 - d / radius) ** ALPHA
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
    graph = sp.csr_matrix((np.concatenate([w, w]), (rows, cols)), shape=(m, m))
    graph.sort_indices()
    weight = np.asarray(graph.sum(axis=1)).ravel()
    alive = np.ones(m, dtype=bool)
    heap = [(-weight[i], i) for i in range(m)]
    heapq.heapify(heap)
    for _ in range(m - count):
        while True:
            neg, i = heapq.heappop(heap)
            if alive[i] and -neg == weight[i]:
                break
        alive[i] = False
        lo, hi = graph.indptr[i], graph.indptr[i + 1]
        for j, wij in zip(graph.indices[lo:hi], graph.data[lo:hi]):
            if alive[j]:
                weight[j] -= wij
                heapq.heappush(heap, (-weight[j], j))
    return np.flatnonzero(alive)
