"""Isotropic remeshing of a reference to a target vertex count (the manifest's ``remesh:`` step).

pymeshlab's ``meshing_isotropic_explicit_remeshing`` takes a target edge length ℓ, not a vertex
count. An isotropic mesh of N vertices has about 2N near-equilateral triangles of area √3/4·ℓ², so
N ≈ 2·area/(√3·ℓ²); the search starts there and rescales ℓ by √(N_got/N_target) (a secant step in
log ℓ) until the count is within ``STOP`` of the target, at most ``MAX_STEPS`` remeshings. The
closest result must lie within ``TOLERANCE`` or the object is refused. Every step is a pure
function of the input mesh and the parameters, so rebuilds are byte-identical.

Every parameter of the remesher is passed explicitly. pymeshlab fills an omitted one with the
value the filter last ran with in this process (its plugin remembers it), and before the first
call the surface-distance check (``checksurfdist``) is read from memory the plugin never
initialised: the heap's leftover bytes decide whether the check runs, and so the mesh.

Each remeshing: split non-manifold (pinch) vertices, displacing the copies by ``PINCH_SHIFT`` of
the way to their fan's centroid (a no-op on a manifold mesh; undisplaced copies would be merged
again by the remesher); ``passes`` rounds of remeshing (a second pass straightens the slivers the
first leaves along feature lines); then pymeshlab's clean-up of duplicate faces, zero-area faces
and unreferenced vertices.
"""
from __future__ import annotations

import math

import numpy as np
import trimesh

from ..errors import ShapeGradingError

TOLERANCE = 0.03   # accepted relative distance of the vertex count from the target
STOP = 0.01        # the search stops once the count is this close
MAX_STEPS = 8
PINCH_SHIFT = 0.05
ITERATIONS = 10    # remeshing iterations per pass (pymeshlab's default)
SURFACE_DISTANCE = 1.0  # % of the bounding-box diagonal a local operation may move the surface
                        # (pymeshlab's default)


def remesh_once(mesh: trimesh.Trimesh, edge_length: float, feature_angle: float,
                passes: int) -> trimesh.Trimesh:
    """One remeshing at target edge length ``edge_length`` (mesh units), with the clean-up."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(mesh.vertices, dtype=np.float64),
                               np.asarray(mesh.faces, dtype=np.int32)))
    ms.meshing_repair_non_manifold_vertices(vertdispratio=PINCH_SHIFT)
    for _ in range(passes):
        ms.meshing_isotropic_explicit_remeshing(
            iterations=ITERATIONS, adaptive=False, selectedonly=False,
            targetlen=pymeshlab.PureValue(edge_length), featuredeg=feature_angle,
            checksurfdist=True, maxsurfdist=pymeshlab.PercentageValue(SURFACE_DISTANCE),
            splitflag=True, collapseflag=True, swapflag=True, smoothflag=True, reprojectflag=True)
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    ms.meshing_remove_unreferenced_vertices()
    out = ms.current_mesh()
    return trimesh.Trimesh(out.vertex_matrix(), out.face_matrix(), process=False)


def remesh(mesh: trimesh.Trimesh, vertices: int, feature_angle: float = 90.0, passes: int = 2,
           name: str = "<mesh>") -> tuple[trimesh.Trimesh, dict]:
    """Remesh to ``vertices`` ± 3 %; return (mesh, record of the search for dataset.json)."""
    length = math.sqrt(2.0 * float(mesh.area) / (math.sqrt(3.0) * vertices))
    tried = []
    best = None
    for _ in range(MAX_STEPS):
        result = remesh_once(mesh, length, feature_angle, passes)
        n = len(result.vertices)
        tried.append([length, n])
        if best is None or abs(n - vertices) < abs(len(best[1].vertices) - vertices):
            best = (length, result)
        if abs(n - vertices) <= STOP * vertices:
            break
        length *= math.sqrt(n / vertices)
    length, result = best
    got = len(result.vertices)
    if abs(got - vertices) > TOLERANCE * vertices:
        raise ShapeGradingError(f"{name}: remesh: could not reach {vertices} vertices ± 3 % "
                                f"(closest {got} after {len(tried)} tries)")
    return result, {"target": vertices, "vertices": got, "edge_length": length,
                    "tries": tried}
