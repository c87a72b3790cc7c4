"""Repeatable disturbances for evaluation scenarios (an external force pulse, a mass change)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..checks import check_number

__all__ = ["Disturbance", "DISTURBANCE_KINDS"]

DISTURBANCE_KINDS = ("force", "mass")


@dataclass(frozen=True)
class Disturbance:
    """A disturbance in episode time (seconds since the member's reset).

    ``kind="force"``: an external force of ``value`` newtons on the ball (positive downward)
    from ``t_start`` to ``t_end``. ``kind="mass"``: the ball's mass is multiplied by ``value``
    from ``t_start`` on (``t_end`` ignored), e.g. a payload picked up.
    """

    kind: str
    value: float
    t_start: float = 0.0
    t_end: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f"unknown disturbance kind {self.kind!r}; valid kinds: {list(DISTURBANCE_KINDS)}")
        for name in ("value", "t_start"):
            check_number(f"Disturbance.{name}", getattr(self, name))
        if self.t_end != math.inf:
            check_number("Disturbance.t_end", self.t_end)
        if self.kind == "mass" and not self.value > 0:
            raise ValueError(f"a mass disturbance needs a factor > 0, got {self.value!r}")
        if not self.t_end >= self.t_start:
            raise ValueError(f"Disturbance.t_end must be >= t_start, got {self.t_end!r} < {self.t_start!r}")
