"""The plant alone (no Gymnasium): parameter sets, magnetic laws, the compiled model, analysis.

State order is ``(z, v, i)`` everywhere: gap [m] (positive downward), velocity [m/s], coil
current [A]; the input is the coil voltage ``u = E w`` [V]. :mod:`.model` holds the equations
(compiled), :mod:`.dynamics` the checked array API on them and :mod:`.analysis` equilibria and
linearisation; seed 001's modal analysis is in :mod:`.modal`, open-loop linear vs nonlinear
responses in :mod:`.responses`, energy books in :mod:`.energy` (imported on use: ``from
maglev_gym.physics import modal``).

The neglected effects of seed 000 (:mod:`.effects`: ``thermal``, ``eddy``, ``saturation``,
``drag``, ``power_stage``) switch on through ``effects=`` on every function here; the
coupled-coil plant's parameter sets are in :mod:`.two_coil` (:func:`two_coil_preset`).
"""

from . import effects, two_coil
from .analysis import (
    Equilibrium,
    StateSpace,
    TransferFunction,
    equilibrium,
    holding_point,
    jacobian,
    linearize,
    siso_transfer_function,
    transfer_function,
)
from .dynamics import (
    MANY_SUBSTEPS,
    MAX_RATE_STEP,
    MAX_SUBSTEPS,
    MAX_TRANSIENT_RATE_STEP,
    as_state,
    check_finite,
    check_substeps,
    derivatives,
    fastest_rate,
    rk4_step,
    state_names,
    substeps_for,
    transient_rate,
)
from .effects import EFFECT_NAMES, MEASUREMENT_EFFECTS, PLANT_EFFECTS, EffectParams
from .magnetics import (
    LAW_CODES,
    TEXTBOOK_MIN_GAP,
    ExponentialInductance,
    HyperbolicInductance,
    InductanceLaw,
    MagneticLaw,
    OffsetInverseInductance,
    TextbookMagnetics,
)
from .model import STATE_NAMES, FullState, PlantState
from .params import (
    GRAVITY,
    PLANT_DTYPE,
    PRESETS,
    PlantParams,
    SecondWinding,
    preset,
    preset_names,
    stack_params,
)
from .two_coil import two_coil_preset, two_coil_preset_names

__all__ = [
    "EFFECT_NAMES",
    "MEASUREMENT_EFFECTS",
    "PLANT_EFFECTS",
    "EffectParams",
    "FullState",
    "SecondWinding",
    "effects",
    "state_names",
    "two_coil",
    "two_coil_preset",
    "two_coil_preset_names",
    "GRAVITY",
    "LAW_CODES",
    "MAX_RATE_STEP",
    "MAX_TRANSIENT_RATE_STEP",
    "MAX_SUBSTEPS",
    "MANY_SUBSTEPS",
    "PLANT_DTYPE",
    "PRESETS",
    "STATE_NAMES",
    "TEXTBOOK_MIN_GAP",
    "Equilibrium",
    "ExponentialInductance",
    "HyperbolicInductance",
    "InductanceLaw",
    "MagneticLaw",
    "OffsetInverseInductance",
    "PlantParams",
    "PlantState",
    "StateSpace",
    "TextbookMagnetics",
    "TransferFunction",
    "as_state",
    "check_finite",
    "check_substeps",
    "derivatives",
    "equilibrium",
    "holding_point",
    "fastest_rate",
    "transient_rate",
    "jacobian",
    "linearize",
    "preset",
    "preset_names",
    "rk4_step",
    "siso_transfer_function",
    "stack_params",
    "substeps_for",
    "transfer_function",
]
