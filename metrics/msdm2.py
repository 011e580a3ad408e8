"""MSDM2, the multiscale mesh structural distortion measure of Lavoué (2011).

G. Lavoué, "A Multiscale Metric for 3D Mesh Visual Quality Assessment", Computer Graphics Forum
30(5), 2011. MEPP2 (MEPP-team/MEPP2, ``FEVV/Filters/CGAL/Surface_mesh/msdm2.h``) is the reference
implementation; this module is an independent numpy/scipy implementation of the same method and
follows MEPP2's numerical choices except where ``docs/metrics.md`` says otherwise.

For one direction (test → reference), at each of ``scales`` scales ``i = 0, 1, 2``:

1. curvature radius ``r = (0.002 + 0.001 i) · maxdim``, ``maxdim`` the largest side of the test
   mesh's bounding box; the normal-cycle curvature tensor of every vertex of both meshes is
   integrated over the sphere of radius ``r`` (:func:`curvature`), and the vertex's curvature is
   ``maxdim · (|k1| + |k2|) / 2``;
2. every test vertex is projected onto the reference surface (closest point, exact); the
   reference curvature is interpolated on the matched face as MEPP2 does, with the areas of the
   triangles that the test vertex itself forms with the face's edges (``interpolation="mepp2"``,
   the default), or with the barycentric coordinates of the projection
   (``interpolation="barycentric"``);
3. around every test vertex, the samples in the sphere of radius ``5 r`` (the vertices reached
   by walking outwards, plus the points where the walked edges leave the sphere) give Gaussian
   weighted (σ = 5r / 2) means, standard deviations and a covariance of the test curvature and
   of the matched reference curvature; the local distortion is
   ``(L + C + 0.5 S) / 2.5`` with ``L = |μ1 − μ2| / (max(μ1, μ2) + 1)``,
   ``C = |σ1 − σ2| / (max(σ1, σ2) + 1)`` and ``S = |σ1σ2 − σ12| / (σ1σ2 + 1)``.

The per-vertex map is the mean of the local distortions over the scales; the global value is
the Minkowski mean of order 3 of the map (cube root of the mean cube).

Pure library: numpy, scipy and :mod:`meshinput`.
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree

from meshinput import as_mesh

__all__ = ["curvature", "vertex_distortion", "msdm2", "DIRECTIONS", "INTERPOLATIONS",
           "FIRST_RADIUS", "RADIUS_STEP", "NEIGHBOURHOOD_FACTOR", "STRUCTURE_WEIGHT"]

DIRECTIONS = ("symmetric", "test_to_reference", "reference_to_test")
FIRST_RADIUS = 0.002                      # curvature radius of scale i: (0.002 + 0.001 i) × maxdim
RADIUS_STEP = 0.001
NEIGHBOURHOOD_FACTOR = 5.0                # statistics radius = 5 × curvature radius
STRUCTURE_WEIGHT = 0.5                    # γ of the structure term (α = β = 1)
MINKOWSKI = 3.0


# --------------------------------------------------------------------------------------------
# mesh connectivity
# --------------------------------------------------------------------------------------------

class _Mesh:
    """Arrays one MSDM2 pass needs: vertices, faces, vertex adjacency (CSR), edges with their
    signed dihedral angles."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.v = np.ascontiguousarray(vertices, dtype=np.float64)
        self.f = np.ascontiguousarray(faces, dtype=np.int64)
        n = len(self.v)
        f = self.f
        a = f.reshape(-1)
        b = f[:, [1, 2, 0]].reshape(-1)
        face_of = np.repeat(np.arange(len(f)), 3)
        keep = a != b                                     # degenerate faces repeat an index
        a, b, face_of = a[keep], b[keep], face_of[keep]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = lo * n + hi
        order = np.argsort(key, kind="stable")
        key_s = key[order]
        starts = np.flatnonzero(np.r_[True, key_s[1:] != key_s[:-1]])
        counts = np.diff(np.r_[starts, len(key_s)])
        first = order[starts]
        e_lo, e_hi = lo[first], hi[first]
        # dihedral angle of every edge shared by exactly two faces (others: 0)
        normals = np.cross(self.v[f[:, 1]] - self.v[f[:, 0]], self.v[f[:, 2]] - self.v[f[:, 0]])
        norm = np.linalg.norm(normals, axis=1)
        normals = np.divide(normals, norm[:, None], out=np.zeros_like(normals),
                            where=norm[:, None] > 0)
        beta = np.zeros(len(first))
        two = np.flatnonzero(counts == 2)
        h1, h2 = order[starts[two]], order[starts[two] + 1]
        f1, f2 = face_of[h1], face_of[h2]
        n1, n2 = normals[f1], normals[f2].copy()
        same_way = a[h1] == a[h2]                         # inconsistent orientation: flip one
        n2[same_way] *= -1.0
        vec = self.v[a[h1]] - self.v[b[h1]]               # start − end of the edge in face f1
        length = np.linalg.norm(vec, axis=1)
        sine = np.einsum("ij,ij->i", np.cross(n1, n2), vec) / np.where(length > 0, length, 1.0)
        beta[two] = np.arcsin(np.clip(sine, -1.0, 1.0))
        self.edge_beta = beta
        self.edge_ends = (e_lo, e_hi)
        # vertex adjacency in CSR form, with the edge index of each entry
        src = np.r_[e_lo, e_hi]
        dst = np.r_[e_hi, e_lo]
        eid = np.r_[np.arange(len(e_lo)), np.arange(len(e_lo))]
        order = np.lexsort((dst, src))
        self.adj_dst = dst[order]
        self.adj_edge = eid[order]
        self.adj_ptr = np.r_[0, np.cumsum(np.bincount(src, minlength=n))]

    @property
    def maxdim(self) -> float:
        return float(np.max(self.v.max(axis=0) - self.v.min(axis=0)))


