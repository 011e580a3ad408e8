"""Shape metrics (SPEC §4, §5): (test mesh, reference mesh) in, number out."""
from .laplacian import laplacian  # noqa: F401
from .saucd import knot_masses, saucd, saucd_from_spectra  # noqa: F401
from .spectrum import Conditioning, MeshTooLarge, Spectrum, spectrum  # noqa: F401
from .spectrum_cache import SpectrumCache  # noqa: F401
from .weights import KNOTS, WeightsError, load_weights, validate_weights, weights_document  # noqa: F401
from .registry import METRICS, Metric, MetricUnavailable, UnknownMetric, get  # noqa: E402,F401
