"""SAUCD as a differentiable PyTorch training loss (seed §7; docs/saucd.md with the topology operator).

Imported only on request (``from metrics.torch import SAUCDLoss``; needs ``shape-grading[torch]``).
With the topology Laplacian L = D − A the eigenbasis depends only on the connectivity, so it is
computed once per ``faces`` and the loss is differentiable in the vertex positions: the amplitudes
F_k = ‖u_kᵀX‖, the normalization a = ∫F dλ and the interpolation weights on the merged grid carry
the gradient; the merged-grid order is computed with numpy (metrics.saucd) from detached values.
See docs/training-loss.md for where the loss is not differentiable and what the gradient is there.

Also here: differentiable surface samples and a Chamfer loss, the usual companion term (and the
reference point of benchmarks/bench_loss.py).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import torch
from torch import nn

from .laplacian import laplacian
from .saucd import grid_brackets, kept_count, merged_order, pruned
from .spectrum import check_size, compute_spectrum, eigenspace_clusters
from .weights import KNOTS, N_KNOTS, validate_weights

REDUCTIONS = ("mean", "sum", "none")
_DISTANCES_PER_CHUNK = 1 << 22       # chamfer_distance's nearest-neighbour search, per cdist call


def topology_eigenbasis(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """All eigenpairs of the topology Laplacian D − A (metrics.laplacian) of ``faces``:
    eigenvalues ascending, round-off negatives clipped to 0 (N,), orthonormal eigenvectors as
    columns (N, N), float64. Dense LAPACK (divide and conquer): O(N³) time, O(N²) memory."""
    matrix = laplacian((np.zeros((n_vertices, 3)), faces), "topology").toarray()
    eigenvalues, eigenvectors = scipy.linalg.eigh(matrix, driver="evd")
    return np.maximum(eigenvalues, 0.0), eigenvectors


class SAUCDLoss(nn.Module):
    """SAUCD (docs/saucd.md, topology operator) between predicted and reference vertices, differentiable
    in the predicted vertices.

    ``faces``: (M, 3) integer vertex indices of the predicted meshes; every vertex 0..N−1 with
    N = max(faces) + 1 must be used by a face. Its eigenbasis is computed once (buffers
    ``eigenvalues`` (N,), ``eigenvectors`` (N, N), ``clusters`` (N,)); move the module with
    ``.to(device, dtype)`` once, otherwise every call copies the N×N basis to the input's device
    and dtype.
    ``reference_vertices``: optional (N_ref, 3) reference stored at construction (its spectrum is
    fixed); it shares ``faces`` unless ``reference_faces`` gives its own connectivity.
    ``operator``: only ``"topology"`` (the cotan eigenbasis changes with every vertex move).
    ``weights``: optional 20 non-negative knot weights (docs/saucd.md §8, human-adjusted SAUCD).
    ``reduction``: ``"mean"`` | ``"sum"`` | ``"none"`` over the batch.

    ``forward(vertices, reference_vertices=None)``: ``vertices`` (B, N, 3) or (N, 3), float32 or
    float64, any device; ``reference_vertices`` (B, N, 3) or (N, 3) with the connectivity
    ``faces`` (only when no reference with its own connectivity is stored), else the stored
    reference is used. Returns SAUCD (dimensionless, in [0, 2] up to the end sliver of docs/saucd.md):
    a scalar, or (B,) with ``reduction="none"``, or a scalar for unbatched input.
    """

    def __init__(self, faces, reference_vertices=None, operator: str = "topology",
                 reference_faces=None, weights=None, reduction: str = "mean"):
        super().__init__()
        if operator != "topology":
            raise ValueError(f"operator {operator!r} is not available as a loss: only 'topology' has an "
                             "eigenbasis that does not change with the vertex positions")
        if reduction not in REDUCTIONS:
            raise ValueError(f"unknown reduction {reduction!r}; expected one of {REDUCTIONS}")
        self.reduction = reduction
        faces = _faces_array(faces, "faces")
        n = int(faces.max()) + 1
        _check_all_used(faces, n, "faces")
        check_size(n)
        eigenvalues, eigenvectors = topology_eigenbasis(faces, n)
        clusters = eigenspace_clusters(eigenvalues)
        self.n_vertices = n
        self.kept = kept_count(n)                                # docs/saucd.md §5 pruning
        # Buffers follow .to(); none is persistent: all are derived from the constructor's
        # arguments, and a model that holds this loss should not save an N×N basis.
        buffers = {"eigenvalues": torch.from_numpy(eigenvalues), "eigenvectors": torch.from_numpy(eigenvectors),
                   "clusters": torch.from_numpy(clusters),
                   "cluster_sizes": torch.from_numpy(np.bincount(clusters).astype(np.float64)),
                   "weights": None if weights is None else torch.from_numpy(validate_weights(weights)),
                   "reference_eigenvalues": None,                # pruned λ of the stored reference
                   "reference_amplitudes": None}                 # pruned F of the stored reference
        for name, value in buffers.items():
            self.register_buffer(name, value, persistent=False)
        self.own_connectivity = reference_faces is not None
        if self.own_connectivity:
            if reference_vertices is None:
                raise ValueError("reference_faces needs reference_vertices")
            reference = compute_spectrum((_vertices_array(reference_vertices), _faces_array(
                reference_faces, "reference_faces")), "topology")
            lam, amp = pruned(reference)
        elif reference_vertices is not None:
            reference = torch.as_tensor(_vertices_array(reference_vertices))[None]
            self._check_vertices(reference, "reference_vertices")
            lam, amp = self.eigenvalues[:self.kept], self._amplitudes(reference)[0]
        if reference_vertices is not None:
            self.reference_eigenvalues = torch.tensor(np.asarray(lam, dtype=np.float64))
            self.reference_amplitudes = torch.tensor(np.asarray(amp, dtype=np.float64))

    def forward(self, vertices: torch.Tensor, reference_vertices: torch.Tensor | None = None) -> torch.Tensor:
        """SAUCD of ``vertices`` (B, N, 3) or (N, 3) against ``reference_vertices`` (or the
        reference given to the constructor): a scalar for unbatched input, else the batch's
        values reduced by ``reduction`` (``"none"``: one per item)."""
        if not isinstance(vertices, torch.Tensor):
            raise ValueError(f"vertices must be a torch.Tensor, got {type(vertices).__name__}")
        unbatched = vertices.dim() == 2
        vertices = vertices[None] if unbatched else vertices
        self._check_vertices(vertices, "vertices")
        lam = self.eigenvalues[:self.kept].to(vertices)
        amp = self._amplitudes(vertices)
        if reference_vertices is not None:
            if self.own_connectivity:
                raise ValueError("this loss stores a reference with its own connectivity (reference_faces); "
                                 "forward takes no reference_vertices")
            reference = torch.as_tensor(reference_vertices).to(vertices)
            reference = reference[None] if reference.dim() == 2 else reference
            self._check_vertices(reference, "reference_vertices")
            if len(reference) not in (1, len(vertices)):
                raise ValueError(f"reference batch {len(reference)} does not match vertices batch {len(vertices)}")
            lam_ref, amp_ref = lam, self._amplitudes(reference)
        elif self.reference_amplitudes is not None:
            lam_ref = self.reference_eigenvalues.to(vertices)
            amp_ref = self.reference_amplitudes.to(vertices)[None]
        else:
            raise ValueError("no reference: pass reference_vertices to forward or to the constructor")
        batch = len(vertices)
        scores = _saucd(lam.expand(batch, -1), amp, lam_ref.expand(batch, -1), amp_ref.expand(batch, -1),
                        None if self.weights is None else self.weights.to(vertices))
        if unbatched:
            return scores[0]
        return scores if self.reduction == "none" else getattr(scores, self.reduction)()

    def _check_vertices(self, vertices: torch.Tensor, name: str) -> None:
        if vertices.dim() != 3 or vertices.shape[-1] != 3 or len(vertices) == 0:
            raise ValueError(f"{name} must have shape (B, N, 3) with B ≥ 1 or (N, 3), got {tuple(vertices.shape)}")
        if vertices.shape[1] != self.n_vertices:
            raise ValueError(f"{name} have {vertices.shape[1]} vertices but the faces index "
                             f"{self.n_vertices} (vertices 0..{self.n_vertices - 1})")
        if not vertices.is_floating_point():
            raise ValueError(f"{name} must be a floating-point tensor, got {vertices.dtype}")

    def _amplitudes(self, vertices: torch.Tensor) -> torch.Tensor:
        """Pruned amplitudes (B, K) of (B, N, 3) vertices: F_k = ‖u_kᵀX‖ with X centred, each member
        of a degenerate eigenspace (metrics.spectrum.eigenspace_clusters) set to the cluster's RMS."""
        batch, n, _ = vertices.shape
        centred = vertices - vertices.mean(dim=1, keepdim=True)
        basis = self.eigenvectors.to(vertices)
        projections = basis.T @ centred.transpose(0, 1).reshape(n, 3 * batch)      # (N, 3B), one GEMM
        energy = projections.reshape(n, batch, 3).square().sum(dim=2).T             # (B, N)
        clusters = self.clusters.to(vertices.device)
        cluster_energy = energy.new_zeros(batch, len(self.cluster_sizes)).index_add_(1, clusters, energy)
        mean_energy = (cluster_energy / self.cluster_sizes.to(vertices))[:, clusters]
        return _sqrt(mean_energy[:, :self.kept])