def _sphere_walk(mesh: _Mesh, radius: float, centres: np.ndarray | None = None):
    """Walk outwards from every centre vertex inside the sphere of ``radius`` around it.

    From the centre every edge is taken; from any other reached vertex u, an edge u→w is taken
    when it points away from the centre ((w − u)·(u − o) > 0). An edge whose far end lies inside
    the sphere reaches that vertex; otherwise it is clipped where it leaves the sphere.

    Returns ``(vc, vu)``, the (centre, reached vertex) pairs including (c, c), and
    ``(ec, eu, ew, eid, t, inside)`` for every taken edge u→w: the fraction ``t`` of the edge
    inside the sphere (1 when the far end is inside) and whether w is inside.
    """
    v = mesh.v
    n = len(v)
    if centres is None:
        centres = np.arange(n)
    centres = np.asarray(centres, dtype=np.int64)
    r2 = radius * radius
    fc, fu = centres.copy(), centres.copy()
    seen = np.sort(centres * n + centres)
    vc, vu = [fc], [fu]
    ec, eu, ew, ee, et, ein = [], [], [], [], [], []
    ptr, dst, eidx = mesh.adj_ptr, mesh.adj_dst, mesh.adj_edge
    while len(fc):
        deg = ptr[fu + 1] - ptr[fu]
        cc = np.repeat(fc, deg)
        uu = np.repeat(fu, deg)
        pos = np.repeat(ptr[fu] - np.cumsum(np.r_[0, deg[:-1]]), deg) + np.arange(deg.sum())
        ww, e = dst[pos], eidx[pos]
        d = v[ww] - v[uu]
        rel = v[uu] - v[cc]
        take = (uu == cc) | (np.einsum("ij,ij->i", d, rel) > 0.0)
        cc, uu, ww, e, d, rel = cc[take], uu[take], ww[take], e[take], d[take], rel[take]
        qa = np.einsum("ij,ij->i", d, d)
        qb = 2.0 * np.einsum("ij,ij->i", d, rel)
        qc = np.einsum("ij,ij->i", rel, rel) - r2
        delta = qb * qb - 4.0 * qa * qc
        ok = (qa > 0) & (delta >= 0)
        t = np.ones(len(qa))
        t[ok] = (-qb[ok] + np.sqrt(delta[ok])) / (2.0 * qa[ok])
        inside = ok & (t >= 1.0)
        t = np.where(inside | ~ok, 1.0, np.clip(t, 0.0, 1.0))
        ec.append(cc); eu.append(uu); ew.append(ww); ee.append(e); et.append(t); ein.append(inside)
        # newly reached vertices
        key = _sorted_unique(cc[inside] * n + ww[inside])
        key = key[~_in_sorted(key, seen)]
        seen = np.insert(seen, np.searchsorted(seen, key), key)   # still sorted, no repeats
        fc, fu = key // n, key % n
        vc.append(fc); vu.append(fu)
    cat = np.concatenate
    return (cat(vc), cat(vu)), (cat(ec), cat(eu), cat(ew), cat(ee), cat(et), cat(ein))


