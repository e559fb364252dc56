"""The overlay of a video frame (`Overlay`): the controller and the time, a FALLEN mark, the cart forces and
positions against their limits, drawn with Pillow."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from pdip_mj.model import COLOURS
from pdip_mj.params import CART_OUTPUTS
from pdip_mj.trajectory import Trajectory

__all__ = ["Overlay"]


class Overlay:
    """Controller name and time (top left), a red "FALLEN" mark (top right) from the moment a pendulum passes
    horizontal; the applied forces u1, u2 against ±u_max (on a rig, `pdip_mj.rig`, the command as a black
    tick beside the applied force's bar) and x1, x2 against ±x_max (bottom).

    Gauge row 0 is u1, row 1 u2, row 2 the carts; `gauge` gives each one's box, `strip_top` the strip's top.
    """

    #: Gauge rows: (name, unit); the value's scale is u_max for N and x_max for m.
    ROWS = (("u1", "N"), ("u2", "N"), ("x1, x2", "m"))

    def __init__(self, size: Sequence[int], trajectory: Trajectory) -> None:
        self.width, self.height = size
        s = self.height / 480
        self.s, self.trajectory = s, trajectory
        self.big, self.small = (ImageFont.load_default(size=max(9, round(n * s))) for n in (20, 14))
        self.colours = {j: tuple(round(255 * c) for c in COLOURS[f"cart{j}"][:3]) for j in (1, 2)}
        self.k_max = len(trajectory.u) - 1
        self.applied = trajectory.applied
        self.rig = trajectory.u_applied is not None
        self.fell_at = trajectory.fell_at

    @property
    def strip_top(self) -> float:
        """Top of the gauge strip, pixels from the top of the frame."""
        return self.height - 86 * self.s

    def gauge(self, row: int) -> tuple[float, float, float, float]:
        """Box (left, top, right, bottom) of gauge ``row``, in pixels; its centre line is zero."""
        y = self.strip_top + (8 + 26 * row) * self.s
        return 92 * self.s, y + 2 * self.s, self.width - 120 * self.s, y + 16 * self.s

    def draw(self, frame: np.ndarray, t: float, q: np.ndarray) -> np.ndarray:
        """``frame`` with the overlay for time ``t`` and positions ``q`` drawn on it."""
        tr, s, w, h = self.trajectory, self.s, self.width, self.height
        p = tr.params
        k = min(int(t / tr.Ts + 1e-9), self.k_max)
        u, commanded = self.applied[k], tr.u[k]
        image = Image.fromarray(frame)
        d = ImageDraw.Draw(image, "RGBA")
        d.rounded_rectangle([8 * s, 8 * s, 8 * s + max(d.textlength(tr.label, self.big), 120 * s) + 16 * s, 62 * s],
                            6 * s, fill=(255, 255, 255, 200))
        d.text((16 * s, 12 * s), tr.label, fill=(20, 20, 20), font=self.big)
        d.text((16 * s, 38 * s), f"t = {t:5.2f} s", fill=(50, 50, 50), font=self.small)
        if self.fell_at is not None and t >= self.fell_at - 1e-9:  # from the moment |θ| passes π/2
            text = f"FALLEN at {self.fell_at:.2f} s"
            x0 = w - d.textlength(text, self.big) - 28 * s
            d.rounded_rectangle([x0, 8 * s, w - 8 * s, 44 * s], 6 * s, fill=(200, 30, 30, 230))
            d.text((x0 + 10 * s, 14 * s), text, fill=(255, 255, 255), font=self.big)
        d.rectangle([0, self.strip_top, w, h], fill=(255, 255, 255, 200))
        values = ([u[0]], [u[1]], list(q[list(CART_OUTPUTS)]))
        for row, ((name, unit), value) in enumerate(zip(self.ROWS, values)):
            scale = p.u_max if unit == "N" else p.x_max
            x0, top, x1, bottom = self.gauge(row)
            mid, half, y = (x0 + x1) / 2, (x1 - x0) / 2, top - 2 * s
            d.text((10 * s, y), f"{name} ±{scale:g} {unit}", fill=(30, 30, 30), font=self.small)
            saturated = any(abs(v) >= scale - 1e-9 for v in value)
            d.rectangle([x0, top, x1, bottom], outline=(200, 30, 30) if saturated else (110, 110, 110),
                        width=max(1, round(s)))
            d.line([mid, y, mid, y + 18 * s], fill=(110, 110, 110), width=max(1, round(s)))
            if unit == "N":
                end = mid + np.clip(value[0] / scale, -1, 1) * half
                d.rectangle([min(mid, end), y + 4 * s, max(mid, end), y + 14 * s], fill=self.colours[row + 1])
                text = f"{value[0]:+6.2f} N"
                if self.rig:  # the command, where the delay and lag have not yet brought the force
                    c = mid + np.clip(commanded[row] / scale, -1, 1) * half
                    d.rectangle([c - 1.5 * s, y + 1 * s, c + 1.5 * s, y + 17 * s], fill=(20, 20, 20))
            else:
                for j, v in zip((1, 2), value):  # cart 1 in the upper half, cart 2 in the lower
                    c = mid + np.clip(v / scale, -1, 1) * half
                    d.rectangle([c - 3 * s, y + (9 * j - 9) * s, c + 3 * s, y + (9 * j) * s], fill=self.colours[j])
                text = f"{value[0]:+.2f} {value[1]:+.2f} m"
            d.text((x1 + 8 * s, y), text, fill=(30, 30, 30), font=self.small)
        return np.asarray(image)
