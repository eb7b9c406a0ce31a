"""jaxauv: differentiable JAX simulator of an underactuated AUV following a 3D path under
fuzzy self-tuning PID control (Xiang, Yu, Zhang 2017).

The public API is what this module re-exports.
"""

from jaxauv import fuzzy as fuzzy
from jaxauv import metrics as metrics
from jaxauv._pytree import pytree_dataclass as pytree_dataclass
from jaxauv._pytree import static_field as static_field
from jaxauv.closed_loop import LoopCarry as LoopCarry
from jaxauv.closed_loop import RunSummary as RunSummary
from jaxauv.closed_loop import SampleRecord as SampleRecord
from jaxauv.closed_loop import Status as Status
from jaxauv.closed_loop import Trajectory as Trajectory
from jaxauv.closed_loop import init as init
from jaxauv.closed_loop import observe as observe
from jaxauv.closed_loop import rollout as rollout
from jaxauv.closed_loop import sample_inputs as sample_inputs
from jaxauv.closed_loop import simulate as simulate
from jaxauv.closed_loop import simulate_batch as simulate_batch
from jaxauv.closed_loop import step as step
from jaxauv.closed_loop import summarize as summarize
from jaxauv.closed_loop import summarize_batch as summarize_batch  # deprecated alias
from jaxauv.closed_loop import summary_of as summary_of
from jaxauv.controllers import BacksteppingController as BacksteppingController
from jaxauv.controllers import FuzzyPIDController as FuzzyPIDController
from jaxauv.controllers import PIDController as PIDController
from jaxauv.controllers import PIDGains as PIDGains
from jaxauv.disturbance import GaussMarkovCurrent as GaussMarkovCurrent
from jaxauv.disturbance import NoDisturbance as NoDisturbance
from jaxauv.disturbance import PaperDisturbance as PaperDisturbance
from jaxauv.disturbance import SumDisturbance as SumDisturbance
from jaxauv.edits import with_settings as with_settings
from jaxauv.guidance import GuidanceParams as GuidanceParams
from jaxauv.interfaces import Controller as Controller
from jaxauv.interfaces import Disturbance as Disturbance
from jaxauv.interfaces import Observer as Observer
from jaxauv.interfaces import Path as Path
from jaxauv.monte_carlo import MonteCarloResult as MonteCarloResult
from jaxauv.monte_carlo import montecarlo as montecarlo
from jaxauv.monte_carlo import run_batch as run_batch  # deprecated alias
from jaxauv.params import PlantParams as PlantParams
from jaxauv.paths import CustomPath as CustomPath
from jaxauv.paths import EllipsePath as EllipsePath
from jaxauv.paths import HelixPath as HelixPath
from jaxauv.paths import LinePath as LinePath
from jaxauv.paths import TanhPath as TanhPath
from jaxauv.precision import Float32Warning as Float32Warning
from jaxauv.scenario import Scenario as Scenario
from jaxauv.scenario import build_scenario as build_scenario
from jaxauv.scenario import paper_scenario as paper_scenario
from jaxauv.scenario import stack as stack_scenarios  # noqa: F401 (re-exported, renamed)
from jaxauv.scenario_file import dump_config as dump_config
from jaxauv.scenario_file import load_config as load_config
from jaxauv.scenario_file import load_scenario as load_scenario
from jaxauv.scenario_file import save_scenario as save_scenario
from jaxauv.scenario_file import validate as validate_config  # noqa: F401 (re-exported, renamed)
from jaxauv.shipped import shipped_descriptions as shipped_descriptions
from jaxauv.shipped import shipped_names as shipped_names
from jaxauv.uncertainty import CurrentUncertainty as CurrentUncertainty
from jaxauv.uncertainty import InitialStateUncertainty as InitialStateUncertainty
from jaxauv.uncertainty import ModelErrorUncertainty as ModelErrorUncertainty
from jaxauv.uncertainty import PaperDisturbanceUncertainty as PaperDisturbanceUncertainty
from jaxauv.uncertainty import UncertaintySpec as UncertaintySpec
from jaxauv.uncertainty import sample_scenarios as sample_scenarios