def _sqrt(values: torch.Tensor) -> torch.Tensor:
    """√x with gradient 0 (not ∞) at x = 0."""
    positive = values > 0
    return torch.where(positive, torch.sqrt(torch.where(positive, values, 1.0)), 0.0)


def _saucd(lam_t, amp_t, lam_r, amp_r, weights):
    """SAUCD per batch row of pruned spectra (B, K_t), (B, K_r) (docs/saucd.md §6–4.8)."""
    lam_t, amp_t = _normalized(lam_t, amp_t)
    lam_r, amp_r = _normalized(lam_r, amp_r)
    order, bracket_t, tied_t, bracket_r, tied_r = _grid_indices(lam_t, lam_r)
    grid = torch.cat([lam_t, lam_r], dim=1).gather(1, order)
    difference = _polyline_at(grid, lam_t, amp_t, bracket_t, tied_t) - _polyline_at(grid, lam_r, amp_r, bracket_r, tied_r)
    areas = segment_areas(grid, difference)
    if weights is not None:
        areas = areas * knot_weights(grid[:, 1:], weights)
    return areas.sum(dim=1)


def _normalized(eigenvalues, amplitudes):
    """(λ/a², a·F) with a = ∫F dλ per row (trapezoid), as metrics.saucd.normalized."""
    area = torch.trapezoid(amplitudes, eigenvalues, dim=1)[:, None]
    if not bool(torch.all(torch.isfinite(area) & (area > 0))):
        raise ValueError(f"spectrum has no area (a = {area.min().item()}); is the mesh degenerate?")
    return eigenvalues / area**2, amplitudes * area


