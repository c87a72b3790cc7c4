"""Frames of the rig for ``render_mode="rgb_array"`` / ``"human"`` (pygame, imported lazily).

The picture: the coil (a wound core) at the top, the ball at its gap below the core face (to
scale over the travel ``[0, z_max]``; the end-of-travel stop under the ball as it reaches
``z_max``), the reference gap as a dashed red line, and bars on the right: coil current
(fraction of the current sense range) and PWM duty cycle, a pair per winding (two-coil: the
bias winding's, then the control winding's).
"""

from __future__ import annotations

import numpy as np

__all__ = ["MagLevRenderer"]

WIDTH, HEIGHT = 400, 500


class MagLevRenderer:
    """Draws one member's state; ``draw`` returns an ``(H, W, 3)`` uint8 array in rgb_array mode."""

    def __init__(self, z_max: float, mode: str, fps: float, title: str = "MagLev-v0") -> None:
        try:
            import pygame
        except ImportError as e:  # pragma: no cover - pygame is a dependency
            raise ImportError("rendering needs pygame: pip install pygame") from e
        self.pg = pygame
        self.z_max, self.mode, self.fps = float(z_max), mode, fps

        if mode == "human":
            pygame.display.init()
            self.screen = pygame.display.set_mode((WIDTH, HEIGHT))
            pygame.display.set_caption(title)
        else:
            self.screen = None
        self.surf = pygame.Surface((WIDTH, HEIGHT))
        self.clock = pygame.time.Clock()

    def draw(self, *, gap: float, reference: float, current: float, duty: float,
             current2: float | None = None, duty2: float | None = None) -> np.ndarray | None:
        """Draw one frame of the ball at ``gap`` [m] against its ``reference`` [m], with the
        coil's ``current`` [A] and ``duty`` (a second winding's too): an ``(H, W, 3)`` uint8
        array in ``rgb_array`` mode, ``None`` in ``human`` mode (shown in the window)."""
        pg = self.pg
        s = self.surf
        s.fill((245, 245, 245))
        radius = 22
        face_y, bottom_y = 140, 470 - 2 * radius  # the core face, and the ball's top at z_max, in pixels
        scale = (bottom_y - face_y) / self.z_max
        cx = 160
        # coil: core and windings
        pg.draw.rect(s, (90, 90, 100), (cx - 40, 30, 80, face_y - 30))
        for k in range(6):
            pg.draw.rect(s, (184, 115, 51), (cx - 62, 40 + 16 * k, 124, 10), border_radius=3)
        # end of travel: the stop the ball's bottom rests on at z_max
        pg.draw.line(s, (120, 120, 120), (cx - 80, bottom_y + 2 * radius), (cx + 80, bottom_y + 2 * radius), 3)
        # reference (dashed)
        ry = int(face_y + reference * scale)
        for x in range(cx - 80, cx + 80, 12):
            pg.draw.line(s, (210, 40, 40), (x, ry), (x + 6, ry), 2)
        # ball: its top at the gap below the face
        by = int(face_y + min(max(gap, 0.0), self.z_max) * scale) + radius
        pg.draw.circle(s, (40, 40, 50), (cx, by), radius)
        pg.draw.circle(s, (160, 160, 175), (cx - 7, by - 7), 6)
        # bars: current and duty (of each winding)
        bars = [(current, (40, 110, 200)), (duty, (40, 160, 80))]
        if current2 is not None and duty2 is not None:
            bars += [(current2, (90, 150, 230)), (duty2, (90, 200, 120))]
        width = 30 if len(bars) == 2 else 16
        for k, (value, color) in enumerate(bars):
            x0 = 290 + (50 if len(bars) == 2 else 25) * k
            pg.draw.rect(s, (200, 200, 200), (x0, 60, width, 380), 1)
            h = int(380 * min(max(float(value), 0.0), 1.0))
            pg.draw.rect(s, color, (x0 + 1, 440 - h, width - 2, h))
        if self.mode == "human":
            assert self.screen is not None
            self.screen.blit(s, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(np.array(pg.surfarray.pixels3d(s)), (1, 0, 2)).copy()

    def close(self) -> None:
        if self.mode == "human":
            self.pg.display.quit()
        return None


