"""The plant alone (no Gymnasium): parameter sets, magnetic laws, dynamics, RK4, analysis.

State order is ``(z, v, i)`` everywhere: gap [m] (positive downward), velocity [m/s], coil
current [A]; the input is the coil voltage ``u = E w`` [V]. See :mod:`.dynamics` for the
equations and contact model and :mod:`.analysis` for equilibria and linearisation; seed 001's
modal analysis is in :mod:`.modal`, open-loop linear vs nonlinear responses in
:mod:`.responses`, energy books in :mod:`.energy` (imported on use: ``from maglev_gym.physics
import modal``).
"""

from .analysis import (
    Equilibrium,
    StateSpace,
    TransferFunction,
    equilibrium,
    jacobian,
    linearize,
    siso_transfer_function,
    transfer_function,
)
from .dynamics import as_state, check_finite, derivatives, rhs, rk4, rk4_step
from .magnetics import (
    TEXTBOOK_MIN_GAP,
    ExponentialInductance,
    HyperbolicInductance,
    InductanceLaw,
    MagneticLaw,
    OffsetInverseInductance,
    TextbookMagnetics,
)
from .params import GRAVITY, PRESETS, PlantParams, preset, preset_names, stack_params

__all__ = [
    "GRAVITY",
    "PRESETS",
    "TEXTBOOK_MIN_GAP",
    "Equilibrium",
    "ExponentialInductance",
    "HyperbolicInductance",
    "InductanceLaw",
    "MagneticLaw",
    "OffsetInverseInductance",
    "PlantParams",
    "StateSpace",
    "TextbookMagnetics",
    "TransferFunction",
    "as_state",
    "check_finite",
    "derivatives",
    "equilibrium",
    "jacobian",
    "linearize",
    "preset",
    "preset_names",
    "rhs",
    "rk4",
    "rk4_step",
    "siso_transfer_function",
    "stack_params",
    "transfer_function",
]
