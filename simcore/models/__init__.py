"""Device models: one module per model, each with its equations, analytic Jacobian and
initialisation from the power flow. The registry below lists them in initialisation order
(synchronous machines and their controls are wired by :mod:`simcore.build_machines`)."""

from simcore.models.classical import ClassicalMachine
from simcore.models.exciter_dc1 import ExciterDC1Model
from simcore.models.gfl_params import GFLParams
from simcore.models.gfl_regca import GFLModel
from simcore.models.governor_tg1 import GovernorTG1Model
from simcore.models.gsc import GSCModel
from simcore.models.infinite_bus import InfiniteBusModel
from simcore.models.loads import ZIPLoadModel
from simcore.models.pss2 import PSS2Model
from simcore.models.sixth_order import SixthOrderMachine
from simcore.models.static_generator import StaticGeneratorModel
from simcore.models.two_axis import TwoAxisMachine

MODELS = (
    ("gsc", GSCModel),
    ("classical", ClassicalMachine),
    ("two_axis", TwoAxisMachine),
    ("sixth_order", SixthOrderMachine),
    ("exciter_dc1", ExciterDC1Model),
    ("governor_tg1", GovernorTG1Model),
    ("pss2", PSS2Model),
    ("infinite_bus", InfiniteBusModel),
    ("static_gen", StaticGeneratorModel),
    ("gfl", GFLModel),
    ("zip_load", ZIPLoadModel),
)

__all__ = ["MODELS", "ClassicalMachine", "ExciterDC1Model", "GFLModel",
           "GFLParams", "GSCModel", "GovernorTG1Model",
           "InfiniteBusModel", "PSS2Model", "SixthOrderMachine", "StaticGeneratorModel",
           "TwoAxisMachine", "ZIPLoadModel"]
