"""fusionlab's conformance kit: checks every estimator, constraint and source must pass.

Estimators (:mod:`fusionlab.testing.estimator_checks`): run all applicable checks
with :func:`check_estimator`, or one pytest test per check with
:func:`parametrize_with_checks`. Joint-constraint methods
(:mod:`fusionlab.testing.constraint_checks`): :func:`check_constraint` and
:func:`parametrize_constraint_checks`. Sources (:mod:`fusionlab.testing.source_checks`):
:func:`check_source`. The exact synthetic signals the checks use are in
:mod:`fusionlab.testing.signals` and :mod:`fusionlab.testing.chain_signals`. pytest
is imported only by the ``parametrize_*`` functions.
"""

from .constraint_checks import (
    CONSTRAINT_CHECK_NAMES,
    CONSTRAINT_CHECKS,
    ConstraintTags,
    check_constraint,
    check_constraint_batch_equals_online,
    check_constraint_corrects_heading,
    check_constraint_heading_invariance,
    check_constraint_inputs_not_mutated,
    check_constraint_invalid_input,
    check_constraint_output,
    check_constraint_reset_reproducible,
    get_constraint_tags,
    parametrize_constraint_checks,
)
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
    "CONSTRAINT_CHECKS",
    "CONSTRAINT_CHECK_NAMES",
    "ConstraintTags",
    "check_constraint",
    "check_constraint_batch_equals_online",
    "check_constraint_corrects_heading",
    "check_constraint_heading_invariance",
    "check_constraint_inputs_not_mutated",
    "check_constraint_invalid_input",
    "check_constraint_output",
    "check_constraint_reset_reproducible",
    "get_constraint_tags",
    "parametrize_constraint_checks",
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