def _sorted_unique(values: np.ndarray) -> np.ndarray:
    """np.unique of an int array by one sort (numpy's hash-based unique is slower here)."""
    values = np.sort(values)
    return values[np.r_[True, values[1:] != values[:-1]]] if len(values) else values


def _in_sorted(values: np.ndarray, sorted_array: np.ndarray) -> np.ndarray:
    if len(sorted_array) == 0:
        return np.zeros(len(values), dtype=bool)
    i = np.searchsorted(sorted_array, values)
    i = np.minimum(i, len(sorted_array) - 1)
    return sorted_array[i] == values


# --------------------------------------------------------------------------------------------
# curvature
# --------------------------------------------------------------------------------------------

def _ball_edges(mesh: _Mesh, radius: float):
    """Every (vertex, edge) pair whose edge meets the ball of ``radius`` around the vertex, with
    the length of the part inside: (centre, edge, inside length)."""
    a, b = mesh.edge_ends
    mid = 0.5 * (mesh.v[a] + mesh.v[b])
    half = 0.5 * np.linalg.norm(mesh.v[b] - mesh.v[a], axis=1)
    near = cKDTree(mid).query_ball_point(mesh.v, radius + half.max())
    counts = np.fromiter((len(x) for x in near), dtype=np.int64, count=len(near))
    cc = np.repeat(np.arange(len(mesh.v)), counts)
    ee = np.fromiter((j for x in near for j in x), dtype=np.int64, count=int(counts.sum()))
    d = mesh.v[b[ee]] - mesh.v[a[ee]]
    rel = mesh.v[a[ee]] - mesh.v[cc]
    qa = np.einsum("ij,ij->i", d, d)
    qb = 2.0 * np.einsum("ij,ij->i", d, rel)
    qc = np.einsum("ij,ij->i", rel, rel) - radius * radius
    delta = qb * qb - 4.0 * qa * qc
    ok = (qa > 0) & (delta > 0)
    root = np.sqrt(np.where(ok, delta, 0.0))
    den = np.where(ok, 2.0 * qa, 1.0)
    s0 = np.clip((-qb - root) / den, 0.0, 1.0)
    s1 = np.clip((-qb + root) / den, 0.0, 1.0)
    inside = np.where(ok, s1 - s0, 0.0) * np.sqrt(qa)
    keep = inside > 0
    return cc[keep], ee[keep], inside[keep]


