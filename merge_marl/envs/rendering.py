"""Top-down rendering of the merge (matplotlib, Agg canvas; imported only when rendering).

The main road is drawn horizontally; the ramp joins from below at an angle and runs alongside
the main road through the convergence area. Vehicles are drawn to scale (``VEHICLE_LENGTH`` x
``VEHICLE_WIDTH``, 5 m x 2 m) with equal axis scales, in a window ``view_m`` metres long that
follows the AV (clamped to the drawn road), as highway-env's viewer does: a whole-road view at
equal scales would leave the vehicles a few pixels high, and unequal scales draw them as tall
bars. MVs are coloured by their true driving style (blue = conservative, red = aggressive: the
renderer is for people, not for planners), the AV is black with its current decision written
beside it.
"""

from __future__ import annotations

import numpy as np

from merge_marl.sim import road
from merge_marl.sim.scenario import ScenarioInstance
from merge_marl.sim.world import World

RAMP_SLOPE = 0.06  # lateral drop of the ramp per metre upstream of the merge point (drawing only)


def _ramp_offset(s: float) -> float:
    return min(0.0, s) * RAMP_SLOPE


class Renderer:
    """Draws frames of row 0 of a :class:`World` as ``H x W x 3`` uint8 arrays."""

    def __init__(self, width_px: int = 900, height_px: int = 300, view_m: float = 120.0) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        self.fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.01, 0.12, 0.98, 0.86))
        self.view_m = float(view_m)
        # metres shown vertically at equal scales: the axes' pixel aspect times the window
        self._view_h = self.view_m * (0.86 * height_px) / (0.98 * width_px)
        self._window = None

    def frame(self, world: World, instance: ScenarioInstance | None, decision: dict) -> np.ndarray:
        from matplotlib import colormaps
        from matplotlib.patches import Polygon, Rectangle

        ax = self.ax
        ax.clear()
        conv = float(world.conv_length[0])
        x_min, x_max = -200.0, conv + 40.0
        # the window: view_m long, the AV 40% in, clamped to the drawn road
        lo = min(max(float(world.s[0, 0]) - 0.4 * self.view_m, x_min), x_max - self.view_m)
        lane = road.LANE_WIDTH
        main_y = lane  # main-lane centre in the AV's lateral coordinates
        ax.add_patch(Rectangle((x_min, main_y - lane / 2), x_max - x_min, lane, color="0.55",
                               zorder=0))
        ax.add_patch(Rectangle((0, -lane / 2), conv, lane, color="0.7", zorder=0))  # conv. area
        ramp = [(x_min, _ramp_offset(x_min) - lane / 2), (0, -lane / 2), (0, lane / 2),
                (x_min, _ramp_offset(x_min) + lane / 2)]
        ax.add_patch(Polygon(ramp, closed=True, color="0.7", zorder=0))
        ax.plot([0, conv], [lane / 2, lane / 2], color="white", ls="--", lw=1, zorder=0.5)
        ax.axvline(0, color="white", lw=0.5)

        cmap = colormaps["coolwarm"]
        n = int(world.active[0].sum())
        L, W = road.VEHICLE_LENGTH, road.VEHICLE_WIDTH
        for i in range(1, n):
            s = float(world.s[0, i])
            omega = float(instance.omega[i - 1]) if instance is not None else 0.5
            ax.add_patch(Rectangle((s - L / 2, main_y - W / 2), L, W, color=cmap(omega)))
            if lo <= s <= lo + self.view_m:
                ax.text(s, main_y + W / 2 + 0.4, f"mv_{i - 1}", ha="center", fontsize=6)
        s_av = float(world.s[0, 0])
        y_av = float(world.y[0, 0]) + _ramp_offset(s_av)
        ax.add_patch(Rectangle((s_av - L / 2, y_av - W / 2), L, W, color="black"))
        label = str(decision.get("decision", "")) if decision else ""
        if decision and decision.get("opponent"):
            label += f" vs {decision['opponent']}"
        ax.text(s_av, y_av - W / 2 - 1.6, f"av_0 {label}".strip(), ha="center", va="top",
                fontsize=7)
        status = []
        if world.merged[0, 0]:
            status.append("merged")
        if world.collided[0]:
            status.append("COLLISION")
        if world.merge_failed[0]:
            status.append("MERGE FAILED")
        t = float(world.step_count[0]) * road.TS
        ax.set_title(f"t = {t:5.1f} s  v_av = {world.v[0, 0]:4.1f} m/s  {' '.join(status)}",
                     fontsize=8, loc="left", y=0.0, pad=-14)
        ax.set_xlim(lo, lo + self.view_m)
        y_mid = lane / 2 - 0.25 * self._view_h + 2 * lane  # the main road in the upper part
        ax.set_ylim(y_mid - self._view_h / 2, y_mid + self._view_h / 2)
        ax.set_aspect("equal", adjustable="box")
        ax.axis("off")
        self.canvas.draw()
        buf = np.asarray(self.canvas.buffer_rgba())
        return buf[..., :3].copy()

    def show(self, frame: np.ndarray) -> None:
        """Show a frame in a window when an interactive matplotlib backend is available."""
        import matplotlib
        import matplotlib.pyplot as plt

        if matplotlib.get_backend().lower() in ("agg", "pdf", "svg", "ps", "cairo", "template"):
            return  # headless: nothing to show, like a closed window
        if self._window is None:
            self._window = plt.figure("merge-marl")
            self._image = self._window.add_subplot().imshow(frame)
            self._window.axes[0].axis("off")
        else:
            self._image.set_data(frame)
        plt.pause(0.001)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt
            plt.close(self._window)
            self._window = None
