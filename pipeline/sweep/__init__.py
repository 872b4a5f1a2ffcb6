"""Design sweeps: variants of a scene run as one task graph, shared stages computed once."""

# One module per job; each imports only the modules above it here.
from .spec import SweepSpec, Variant, load_sweep, make_spec, parse_assignment, parse_values, scene_toml
from .fronts import pareto_front, variant_failures
from .tasks import StageResult, SweepResult
from .outputs import METRIC_COLUMNS, write_summary
from .cluster import start_local_cluster
from .execute import run_sweep

__all__ = [
    "Variant",
    "SweepSpec",
    "SweepResult",
    "StageResult",
    "parse_values",
    "parse_assignment",
    "make_spec",
    "load_sweep",
    "variant_failures",
    "pareto_front",
    "run_sweep",
    "write_summary",
    "scene_toml",
    "start_local_cluster",
    "METRIC_COLUMNS",
]
