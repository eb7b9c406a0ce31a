"""The configuration layer: every key of a scenario file declared once, and what reads it.

A ``Field`` declares one key (dotted key, default, check, unit, meaning, the writer's comment);
the validator (``scenario_file.validate``), the reference defaults (``scenario.DEFAULTS``), the
writer's comments (``scenario_file.dump_config``) and the reference page
(``scenario_reference``) are all derived from the fields. Path, controller and disturbance
kinds are registered once with their own fields and builder (``PATH_KINDS``,
``CONTROLLER_KINDS``, ``DISTURBANCE_KINDS``); ``Problems`` is the one error collector of
configuration files, with the checks that record into it. This package imports the model
components only, never the scenario, file or uncertainty modules that read it.
"""

from jaxauv.config._bounds import MAX_FILE_BYTES as MAX_FILE_BYTES
from jaxauv.config._bounds import MAX_FUZZY_RESOLUTION as MAX_FUZZY_RESOLUTION
from jaxauv.config._bounds import MAX_FUZZY_WORKING_BYTES as MAX_FUZZY_WORKING_BYTES
from jaxauv.config._bounds import MAX_NESTING as MAX_NESTING
from jaxauv.config._bounds import MAX_SAMPLES as MAX_SAMPLES
from jaxauv.config._bounds import MAX_SUBSTEPS as MAX_SUBSTEPS
from jaxauv.config._bounds import MAX_TRAJECTORY_BYTES as MAX_TRAJECTORY_BYTES
from jaxauv.config._bounds import MIN_FUZZY_RESOLUTION as MIN_FUZZY_RESOLUTION
from jaxauv.config._bounds import TRAJECTORY_BYTES_PER_SAMPLE as TRAJECTORY_BYTES_PER_SAMPLE
from jaxauv.config._bounds import TRAJECTORY_VALUES_PER_SAMPLE as TRAJECTORY_VALUES_PER_SAMPLE
from jaxauv.config._bounds import WHOLE_SAMPLES_RTOL as WHOLE_SAMPLES_RTOL
from jaxauv.config._bounds import check_samples as check_samples
from jaxauv.config._bounds import format_bytes as format_bytes
from jaxauv.config._bounds import samples_problem as samples_problem
from jaxauv.config._field import Choice as Choice
from jaxauv.config._field import Context as Context
from jaxauv.config._field import Field as Field
from jaxauv.config._field import Integer as Integer
from jaxauv.config._field import Matrix as Matrix
from jaxauv.config._field import Number as Number
from jaxauv.config._field import Text as Text
from jaxauv.config._field import Vector as Vector
from jaxauv.config._fuzzy import FUZZY_PARAMETER_KEYS as FUZZY_PARAMETER_KEYS
from jaxauv.config._fuzzy import fuzzy_system as fuzzy_system
from jaxauv.config._montecarlo import AXIS_LABELS as AXIS_LABELS
from jaxauv.config._montecarlo import DEFAULT_N as DEFAULT_N
from jaxauv.config._montecarlo import DEFAULT_SEED as DEFAULT_SEED
from jaxauv.config._montecarlo import DEFAULT_SETTLE_THRESHOLD as DEFAULT_SETTLE_THRESHOLD
from jaxauv.config._montecarlo import DEFAULT_TABLE as DEFAULT_TABLE
from jaxauv.config._montecarlo import DISTRIBUTIONS as DISTRIBUTIONS
from jaxauv.config._montecarlo import DISTURBANCE_FIELDS as DISTURBANCE_FIELDS
from jaxauv.config._montecarlo import MAX_N as MAX_N
from jaxauv.config._montecarlo import MAX_SEED as MAX_SEED
from jaxauv.config._montecarlo import MODEL_TABLES as MODEL_TABLES
from jaxauv.config._montecarlo import MONTECARLO_FIELDS as MONTECARLO_FIELDS
from jaxauv.config._montecarlo import STATE_LABELS as STATE_LABELS
from jaxauv.config._montecarlo import validate_montecarlo as validate_montecarlo
from jaxauv.config._problems import BAD as BAD
from jaxauv.config._problems import Problems as Problems
from jaxauv.config._problems import choice as choice
from jaxauv.config._problems import integer as integer
from jaxauv.config._problems import is_integer as is_integer
from jaxauv.config._problems import is_number as is_number
from jaxauv.config._problems import matrix as matrix
from jaxauv.config._problems import number as number
from jaxauv.config._problems import per_axis as per_axis
from jaxauv.config._problems import range_pair as range_pair
from jaxauv.config._problems import show as show
from jaxauv.config._problems import suggest as suggest
from jaxauv.config._problems import unknown_keys as unknown_keys
from jaxauv.config._problems import vector as vector
from jaxauv.config._registry import CONTROLLER_KINDS as CONTROLLER_KINDS
from jaxauv.config._registry import DISTURBANCE_KINDS as DISTURBANCE_KINDS
from jaxauv.config._registry import PATH_KINDS as PATH_KINDS
from jaxauv.config._registry import Kind as Kind
from jaxauv.config._registry import array as array
from jaxauv.config._registry import plant_parameters as plant_parameters
from jaxauv.config._schema import DEFAULT_THETA_LIMIT as DEFAULT_THETA_LIMIT
from jaxauv.config._schema import MODEL_NAMES as MODEL_NAMES
from jaxauv.config._schema import SCENARIO_FIELDS as SCENARIO_FIELDS
from jaxauv.config._schema import check_structure as check_structure
from jaxauv.config._schema import check_values as check_values
from jaxauv.config._schema import documented_fields as documented_fields
from jaxauv.config._schema import path_defaults as path_defaults
from jaxauv.config._schema import scenario_defaults as scenario_defaults
from jaxauv.config._schema import writer_comments as writer_comments
