"""Re-meshing distortions: ``poissonReconNoise`` (pymeshlab) and ``lowerResolution``
(fast-simplification)."""
from __future__ import annotations

import numpy as np
import trimesh

from .common import new_mesh, round_half_up
from .sampling import poisson_disk_sample


def poisson_reconstruction(
    mesh: trimesh.Trimesh, s: float, depth: int, rng: np.random.Generator, cap: float = 0.0
) -> trimesh.Trimesh:
    """Poisson reconstruction noise: the screened Poisson surface of round(s·N) Poisson-disk
    samples of the mesh (N = its vertex count).

    Each sample carries the normal of the face it lies on. pymeshlab runs single-threaded
    (``threads=1``), the only setting in which it is repeatable; unreferenced vertices are
    dropped.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A validated mesh (``distortions.apply`` validates any input); never modified.
    s : float
        Samples per vertex of the mesh.
    depth : int
        Octree depth of the screened Poisson reconstruction.
    rng : numpy.random.Generator
        The seeded random stream.
    cap : float
        Above 0: a surface of more than round(cap·N) vertices is decimated to at most that many
        (``decimate_vertices``); 0 keeps the surface as reconstructed.

    Returns
    -------
    trimesh.Trimesh
        A new mesh, of its own connectivity.

    Raises
    ------
    ValueError
        The reconstruction produced no surface (too few samples).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)     # 162 vertices, radius 1, A = 2
    >>> from distortions.resample import poisson_reconstruction
    >>> rebuilt = poisson_reconstruction(sphere, s=1.0, depth=6, rng=np.random.default_rng(0),
    ...                                  cap=1.0)
    >>> len(rebuilt.vertices) <= len(sphere.vertices)
    True
    """
    import pymeshlab  # heavy; only this distortion needs it

    count = round_half_up(s * len(mesh.vertices))
    points, face_index = poisson_disk_sample(mesh, count, rng)
    normals = np.asarray(mesh.face_normals, dtype=np.float64)[face_index]
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=points, v_normals_matrix=normals))
    ms.generate_surface_reconstruction_screened_poisson(depth=int(depth), threads=1)
    out = ms.current_mesh()
    if out.face_number() == 0:
        raise ValueError(f"screened Poisson reconstruction of {count} samples (s={s} × "
                         f"{len(mesh.vertices)} vertices) produced no surface; too few samples")
    result = new_mesh(out.vertex_matrix(), out.face_matrix())
    result.remove_unreferenced_vertices()
    result = new_mesh(result.vertices, result.faces)
    limit = round_half_up(cap * len(mesh.vertices))
    if cap > 0 and len(result.vertices) > limit:
        result = decimate_vertices(result, limit)
    return result


def decimate(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    """Lower resolution: quadric edge-collapse decimation to ``faces`` triangles
    (fast-simplification).

    fast-simplification reaches the target exactly on the meshes tried (closed and open).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A validated mesh (``distortions.apply`` validates any input); never modified.
    faces : int
        The target face count.

    Returns
    -------
    trimesh.Trimesh
        A new mesh of ``faces`` triangles; a mesh already at or below the target comes back as an
        unchanged copy with ``metadata["noop"] = True``.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)     # 162 vertices, radius 1, A = 2
    >>> from distortions.resample import decimate
    >>> len(decimate(sphere, 100).faces)
    100
    >>> decimate(sphere, 1000).metadata["noop"]
    True
    """
    import fast_simplification

    if len(mesh.faces) <= faces:
        return _unchanged(mesh)
    v, f = fast_simplification.simplify(
        np.asarray(mesh.vertices, dtype=np.float64),
        np.asarray(mesh.faces, dtype=np.int64),
        target_count=int(faces),
    )
    result = new_mesh(v, f)
    result.remove_unreferenced_vertices()
    return new_mesh(result.vertices, result.faces)


def _unchanged(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """An unchanged copy of ``mesh`` marked ``metadata["noop"] = True``."""
    copy = new_mesh(mesh.vertices, mesh.faces)
    copy.metadata["noop"] = True
    return copy


def decimate_vertices(mesh: trimesh.Trimesh, vertices: int) -> trimesh.Trimesh:
    """:func:`decimate` to at most ``vertices`` vertices.

    The first face target is 2·``vertices`` (a closed surface has about half as many vertices as
    faces); while the result has too many vertices the target drops by twice the excess. A mesh
    already at or below ``vertices`` comes back as an unchanged copy with ``metadata["noop"]``.
    """
    if vertices < 4:
        raise ValueError(f"cannot decimate to {vertices} vertices (at least 4)")
    if len(mesh.vertices) <= vertices:
        return _unchanged(mesh)
    faces = 2 * vertices
    while True:
        result = decimate(mesh, faces)
        excess = len(result.vertices) - vertices
        if excess <= 0 or faces <= 4:
            return result
        faces = max(4, faces - 2 * excess)
