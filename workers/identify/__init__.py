"""identify: a robot's exact configuration from its recording, with no trained model.

The public API: `identify()` runs every stage on one robot's trials (`Trial`), optionally
with a classifier's `Prior`, and returns its `Identification`, from which the API's
response and an identify job's results row (`results_schema`) are derived, and what its
certificate read (`leg_clearance` of the answer and its `runner_up`) is drawn. The modules
and what each owns are mapped in docs/architecture.md.
"""

from morphid.workers.identify.answer import Identification, results_schema
from morphid.workers.identify.evidence import leg_clearance, runner_up
from morphid.workers.identify.pipeline import check_trials, identify
from morphid.workers.identify.prior import Prior
from morphid.workers.identify.recording import Trial

__all__ = [
    "Identification",
    "Prior",
    "Trial",
    "check_trials",
    "identify",
    "leg_clearance",
    "results_schema",
    "runner_up",
]
