"""On-disk cache of mesh spectra (λ, F) — never eigenvectors (docs/saucd.md §10).

Entry: ``{cache_dir}/{key}.npz`` with arrays ``eigenvalues`` and ``amplitudes`` and the scalars
``faces_dropped`` and ``min_face_area_ratio`` of its ``Conditioning``; ``key`` is the
sha256 of a version tag, the operator, the convention (``saucd`` or ``authors``), the array shapes, the vertex bytes (float64, C order) and
the face bytes (int64, C order). Entries are written atomically (temporary file + rename), so a
reader never sees half a file, with the mode a plain ``open()`` gives (0666 & ~umask) so a
shared cache folder stays readable; an unreadable or inconsistent entry is recomputed and replaced.
A folder that cannot be written (a full disk) is skipped with one logged warning.
"""

from __future__ import annotations

import hashlib
import logging
import os
import secrets
from collections import OrderedDict
from pathlib import Path

import numpy as np

from .meshdata import mesh_arrays, mesh_digest
from .spectrum import Conditioning, Spectrum, check_kind, check_size, compute_spectrum

CACHE_ENV = "SHAPE_GRADING_CACHE"
# Bump when the spectrum definition or engine changes in a way that alters stored values.
CACHE_VERSION = "saucd-spectrum-v7"   # v7: tridiagonal eigenproblem by implicit QL (metrics.tridiagonal)
_MEMORY_ENTRIES = 256
_UNWRITABLE: set = set()   # cache folders already reported as unwritable
log = logging.getLogger(__name__)


def spectrum_key(vertices: np.ndarray, faces: np.ndarray, operator: str,
                 convention: str = "saucd") -> str:
    """Hex sha256 identifying (cache version, operator, convention, mesh content)."""
    digest = hashlib.sha256(f"{CACHE_VERSION}\0{operator}\0{convention}\0".encode())
    digest.update(mesh_digest((vertices, faces)))
    return digest.hexdigest()


class SpectrumCache:
    """Spectra of meshes, kept in memory and (if ``cache_dir`` is not None) on disk.

    Counters: ``hits`` (served from memory or disk), ``misses`` (computed), ``corrupt`` (disk
    entries found unreadable or inconsistent, then recomputed and replaced; also counted as misses).
    """

    def __init__(self, cache_dir=None):
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.hits = 0
        self.misses = 0
        self.corrupt = 0
        self._memory: OrderedDict[str, Spectrum] = OrderedDict()
        self.blocks = None if cache_dir is None else BlockStore(self.cache_dir / "blocks")

    def path_for(self, key: str) -> Path:
        """The cache file of the spectrum with key ``key``."""
        return self.cache_dir / f"{key}.npz"

    def get_or_compute(self, mesh, operator: str = "cotan", max_vertices: int | None = None,
                       convention: str = "saucd") -> Spectrum:
        """The spectrum of ``mesh`` for ``operator`` and ``convention``, computed at most once
        per content."""
        check_kind(operator, convention)
        vertices, faces = mesh_arrays(mesh)
        check_size(len(vertices), max_vertices)
        key = spectrum_key(vertices, faces, operator, convention)
        found = self._memory.get(key)
        if found is None and self.cache_dir is not None:
            found = self._load(key, len(vertices), convention)
        if found is not None:
            self.hits += 1
        else:
            self.misses += 1
            found = compute_spectrum((vertices, faces), operator, max_vertices, convention,
                                     self.blocks)
            if self.cache_dir is not None:
                self._store(key, found)
        self._remember(key, found)
        return found

    def _remember(self, key: str, value: Spectrum) -> None:
        self._memory[key] = value
        self._memory.move_to_end(key)
        while len(self._memory) > _MEMORY_ENTRIES:
            self._memory.popitem(last=False)

    def _load(self, key: str, n_vertices: int, convention: str) -> Spectrum | None:
        """The stored spectrum, or None if absent; a bad entry counts as corrupt."""
        try:
            stored = _read_npz(self.path_for(key), _ENTRY_ARRAYS)
            if stored is None:
                return None
            eigenvalues, amplitudes = stored["eigenvalues"], stored["amplitudes"]
            _validate(eigenvalues, amplitudes, n_vertices, convention)
        except Exception:  # noqa: BLE001 - any unreadable or inconsistent file is recomputed
            self.corrupt += 1
            return None
        conditioning = Conditioning.of(int(stored["faces_dropped"]),
                                       float(stored["min_face_area_ratio"]), eigenvalues)
        return Spectrum(eigenvalues, amplitudes, conditioning, convention)

    def _store(self, key: str, value: Spectrum) -> None:
        c = value.conditioning
        _write_npz(self.path_for(key), {
            "eigenvalues": value.eigenvalues, "amplitudes": value.amplitudes,
            "faces_dropped": c.faces_dropped, "min_face_area_ratio": c.min_face_area_ratio})


