"""optimize: gradient-based tuning and calibration of the jaxauv fuzzy PID.

Tunes what the paper tuned by hand — initial gains, fuzzy input/output scales, membership
functions, rule consequents, guidance gains — by gradients through the whole closed loop,
on batches of Monte Carlo realisations, with held-out validation, atomic checkpoints and
exact resume; and derivative-free baselines (an evolution strategy, random search, evosax's
CMA-ES, separable CMA-ES, SNES and OpenAI-ES) on the same objective and budget. Depends on
``jaxauv``; ``jaxauv`` never imports it. The public API is what this module re-exports.
"""

from optimize.calibrate import CalibrationResult as CalibrationResult
from optimize.calibration_file import load_calibration as load_calibration
from optimize.derivative_free import METHODS as METHODS
from optimize.derivative_free import evolution_strategy as evolution_strategy
from optimize.derivative_free import tune_derivative_free as tune_derivative_free
from optimize.evaluation import held_out as held_out
from optimize.evaluation import paired_ratio as paired_ratio
from optimize.evaluation import statistics as statistics
from optimize.export import save_tuned as save_tuned
from optimize.export import tuned_config as tuned_config
from optimize.objective import Objective as Objective
from optimize.objective import batch_losses as batch_losses
from optimize.objective import loss_and_grad as loss_and_grad
from optimize.objective import truncated_rollout as truncated_rollout
from optimize.setup import default_optimizer as default_optimizer
from optimize.setup import make_setup as make_setup
from optimize.setup import stream_key as stream_key
from optimize.setup import with_duration as with_duration
from optimize.targets import GROUPS as GROUPS
from optimize.targets import ParameterSpace as ParameterSpace
from optimize.targets import combine as combine
from optimize.targets import partition as partition
from optimize.targets import select_mask as select_mask
from optimize.training import TuneResult as TuneResult
from optimize.training import tune as tune