def _grid_indices(lam_t: torch.Tensor, lam_r: torch.Tensor):
    """Merged-grid order and the brackets of both spectra (metrics.saucd.merged_order,
    grid_brackets) from detached values, one batch row at a time, as index tensors (B, G)."""
    rows = []
    for t, r in zip(lam_t.detach().cpu().numpy(), lam_r.detach().cpu().numpy()):
        order, occurrence = merged_order(t, r)
        grid = np.concatenate([t, r])[order]
        rows.append((order, *grid_brackets(grid, occurrence, t), *grid_brackets(grid, occurrence, r)))
    return tuple(torch.from_numpy(np.stack(column)).to(lam_t.device) for column in zip(*rows))


def _polyline_at(grid, eigenvalues, amplitudes, bracket, tied):
    """A spectrum's polyline on the grid (B, G): its own value where tied, linear interpolation
    between points bracket and bracket + 1 (np.interp's formula), 0 outside its range."""
    last = eigenvalues.shape[1] - 1
    inside = ~tied & (bracket >= 0) & (bracket < last)
    low, high = bracket.clamp(0, last), (bracket + 1).clamp(0, last)
    lam_low, amp_low = eigenvalues.gather(1, low), amplitudes.gather(1, low)
    width = torch.where(inside, eigenvalues.gather(1, high) - lam_low, 1.0)
    slope = (amplitudes.gather(1, high) - amp_low) / width
    between = torch.where(inside, slope * (grid - lam_low) + amp_low, 0.0)
    return torch.where(tied, amp_low, between)


def segment_areas(grid: torch.Tensor, difference: torch.Tensor) -> torch.Tensor:
    """Exact area of |H| over each grid segment (docs/saucd.md §7), torch twin of
    metrics.saucd.segment_areas on the last dimension; gradient-safe where H changes sign."""
    width = grid[..., 1:] - grid[..., :-1]
    left, right = difference[..., :-1], difference[..., 1:]
    same_sign = left * right >= 0
    trapezoid = 0.5 * (left + right).abs() * width
    jump = torch.where(same_sign, 1.0, (right - left).abs())
    return torch.where(same_sign, trapezoid, (left**2 + right**2) / (2 * jump) * width)


