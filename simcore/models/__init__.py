"""Device models: one module per model, each with its equations, analytic Jacobian and
initialisation from the power flow. The registry below lists them in initialisation order."""

from simcore.models.gsc import GSCModel
from simcore.models.infinite_bus import InfiniteBusModel
from simcore.models.loads import ZIPLoadModel

MODELS = (
    ("gsc", GSCModel),
    ("infinite_bus", InfiniteBusModel),
    ("zip_load", ZIPLoadModel),
)

__all__ = ["MODELS", "GSCModel", "InfiniteBusModel", "ZIPLoadModel"]
