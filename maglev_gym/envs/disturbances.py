"""Repeatable disturbances for evaluation scenarios (an external force pulse, a mass change)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..checks import check_number
from ..physics.dynamics import (
    MAX_FORCE_WEIGHTS,  # the largest sum of the pulses' magnitudes, in ball weights
)

__all__ = ["Disturbance", "DISTURBANCE_KINDS", "MASS_FACTOR_RANGE", "MAX_FORCE_WEIGHTS", "check_disturbances"]

DISTURBANCE_KINDS = ("force", "mass")
#: the range of a mass factor, and of the product of those started by any time (a payload of ten times
#: the ball, or a ball a tenth as heavy: beyond, the ball's motion leaves what the sub-steps
#: resolve)
MASS_FACTOR_RANGE = (0.1, 10.0)


@dataclass(frozen=True)
class Disturbance:
    """A disturbance in episode time (seconds since the member's reset).

    ``kind="force"``: an external force of ``value`` newtons on the ball (positive downward)
    from ``t_start`` to ``t_end`` (held over each control period as its mean there: a pulse
    shorter than the period keeps its impulse). ``kind="mass"``: the ball's mass is multiplied
    by ``value`` from ``t_start`` on (from the first period starting then or later, for the rest
    of the episode: ``t_end`` must be left at ``math.inf``), e.g. a payload picked up. Times are
    ``>= 0``; the numbers are kept as floats (a numpy scalar too: the env's spec writes them to
    JSON).
    """

    kind: str
    value: float
    t_start: float = 0.0
    t_end: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f"unknown disturbance kind {self.kind!r}; valid kinds: {list(DISTURBANCE_KINDS)}")
        # frozen: the checked values (plain floats, which a spec's JSON can hold; np.float32 it
        # cannot) are set through object.__setattr__
        object.__setattr__(self, "value", check_number("Disturbance.value", self.value))
        # episode time starts at 0 at the member's reset: a window before it would act in part
        # or not at all, silently
        object.__setattr__(self, "t_start", check_number("Disturbance.t_start", self.t_start, 0.0))
        if self.t_end != math.inf:  # inf (the default) is allowed: a pulse that never ends
            try:
                object.__setattr__(self, "t_end", check_number("Disturbance.t_end", self.t_end))
            except (TypeError, ValueError) as err:
                raise type(err)(f"Disturbance.t_end must be a finite real number >= t_start, or math.inf (no end, the "
                                f"default), got {self.t_end!r}") from None
            if self.kind == "mass":  # the step holds a mass change to the episode's end: an end given would be ignored
                raise ValueError(f"Disturbance.t_end: a mass change lasts from t_start to the episode's end; allowed: "
                                 f"math.inf (the default), got {self.t_end!r} (end it with a second mass change of "
                                 f"1 / value from then)")
        else:
            object.__setattr__(self, "t_end", math.inf)  # np.float64(inf) as a float too
        lo, hi = MASS_FACTOR_RANGE
        if self.kind == "mass" and not lo <= self.value <= hi:
            raise ValueError(f"Disturbance.value: a mass factor must lie in [{lo:g}, {hi:g}], got {self.value!r}")
        if not self.t_end >= self.t_start:
            raise ValueError(f"Disturbance.t_end must be >= t_start, got {self.t_end!r} < {self.t_start!r}")


def check_disturbances(disturbances: tuple[Disturbance, ...] | list[Disturbance], weight: float) -> None:
    """Refuse a table whose disturbances together leave what the env resolves: the force
    pulses' magnitudes summed above :data:`MAX_FORCE_WEIGHTS` times the nominal ball's
    ``weight`` [N] (``m g``), or a product of the mass factors started by some time (those
    with the same ``t_start`` together) outside :data:`MASS_FACTOR_RANGE`."""
    force = sum(abs(d.value) for d in disturbances if d.kind == "force")
    if force > MAX_FORCE_WEIGHTS * weight:
        raise ValueError(f"disturbances: force pulses of {force:g} N in all exceed {MAX_FORCE_WEIGHTS:g} times the "
                         f"ball's weight ({MAX_FORCE_WEIGHTS * weight:g} N); allowed: a sum of |value| up to that")
    lo, hi = MASS_FACTOR_RANGE
    # the factors act from their t_start on: the mass at each start time is the product of those
    # started by then, which must stay in the range (0.1, 0.1, 10, 10 multiply to 1, but the
    # first two alone make the ball a hundredth of its mass until the others start)
    factor = 1.0
    masses = sorted((d for d in disturbances if d.kind == "mass"), key=lambda d: d.t_start)
    for k, d in enumerate(masses):
        factor *= d.value
        if k + 1 < len(masses) and masses[k + 1].t_start == d.t_start:
            continue  # factors starting together act together
        if not lo <= factor <= hi:
            raise ValueError(f"disturbances: from t = {d.t_start:g} s the mass factors started by then multiply to "
                             f"{factor:g}; allowed: [{lo:g}, {hi:g}] at every time (order the mass changes so that "
                             "the ball's mass stays within that range of its own)")