def knot_weights(frequencies: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """w(λ') at normalized frequencies (docs/saucd.md §8): linear between the 20 knots, w_0 below 0 and
    w_19 beyond 0.05, the same hat functions as metrics.saucd.knot_masses."""
    step = float(KNOTS[1] - KNOTS[0])
    position = frequencies.clamp(float(KNOTS[0]), float(KNOTS[-1])) / step       # knot units, 0..19
    lower = position.detach().floor().long().clamp(max=N_KNOTS - 2)
    upper_share = position - lower
    return weights[lower] * (1 - upper_share) + weights[lower + 1] * upper_share


def surface_samples(vertices: torch.Tensor, faces, count: int, generator: torch.Generator | None = None):
    """``count`` points on the surface (..., count, 3), differentiable in ``vertices`` (..., N, 3):
    faces drawn with probability ∝ area (detached, from the first mesh of a batch), uniform
    barycentric coordinates. The same ``generator`` state gives the same faces and coordinates."""
    faces = torch.as_tensor(_faces_array(faces, "faces"), device=vertices.device)
    corners = vertices[..., faces, :]                                             # (..., M, 3, 3)
    first = corners.reshape(-1, *corners.shape[-3:])[0].detach()
    areas = torch.linalg.cross(first[:, 1] - first[:, 0], first[:, 2] - first[:, 0]).norm(dim=-1)
    chosen = torch.multinomial(areas.cpu().double(), count, replacement=True, generator=generator)
    u, v = torch.rand(2, count, 1, dtype=torch.float64, generator=generator)
    flip = u + v > 1                                                              # fold into the triangle
    u, v = torch.where(flip, 1 - u, u), torch.where(flip, 1 - v, v)
    bary = torch.cat([1 - u - v, u, v], dim=1).to(vertices)                      # (count, 3)
    return torch.einsum("...kcx,kc->...kx", corners[..., chosen.to(vertices.device), :, :], bary)


def chamfer_distance(points: torch.Tensor, reference_points: torch.Tensor, chunk: int | None = None) -> torch.Tensor:
    """mean squared nearest-neighbour distance points→reference plus reference→points (docs/metrics.md's
    ``chamfer`` before the division by D²), per batch row: (B, P, 3), (B or 1, Q, 3) → (B,).

    Nearest neighbours are found without gradient in chunks of ``chunk`` points
    (default: about 4M distances at a time); the squared distances to them are then
    differentiable (the gradient of the min almost everywhere)."""
    if points.dim() == 2:
        return chamfer_distance(points[None], reference_points[None] if reference_points.dim() == 2
                                else reference_points, chunk)[0]
    reference_points = reference_points.expand(len(points), -1, -1)
    return (_nearest_squared(points, reference_points, chunk).mean(dim=1)
            + _nearest_squared(reference_points, points, chunk).mean(dim=1))


def _nearest_squared(source: torch.Tensor, target: torch.Tensor, chunk: int | None) -> torch.Tensor:
    """|s − nearest t|² for every source point (B, P). The search ranks |t|² − 2 s·t (one batched
    GEMM per chunk, coordinates centred on the target's mean to limit cancellation)."""
    chunk = chunk or max(1, _DISTANCES_PER_CHUNK // (len(target) * target.shape[1]))
    with torch.no_grad():
        centre = target.mean(dim=1, keepdim=True)
        s, t = source - centre, target - centre
        t_norms = t.square().sum(dim=2)[:, None, :]
        nearest = torch.cat([torch.baddbmm(t_norms, s[:, i:i + chunk], t.transpose(1, 2), alpha=-2)
                             .min(dim=2).indices for i in range(0, s.shape[1], chunk)], dim=1)
    matched = target.gather(1, nearest[..., None].expand(-1, -1, 3))
    return (source - matched).square().sum(dim=2)


def _faces_array(faces, name: str) -> np.ndarray:
    if isinstance(faces, torch.Tensor):
        faces = faces.detach().cpu().numpy()
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise ValueError(f"{name} must have shape (M, 3) with M ≥ 1, got {faces.shape}")
    if not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"{name} must be integer vertex indices, got {faces.dtype}")
    if faces.min() < 0:
        raise ValueError(f"{name} contain a negative vertex index")
    return faces.astype(np.int64)


def _check_all_used(faces: np.ndarray, n: int, name: str) -> None:
    unused = n - len(np.unique(faces))
    if unused:
        raise ValueError(f"{name} leave {unused} of the vertices 0..{n - 1} unused; drop unreferenced "
                         "vertices first (docs/compare.md (Mesh input))")


def _vertices_array(vertices) -> np.ndarray:
    if isinstance(vertices, torch.Tensor):
        vertices = vertices.detach().cpu().numpy()
    vertices = np.asarray(vertices, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"reference_vertices must have shape (N, 3), got {vertices.shape}")
    return vertices