def _curvature(mesh: _Mesh, radius: float, neighbourhood: str = "walk") -> np.ndarray:
    """(|k1| + |k2|) / 2 per vertex from the normal-cycle tensor
    ``Σ β(e) |e ∩ B| ê êᵀ / (π r²)`` (Cohen-Steiner & Morvan 2003), B the ball of ``radius``.

    ``neighbourhood="walk"`` (MSDM2's, as MEPP2): the edges taken by :func:`_sphere_walk`;
    ``"ball"``: every edge that meets the ball.
    """
    n = len(mesh.v)
    a, b = mesh.edge_ends
    if neighbourhood == "walk":
        _, (ec, _, _, eid, t, _) = _sphere_walk(mesh, radius)
        length = t * np.linalg.norm(mesh.v[b[eid]] - mesh.v[a[eid]], axis=1)
    else:
        ec, eid, length = _ball_edges(mesh, radius)
    d = mesh.v[b[eid]] - mesh.v[a[eid]]
    norm = np.linalg.norm(d, axis=1)
    unit = d / np.where(norm > 0, norm, 1.0)[:, None]
    coef = mesh.edge_beta[eid] * length              # β · |e ∩ B|
    tensor = np.zeros((n, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            s = np.bincount(ec, weights=coef * unit[:, i] * unit[:, j], minlength=n)
            tensor[:, i, j] = s
            tensor[:, j, i] = s
    tensor /= np.pi * radius * radius
    lam = np.sort(np.abs(np.linalg.eigvalsh(tensor)), axis=1)
    return 0.5 * (lam[:, 1] + lam[:, 2])


def curvature(mesh, radius: float, neighbourhood: str = "walk") -> np.ndarray:
    """Per-vertex curvature ``(|k1| + |k2|) / 2`` of a mesh (in 1 / length units) from the
    normal-cycle tensor of Cohen-Steiner and Morvan over the ball of ``radius`` around each
    vertex. ``neighbourhood="walk"`` is the estimate MSDM2 uses (MEPP2's: only the edges reached
    by walking outwards from the vertex, which leaves out edges running across the ball, so it
    reads low, ≈ 0.8/R on a sphere of radius R); ``"ball"`` takes every edge that meets the ball
    (≈ 1/R on a sphere once the ball spans a few edges)."""
    m = as_mesh(mesh, "mesh")
    if not radius > 0:
        raise ValueError(f"curvature radius must be positive, got {radius}")
    if neighbourhood not in ("walk", "ball"):
        raise ValueError(f"neighbourhood must be 'walk' or 'ball', got {neighbourhood!r}")
    return _curvature(_Mesh(m.vertices, m.faces), float(radius), neighbourhood)


# --------------------------------------------------------------------------------------------
# projection onto the other surface
# --------------------------------------------------------------------------------------------

def _closest_on_triangles(p, a, b, c):
    """Closest points of p on triangles (a, b, c) (row-wise) and their barycentric coordinates
    (Ericson, Real-Time Collision Detection, 5.1.5), vectorized."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    m = len(p)
    bary = np.zeros((m, 3))
    done = np.zeros(m, dtype=bool)

    def put(mask, w):
        nonlocal done
        mask = mask & ~done
        bary[mask] = w[mask] if w.ndim == 2 else w
        done |= mask

    with np.errstate(divide="ignore", invalid="ignore"):
        put((d1 <= 0) & (d2 <= 0), np.array([1.0, 0, 0]))
        put((d3 >= 0) & (d4 <= d3), np.array([0, 1.0, 0]))
        put((d6 >= 0) & (d5 <= d6), np.array([0, 0, 1.0]))
        v = d1 / (d1 - d3)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.stack([1 - v, v, 0 * v], axis=1))
        w = d2 / (d2 - d6)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.stack([1 - w, 0 * w, w], axis=1))
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        put((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), np.stack([0 * w, 1 - w, w], axis=1))
        den = va + vb + vc
        v, w = vb / den, vc / den
        inner = np.stack([1 - v - w, v, w], axis=1)
    rest = ~done
    bary[rest] = inner[rest]
    bad = ~np.all(np.isfinite(bary), axis=1)       # degenerate triangle: nearest corner
    if bad.any():
        corners = np.stack([a[bad], b[bad], c[bad]], axis=1)
        k = np.argmin(np.linalg.norm(corners - p[bad][:, None], axis=2), axis=1)
        bary[bad] = np.eye(3)[k]
    point = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    return point, bary


def _project(points: np.ndarray, mesh: _Mesh, chunk: int = 500_000):
    """Closest point on the surface of ``mesh`` for each point: (points, face, barycentric).
    Exact; among equally close faces (the same rounded distance), the lowest numbered."""
    v, f = mesh.v, mesh.f
    tri = v[f]
    centroid = tri.mean(axis=1)
    spread = np.max(np.linalg.norm(tri - centroid[:, None], axis=2), axis=1)
    # the nearest vertex bounds the distance to the surface; a face can only be closer if its
    # centroid lies within that bound plus the face's own extent. The few largest faces (above
    # twice the 99th percentile of the extent) are tried against every point instead, so one
    # huge face does not widen every search.
    bound = cKDTree(v).query(points)[0]
    limit = 2.0 * float(np.quantile(spread, 0.99))
    small = np.flatnonzero(spread <= limit)
    big = np.flatnonzero(spread > limit)
    cand = cKDTree(centroid[small]).query_ball_point(points, bound + limit + 1e-12 * (1 + bound))
    counts = np.fromiter(map(len, cand), dtype=np.int64, count=len(points))
    qi = np.r_[np.repeat(np.arange(len(points)), counts), np.repeat(np.arange(len(points)), len(big))]
    fi = np.r_[small[np.fromiter(itertools.chain.from_iterable(cand), dtype=np.int64,
                                 count=int(counts.sum()))], np.tile(big, len(points))]
    near = np.linalg.norm(points[qi] - centroid[fi], axis=1) - spread[fi] <= bound[qi] * (1 + 1e-9)
    qi, fi = qi[near], fi[near]
    dist = np.empty(len(qi))
    for s in range(0, len(qi), chunk):
        q, fc = qi[s:s + chunk], fi[s:s + chunk]
        p, _ = _closest_on_triangles(points[q], tri[fc, 0], tri[fc, 1], tri[fc, 2])
        dist[s:s + chunk] = np.einsum("ij,ij->i", p - points[q], p - points[q])
    order = np.lexsort((fi, dist, qi))
    q_sorted = qi[order]
    best = order[np.r_[True, q_sorted[1:] != q_sorted[:-1]]]    # one per point, in point order
    face = fi[best]
    point, bary = _closest_on_triangles(points, tri[face, 0], tri[face, 1], tri[face, 2])
    return point, face, bary


# --------------------------------------------------------------------------------------------
# MSDM2
# --------------------------------------------------------------------------------------------

def _mepp2_weights(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """MEPP2's interpolation weights: the areas (Heron's formula) of the three triangles that the
    point itself (not its projection) forms with the edges of the matched face, normalized; equal
    thirds when all three vanish."""
    edge = np.linalg.norm(corners[:, [2, 0, 1]] - corners[:, [1, 2, 0]], axis=2)   # opposite k
    dist = np.linalg.norm(corners - points[:, None], axis=2)
    areas = np.empty_like(edge)
    for k in range(3):
        a, b, c = edge[:, k], dist[:, (k + 1) % 3], dist[:, (k + 2) % 3]
        s = (a + b + c) / 2
        areas[:, k] = np.sqrt(np.maximum(s * (s - a) * (s - b) * (s - c), 0.0))
    total = areas.sum(axis=1, keepdims=True)
    return np.where(total > 0, areas / np.where(total > 0, total, 1.0), 1.0 / 3.0)


def _one_way(test, reference, scales: int, interpolation: str = "mepp2") -> np.ndarray:
    """The local MSDM2 map on the test mesh's vertices (test → reference)."""
    t, r = _Mesh(test.vertices, test.faces), _Mesh(reference.vertices, reference.faces)
    n = len(t.v)
    maxdim = t.maxdim
    if not maxdim > 0:
        raise ValueError("MSDM2: the test mesh has an empty bounding box")
    proj, face, bary = _project(t.v, r)
    corner = r.f[face]
    if interpolation == "mepp2":
        bary = _mepp2_weights(t.v, r.v[corner])
    total = np.zeros(n)
    for i in range(scales):
        rc = (FIRST_RADIUS + RADIUS_STEP * i) * maxdim
        k_test = _curvature(t, rc) * maxdim
        k_ref = _curvature(r, rc) * maxdim
        k_match = np.einsum("ij,ij->i", bary, k_ref[corner])
        radius = NEIGHBOURHOOD_FACTOR * rc
        (vc, vu), (ec, eu, ew, _, et, ein) = _sphere_walk(t, radius)
        out = ~ein                                   # edges leaving the sphere: crossing samples
        ec, eu, ew, et = ec[out], eu[out], ew[out], et[out]
        s_c = np.r_[vc, ec]
        p1 = np.r_[t.v[vu], t.v[eu] + et[:, None] * (t.v[ew] - t.v[eu])]
        p2 = np.r_[proj[vu], proj[eu] + et[:, None] * (proj[ew] - proj[eu])]
        k1 = np.r_[k_test[vu], (1 - et) * k_test[eu] + et * k_test[ew]]
        k2 = np.r_[k_match[vu], (1 - et) * k_match[eu] + et * k_match[ew]]
        sigma = radius / 2.0
        w1 = np.exp(-np.einsum("ij,ij->i", p1 - t.v[s_c], p1 - t.v[s_c]) / (2 * sigma * sigma))
        w2 = np.exp(-np.einsum("ij,ij->i", p2 - proj[s_c], p2 - proj[s_c]) / (2 * sigma * sigma))
        sw1 = np.bincount(s_c, weights=w1, minlength=n)
        sw2 = np.bincount(s_c, weights=w2, minlength=n)
        mu1 = np.bincount(s_c, weights=w1 * k1, minlength=n) / sw1
        mu2 = np.bincount(s_c, weights=w2 * k2, minlength=n) / sw2
        dk1, dk2 = k1 - mu1[s_c], k2 - mu2[s_c]
        sd1 = np.sqrt(np.bincount(s_c, weights=w1 * dk1 * dk1, minlength=n) / sw1)
        sd2 = np.sqrt(np.bincount(s_c, weights=w2 * dk2 * dk2, minlength=n) / sw2)
        # MEPP2 weights the covariance by the reference-side weights and normalizes it by the
        # test-side sum (msdm2.h, compute_statistics); kept for agreement, see docs/metrics.md
        cov = np.bincount(s_c, weights=w2 * dk1 * dk2, minlength=n) / sw1
        lum = np.abs(mu1 - mu2) / (np.maximum(mu1, mu2) + 1.0)
        con = np.abs(sd1 - sd2) / (np.maximum(sd1, sd2) + 1.0)
        struct = np.abs(sd1 * sd2 - cov) / (sd1 * sd2 + 1.0)
        total += (lum + con + STRUCTURE_WEIGHT * struct) / (2.0 + STRUCTURE_WEIGHT)
    return total / scales


INTERPOLATIONS = ("mepp2", "barycentric")   # the first is the default


def _check(scales, interpolation) -> int:
    if isinstance(scales, bool) or not isinstance(scales, (int, np.integer)) or scales < 1:
        raise ValueError(f"MSDM2 scales must be a positive integer, got {scales!r}")
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"MSDM2 interpolation must be one of {INTERPOLATIONS}, "
                         f"got {interpolation!r}")
    return int(scales)


