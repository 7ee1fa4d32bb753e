"""fusionlab's conformance kit: checks every estimator and source must pass.

Estimators (:mod:`fusionlab.testing.estimator_checks`): run all applicable checks
with :func:`check_estimator`, or one pytest test per check with
:func:`parametrize_with_checks`. Sources (:mod:`fusionlab.testing.source_checks`):
:func:`check_source`. The exact synthetic signals the checks use are in
:mod:`fusionlab.testing.signals`. pytest is imported only by
:func:`parametrize_with_checks`.
"""

from .estimator_checks import (
    ALL_CHECKS,
    CHECK_NAMES,
    KNOWN_TAGS,
    CheckResult,
    ConformanceReport,
    EstimatorTags,
    applicable_checks,
    check_batch_equals_online,
    check_estimator,
    check_gravity_sign,
    check_inputs_not_mutated,
    check_invalid_input,
    check_level_at_rest,
    check_north_on_y,
    check_output_format,
    check_reset_reproducible,
    check_rotation_sign,
    get_tags,
    parametrize_with_checks,
)
from .registration import check_plugin_registration
from .source_checks import (
    SOURCE_CHECKS,
    check_source,
    check_source_count,
    check_source_reproducible,
    check_source_shapes,
    check_source_timestamps,
    check_source_units,
)

__all__ = [
    "check_plugin_registration",
    "ALL_CHECKS",
    "CHECK_NAMES",
    "KNOWN_TAGS",
    "SOURCE_CHECKS",
    "CheckResult",
    "ConformanceReport",
    "EstimatorTags",
    "applicable_checks",
    "check_batch_equals_online",
    "check_estimator",
    "check_gravity_sign",
    "check_inputs_not_mutated",
    "check_invalid_input",
    "check_level_at_rest",
    "check_north_on_y",
    "check_output_format",
    "check_reset_reproducible",
    "check_rotation_sign",
    "check_source",
    "check_source_count",
    "check_source_reproducible",
    "check_source_shapes",
    "check_source_timestamps",
    "check_source_units",
    "get_tags",
    "parametrize_with_checks",
]
