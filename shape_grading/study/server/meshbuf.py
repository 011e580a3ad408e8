"""Compact binary mesh buffers for the browser viewer.

Layout (all little-endian), read by ``static/viewer.js``::

    offset  size            field
    0       4               magic  b"SGMB"
    4       4   uint32      format version (1)
    8       4   uint32      vertex count N
    12      4   uint32      triangle count M
    16      4   uint32      index width in bytes: 2 (uint16, when N <= 65536) or 4 (uint32)
    20      12  float32[3]  centre c subtracted from the positions (mesh units)
    32      4   float32     scale s the centred positions were divided by (mesh units)
    36      12N float32     positions (x, y, z per vertex), (v - c) / s
    ..      3M*w            triangle indices, padded with zeros to a multiple of 4 bytes

Normals are computed in the browser. ``c`` and ``s`` come from the object's *reference* mesh
(bounding-box centre and bounding-sphere radius about it), so every mesh of one object is framed
identically and size or position changes caused by a distortion stay visible.
"""
from __future__ import annotations

import struct

import numpy as np
import trimesh

MAGIC = b"SGMB"
VERSION = 1
HEADER = struct.Struct("<4sIIII3ff")


def framing(reference: trimesh.Trimesh) -> tuple[np.ndarray, float]:
    """Centre (bounding-box centre) and scale (largest distance of a vertex to it) of a mesh."""
    v = np.asarray(reference.vertices, dtype=np.float64)
    centre = (v.min(axis=0) + v.max(axis=0)) / 2.0
    radius = float(np.sqrt(((v - centre) ** 2).sum(axis=1).max()))
    return centre, (radius if radius > 0 else 1.0)


def encode(mesh: trimesh.Trimesh, centre: np.ndarray, scale: float) -> bytes:
    """The binary buffer of ``mesh`` with positions ``(v - centre) / scale`` as float32."""
    v = (np.asarray(mesh.vertices, dtype=np.float64) - centre) / scale
    f = np.asarray(mesh.faces)
    width = 2 if len(v) <= 1 << 16 else 4
    indices = np.ascontiguousarray(f, dtype="<u2" if width == 2 else "<u4").tobytes()
    pad = b"\0" * (-len(indices) % 4)
    header = HEADER.pack(MAGIC, VERSION, len(v), len(f), width,
                         *map(float, centre), float(scale))
    return header + np.ascontiguousarray(v, dtype="<f4").tobytes() + indices + pad


def decode(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Inverse of :func:`encode`: ``(positions float32 (N,3), faces (M,3), centre, scale)``."""
    if len(data) < HEADER.size:
        raise ValueError(f"mesh buffer too short ({len(data)} bytes)")
    magic, version, n, m, width, cx, cy, cz, scale = HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION or width not in (2, 4):
        raise ValueError("not a version-1 SGMB mesh buffer")
    pos_end = HEADER.size + 12 * n
    idx_end = pos_end + 3 * m * width
    if len(data) != idx_end + (-idx_end % 4):
        raise ValueError(f"mesh buffer has {len(data)} bytes, header says {idx_end} (+padding)")
    positions = np.frombuffer(data, "<f4", 3 * n, HEADER.size).reshape(n, 3)
    faces = np.frombuffer(data, "<u2" if width == 2 else "<u4", 3 * m, pos_end).reshape(m, 3)
    return positions, faces, np.array([cx, cy, cz]), scale
