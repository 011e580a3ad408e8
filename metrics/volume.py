"""Solid voxelization on a shared grid and volumetric IoU (docs/metrics.md).

A mesh's solid on a grid is *surface voxels plus filled interior*:

- **Interior**: a voxel is inside when its centre is inside the mesh, decided by casting one ray
  per grid column along +z and counting the triangles it crosses above each centre. A mesh with
  consistently oriented faces uses the non-zero winding rule (the signed crossing count, so
  overlapping or self-intersecting parts stay solid); a mesh whose orientation is inconsistent
  uses the even-odd rule (crossing count parity). A centre counts as inside only when the
  crossings above it *and* those below it both say so; for a closed mesh the two always agree,
  and for an open one (holes, sheets) a column through a hole stays empty instead of filling
  the half-space beyond the surface. Rays pass 1e-6 cells off the column centres
  (irrational offsets) so they do not run exactly through the edges of axis-aligned meshes.
- **Surface**: every voxel holding a point of a barycentric lattice on each triangle with spacing
  at most half a cell (so thin sheets and parts thinner than a voxel are kept).

Both are exact functions of the mesh and the grid (no randomness). Cost: linear in the number of
triangles plus the number of (triangle, column) crossings — about a second at 128³.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

DEFAULT_RESOLUTION = 128
_RAY_OFFSET = np.array([np.sqrt(2.0), np.sqrt(3.0)]) * 1e-6  # in cells


@dataclass(frozen=True)
class Grid:
    """``resolution``³ voxels; voxel (i, j, k) spans ``origin + [i, i+1) * cell`` per axis."""

    origin: np.ndarray  # (3,) corner of voxel (0, 0, 0), mesh units
    cell: np.ndarray  # (3,) voxel edge length per axis, mesh units
    resolution: int


def union_grid(meshes, resolution: int = DEFAULT_RESOLUTION, cubic: bool = False) -> Grid:
    """A grid over the union of the meshes' bounding boxes.

    ``cubic=False``: ``resolution`` cells along every axis of the union box (cells may be
    anisotropic). ``cubic=True``: cubic cells, ``resolution`` along the longest side, the box
    centred in the grid. A flat axis (zero extent) gets the longest side's cell size.
    """
    lo = np.min([np.asarray(m.vertices).min(axis=0) for m in meshes], axis=0)
    hi = np.max([np.asarray(m.vertices).max(axis=0) for m in meshes], axis=0)
    extent = hi - lo
    longest = float(extent.max())
    if not longest > 0:
        raise ValueError("meshes have a zero-size bounding box")
    if cubic:
        cell = np.full(3, longest / resolution)
        origin = (lo + hi) / 2 - cell * resolution / 2
    else:
        extent = np.where(extent > 0, extent, longest)
        cell = extent / resolution
        origin = (lo + hi) / 2 - extent / 2
    return Grid(origin=origin, cell=cell, resolution=int(resolution))


def _triangles_in_cells(mesh: trimesh.Trimesh, grid: Grid) -> np.ndarray:
    """Triangle corners in grid coordinates (voxel (i,j,k) spans [i,i+1)×[j,j+1)×[k,k+1))."""
    v = (np.asarray(mesh.vertices, dtype=np.float64) - grid.origin) / grid.cell
    return v[np.asarray(mesh.faces)]  # (M, 3 corners, 3 coords)


def surface_voxels(mesh: trimesh.Trimesh, grid: Grid) -> np.ndarray:
    """Boolean ``R³`` array of voxels hit by a lattice of points spaced ≤ ½ cell on each face."""
    r = grid.resolution
    tri = _triangles_in_cells(mesh, grid)
    edges = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], 1)
    steps = np.maximum(1, np.ceil(2 * np.linalg.norm(edges, axis=2).max(axis=1))).astype(np.int64)
    out = np.zeros((r, r, r), dtype=bool)
    for n in np.unique(steps):
        t = tri[steps == n]
        i, j = np.divmod(np.arange((n + 1) ** 2), n + 1)
        keep = i + j <= n
        bi, bj = i[keep] / n, j[keep] / n
        points = (t[:, None, 0] + bi[None, :, None] * (t[:, None, 1] - t[:, None, 0])
                  + bj[None, :, None] * (t[:, None, 2] - t[:, None, 0])).reshape(-1, 3)
        idx = np.clip(np.floor(points).astype(np.int64), 0, r - 1)
        out[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return out


def interior_voxels(mesh: trimesh.Trimesh, grid: Grid) -> np.ndarray:
    """Boolean ``R³`` array of voxels whose centre is inside (non-zero winding or even-odd rule)."""
    r = grid.resolution
    tri = _triangles_in_cells(mesh, grid)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    live = area2 != 0  # triangles seen edge-on from +z cross no column
    a, b, c, area2 = a[live], b[live], c[live], area2[live]
    # columns (i, j) whose ray (i + 0.5 + ox, j + 0.5 + oy) lies inside each triangle's xy box
    xy = np.stack([a[:, :2], b[:, :2], c[:, :2]], 1)
    first = np.clip(np.ceil(xy.min(1) - 0.5 - _RAY_OFFSET), 0, r).astype(np.int64)
    last = np.clip(np.floor(xy.max(1) - 0.5 - _RAY_OFFSET), -1, r - 1).astype(np.int64)
    span = np.maximum(last - first + 1, 0)
    count = span[:, 0] * span[:, 1]
    tid = np.repeat(np.arange(len(a)), count)
    local = np.arange(len(tid)) - np.repeat(np.cumsum(count) - count, count)
    ci = first[tid, 0] + local // span[tid, 1]
    cj = first[tid, 1] + local % span[tid, 1]
    px = ci + 0.5 + _RAY_OFFSET[0]
    py = cj + 0.5 + _RAY_OFFSET[1]
    at, bt, ct, d = a[tid], b[tid], c[tid], area2[tid]
    wb = ((px - at[:, 0]) * (ct[:, 1] - at[:, 1]) - (py - at[:, 1]) * (ct[:, 0] - at[:, 0])) / d
    wc = ((bt[:, 0] - at[:, 0]) * (py - at[:, 1]) - (bt[:, 1] - at[:, 1]) * (px - at[:, 0])) / d
    wa = 1 - wb - wc
    hit = (wa >= 0) & (wb >= 0) & (wc >= 0)
    z = wa * at[:, 2] + wb * bt[:, 2] + wc * ct[:, 2]
    # a crossing at height z lies above the centres k + 0.5 < z, i.e. k < m
    m = np.clip(np.ceil(z[hit] - 0.5), 0, r).astype(np.int64)
    column = ci[hit] * r + cj[hit]
    if mesh.is_winding_consistent:
        weight = np.sign(d[hit]).astype(np.int64)  # +1 where the face looks up (+z)
    else:
        weight = np.ones(len(m), dtype=np.int64)
    acc = np.zeros((r * r, r + 1), dtype=np.int64)
    np.add.at(acc, (column, m), weight)
    above = np.cumsum(acc[:, ::-1], axis=1)[:, ::-1][:, 1:]  # sum over m > k, for k = 0..R-1
    below = acc.sum(axis=1, keepdims=True) - above
    if mesh.is_winding_consistent:
        inside = (above != 0) & (below != 0)
    else:
        inside = (above % 2 == 1) & (below % 2 == 1)
    return inside.reshape(r, r, r)


def solid_voxels(mesh: trimesh.Trimesh, grid: Grid) -> np.ndarray:
    """Surface voxels plus filled interior, a boolean ``R³`` array indexed (x, y, z)."""
    return surface_voxels(mesh, grid) | interior_voxels(mesh, grid)


def iou(test_mesh, reference_mesh, resolution: int = DEFAULT_RESOLUTION) -> float:
    """Volumetric IoU of the two solids on one ``resolution``³ grid over the union of their boxes.

    A solid is its surface voxels plus its filled interior (module docstring); no randomness.

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    resolution : int
        Voxels per axis of the shared grid (128 in the pipeline).

    Returns
    -------
    float
        |A ∩ B| / |A ∪ B| of the two voxel solids, in [0, 1]; 1 = the same voxels.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.volume import iou
    >>> round(iou(test, reference, resolution=32), 4)
    0.9784
    >>> iou(reference, reference, resolution=32)
    1.0
    """
    grid = union_grid([test_mesh, reference_mesh], resolution)
    a = solid_voxels(test_mesh, grid)
    b = solid_voxels(reference_mesh, grid)
    return float(np.count_nonzero(a & b) / np.count_nonzero(a | b))