class BlockStore:
    """Solved connected blocks of spectra (metrics.spectrum.compute_spectrum's ``blocks``), one
    ``{folder}/{key}.npz`` each with ``eigenvalues`` (N) and ``projections`` (N, k): a block
    met again — the reference surface inside a mesh that adds floating spheres to it — is read,
    not solved. The key (sha256 of the version tag and the block's matrix, coordinates and
    solver path) is given by the engine; an unreadable entry is solved again and replaced."""

    def __init__(self, folder):
        self.folder = Path(folder)

    def _path(self, key: str) -> Path:
        return self.folder / f"{_block_digest(key)}.npz"

    def get(self, key: str):
        """(eigenvalues, projections) of the stored block ``key``, or None when absent or
        unreadable."""
        try:
            stored = _read_npz(self._path(key), ("eigenvalues", "projections"))
        except Exception:  # noqa: BLE001 - any unreadable file is solved again
            return None
        if stored is None:
            return None
        eigenvalues, projections = stored["eigenvalues"], np.asfortranarray(stored["projections"])
        if (eigenvalues.ndim != 1 or projections.shape[:1] != eigenvalues.shape
                or not (np.isfinite(eigenvalues).all() and np.isfinite(projections).all())):
            return None
        return eigenvalues, projections

    def put(self, key: str, eigenvalues: np.ndarray, projections: np.ndarray) -> None:
        # no fsync: a torn entry fails to load and is solved again
        """Store a solved block's eigenvalues and projections under ``key`` (not synced: a torn
        entry is solved again)."""
        _write_npz(self._path(key), {"eigenvalues": eigenvalues, "projections": projections},
                   durable=False)


def _block_digest(key: str) -> str:
    return hashlib.sha256(f"{CACHE_VERSION}\0{key}".encode()).hexdigest()


_ENTRY_ARRAYS = ("eigenvalues", "amplitudes", "faces_dropped", "min_face_area_ratio")


def _read_npz(path: Path, names) -> dict | None:
    """The float64 arrays ``names`` of the entry at ``path``, or None if there is none; raises
    on an unreadable file or a missing array (the twin of :func:`_write_npz`)."""
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as stored:
        return {name: np.array(stored[name], dtype=np.float64) for name in names}


def _write_npz(path: Path, arrays: dict, durable: bool = True) -> None:
    """Write arrays to ``path`` atomically (a temporary file in the same folder, then rename),
    with fsync first when ``durable``; a folder that cannot be written is logged and skipped."""
    temporary = path.parent / f".{path.stem}.{secrets.token_hex(8)}.tmp"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask applies
    except OSError as exc:  # a cache that cannot be written (full disk): compute without it
        _warn_unwritable(path.parent, exc)
        return
    try:
        with os.fdopen(handle, "wb") as stream:
            np.savez(stream, **arrays)
            if durable:
                stream.flush()
                os.fsync(stream.fileno())
        os.replace(temporary, path)
    except OSError as exc:
        temporary.unlink(missing_ok=True)
        _warn_unwritable(path.parent, exc)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def _warn_unwritable(folder: Path, exc: OSError) -> None:
    """Log once per folder that the cache cannot be written there (the values are still exact)."""
    if folder not in _UNWRITABLE:
        _UNWRITABLE.add(folder)
        log.warning("spectrum cache %s not written (%s); spectra are computed without it",
                    folder, exc.strerror or exc)