def vertex_distortion(test, reference, scales: int = 3, *,
                      interpolation: str = "mepp2") -> np.ndarray:
    """The MSDM2 distortion map: one value per vertex of the test mesh, in its vertex order
    (after :func:`meshinput.as_mesh`); 0 = no difference, typically below 1.

    ``interpolation`` is how the reference curvature is read at a test vertex's projection:
    ``"mepp2"`` (default, MEPP2's numbers) weights the matched face's three corner curvatures by
    the areas of the triangles that the unprojected test vertex forms with the face's edges;
    ``"barycentric"`` uses the barycentric coordinates of the projection. Where the projection
    falls on an edge or a vertex of the reference, several faces are equally close: the matched
    face is then the lowest numbered one (MEPP2 takes whichever its AABB tree returns, see
    docs/metrics.md); barycentric coordinates give the same value on every such face.
    """
    scales = _check(scales, interpolation)
    return _one_way(as_mesh(test, "test mesh"), as_mesh(reference, "reference mesh"), scales,
                    interpolation)


def _pool(local: np.ndarray) -> float:
    return float(np.mean(local ** MINKOWSKI) ** (1.0 / MINKOWSKI))


def msdm2(test, reference, direction: str = "symmetric", scales: int = 3, *,
          interpolation: str = "mepp2") -> float:
    """Global MSDM2 (Lavoué 2011) of a test mesh against a reference, as MEPP2 computes it.

    Differences of local curvature statistics over spherical neighbourhoods at ``scales``
    radii, each vertex matched to the other mesh by projection, pooled by the Minkowski mean of
    order 3 (docs/metrics.md, MSDM2).

    Parameters
    ----------
    test, reference : trimesh.Trimesh or (vertices, faces)
        The mesh to score and its reference; any connectivity.
    direction : {"symmetric", "test_to_reference", "reference_to_test"}
        ``"test_to_reference"`` is MEPP2's one-way value (the map on the test mesh, radii from
        the test mesh's bounding box); ``"reference_to_test"`` swaps the roles;
        ``"symmetric"`` (as MEPP2's viewer plugin by default) is the mean of the two.
    scales : int
        How many scales: curvature radii r_i = (0.002 + 0.001 i) × the largest bounding-box
        side, statistics over spheres of radius 5 r_i, i = 0 .. scales − 1.
    interpolation : {"mepp2", "barycentric"}
        How curvature is read at a projected point: MEPP2's (the default), or barycentric.

    Returns
    -------
    float
        ≥ 0, unitless; 0 = identical, typically below 1.

    Raises
    ------
    ValueError
        An unknown ``direction`` or ``interpolation``, or fewer than one scale.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.msdm2 import msdm2
    >>> round(msdm2(test, reference), 4)
    0.2735
    >>> round(msdm2(reference, reference), 12)
    0.0
    """
    if direction not in DIRECTIONS:
        raise ValueError(f"MSDM2 direction must be one of {DIRECTIONS}, got {direction!r}")
    scales = _check(scales, interpolation)
    test = as_mesh(test, "test mesh")
    reference = as_mesh(reference, "reference mesh")
    values = []
    if direction in ("symmetric", "test_to_reference"):
        values.append(_pool(_one_way(test, reference, scales, interpolation)))
    if direction in ("symmetric", "reference_to_test"):
        values.append(_pool(_one_way(reference, test, scales, interpolation)))
    return float(np.mean(values))
