"""``unproportionalScaling``: scale x by s_x/100 and z by s_z/100 about the bounding-box centre."""
from __future__ import annotations

import numpy as np
import trimesh

from .common import bbox_center, new_mesh


def unproportional_scaling(mesh: trimesh.Trimesh, s_x: float, s_z: float) -> trimesh.Trimesh:
    """x and z extents become s_x % and s_z % of the original; y is unchanged."""
    c = bbox_center(mesh)
    factors = np.array([s_x / 100.0, 1.0, s_z / 100.0])
    return new_mesh(c + (np.asarray(mesh.vertices, dtype=np.float64) - c) * factors, mesh.faces)