def _validate(eigenvalues: np.ndarray, amplitudes: np.ndarray, n_vertices: int,
              convention: str) -> None:
    """Raise ValueError unless the arrays form a plausible spectrum of n_vertices vertices."""
    if eigenvalues.shape != (n_vertices,) or amplitudes.shape != (n_vertices,):
        raise ValueError("wrong length")
    if not (np.isfinite(eigenvalues).all() and np.isfinite(amplitudes).all()):
        raise ValueError("non-finite values")
    negative = convention == "saucd" and (eigenvalues < 0).any()    # the authors' are ≤ 0
    if negative or (amplitudes < 0).any() or (np.diff(eigenvalues) < 0).any():
        raise ValueError("negative or unsorted values")


_SHARED: dict[Path, SpectrumCache] = {}


def shared_cache(cache_dir=None) -> SpectrumCache | None:
    """The process-wide SpectrumCache for ``cache_dir`` (else env SHAPE_GRADING_CACHE), or None
    when neither is set — so repeated ``spectrum()`` calls share memory entries and counters."""
    if cache_dir is None:
        cache_dir = os.environ.get(CACHE_ENV) or None
    if cache_dir is None:
        return None
    folder = Path(cache_dir).resolve()
    if folder not in _SHARED:
        _SHARED[folder] = SpectrumCache(folder)
    return _SHARED[folder]


def spectrum(mesh, operator: str = "cotan", cache_dir=None, max_vertices: int | None = None,
             convention: str = "saucd") -> Spectrum:
    """The spectrum of a mesh's Laplacian (docs/saucd.md §4), through the on-disk cache when one
    is configured.

    All N eigenvalues and the amplitudes F_k = ‖u_kᵀ X‖ of the coordinates X on each
    eigenvector, by a dense LAPACK reduction that never forms the N×N eigenvectors; a mesh of
    several connected components is solved block by block.

    Parameters
    ----------
    mesh : trimesh.Trimesh or (vertices, faces)
        The mesh.
    operator : {"cotan", "topology"}
        The revised cotan Laplacian or the graph Laplacian D − A (the authors' convention: their
        operators).
    cache_dir : str or path, optional
        Cache folder; default: the environment variable ``SHAPE_GRADING_CACHE``, else no cache.
    max_vertices : int, optional
        Vertex limit; default: ``SHAPE_GRADING_MAX_VERTICES``, else 20,000.
    convention : {"saucd", "authors"}
        The paper's definition or the authors' published code.

    Returns
    -------
    metrics.Spectrum
        ``eigenvalues`` ascending (1/units² for cotan, dimensionless for topology),
        ``amplitudes`` one per eigenvalue, ``conditioning`` (faces dropped, smallest face-area
        ratio, eigenvalue ratio, a warning where the spectrum looks ill-conditioned).

    Raises
    ------
    metrics.MeshTooLarge
        Above the vertex limit.
    ValueError
        An unknown operator or convention.

    Examples
    --------
    >>> import trimesh, metrics
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)
    >>> s = metrics.spectrum(sphere)
    >>> len(s.eigenvalues), s.convention, bool(abs(s.eigenvalues[0]) < 1e-9)
    (162, 'saucd', True)
    >>> round(float(s.eigenvalues[1]), 4)        # the unit sphere's first non-zero: l(l + 1) = 2
    1.9973
    >>> s.conditioning.faces_dropped, s.conditioning.warning
    (0, '')
    """
    cache = shared_cache(cache_dir)
    if cache is None:
        return compute_spectrum(mesh, operator, max_vertices, convention)
    return cache.get_or_compute(mesh, operator, max_vertices, convention)
