"""``unproportionalScaling``: scale x by s_x/100 and z by s_z/100 about the bounding-box centre."""
from __future__ import annotations

import numpy as np
import trimesh

from .common import bbox_center, new_mesh


def unproportional_scaling(mesh: trimesh.Trimesh, s_x: float, s_z: float) -> trimesh.Trimesh:
    """Unproportional scaling: the x and z extents become s_x % and s_z % of the original, about
    the bounding-box centre; y is unchanged.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A validated mesh (``distortions.apply`` validates any input); never modified.
    s_x, s_z : float
        The new x and z extents, percent of the old.

    Returns
    -------
    trimesh.Trimesh
        A new mesh, with the same faces.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)     # 162 vertices, radius 1, A = 2
    >>> from distortions.scaling import unproportional_scaling
    >>> unproportional_scaling(sphere, s_x=120, s_z=80).extents.round(3)
    array([2.4, 2. , 1.6])
    """
    c = bbox_center(mesh)
    factors = np.array([s_x / 100.0, 1.0, s_z / 100.0])
    return new_mesh(c + (np.asarray(mesh.vertices, dtype=np.float64) - c) * factors, mesh.faces)
