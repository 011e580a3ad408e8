"""Shape metrics (SPEC §4, §5): (test mesh, reference mesh) in, number out."""
from .registry import METRICS, Metric, MetricUnavailable, UnknownMetric, get  # noqa: E402,F401
