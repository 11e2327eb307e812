"""A picture of one row of a batched env, for the faces' ``render()`` (``rgb_array`` and ``human``).

Top view on the row's local plane (origin: the first agent's start), as a radar screen shows it:
each agent a coloured marker with its velocity vector (one minute ahead) and its protected zone
(radius R, dashed: another aircraft inside it is a loss of separation), surrounding traffic grey,
each predicted conflict (within the look-ahead) a red line between the two. matplotlib is imported
only when a frame is drawn; a frame costs a few milliseconds at the episode sizes of these envs.
"""

from __future__ import annotations

import numpy as np

NM = 1852.0
AHEAD_S = 60.0
"""Length of the drawn velocity vectors [s of flight]."""
AGENT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf")


class RenderedFace:
    """``render()`` and ``close()`` of a face that holds ``vec`` (its batched env) and
    ``render_mode``: ``rgb_array`` returns the frame, ``human`` draws it in a window; without a
    render mode a warning and nothing drawn, as Gymnasium's and PettingZoo's own envs do."""

    _renderer = None

    def render(self):
        if self.render_mode is None:
            import warnings

            warnings.warn("render() without a render_mode: pass render_mode='rgb_array' or 'human'", stacklevel=2)
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.vec, self.render_mode)
        return self._renderer.draw()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):  # a window or figure does not travel; the env does
        state = dict(self.__dict__)
        state["_renderer"] = None
        return state


class Renderer:
    """Draws row ``row`` of ``vec`` (a batched env); ``human`` opens a window (pyplot), otherwise
    frames are drawn off-screen and returned as (H, W, 3) uint8."""

    def __init__(self, vec, mode: str, row: int = 0, size_px: int = 480):
        if mode not in ("human", "rgb_array"):
            raise ValueError(f"render_mode must be 'human' or 'rgb_array', got {mode!r}")
        self.vec, self.mode, self.row, self.size_px = vec, mode, int(row), int(size_px)
        self.fig = None

    def _figure(self):
        if self.fig is not None:
            return self.fig
        inches = self.size_px / 100
        if self.mode == "human":
            import matplotlib.pyplot as plt

            self.fig = plt.figure(figsize=(inches, inches), dpi=100)
            plt.ion()
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(inches, inches), dpi=100)
            FigureCanvasAgg(self.fig)
        return self.fig

    def draw(self):
        from matplotlib.collections import EllipseCollection, LineCollection

        core, b = self.vec.core, self.row
        s = core.state
        x, y = (v[b] for v in core.local_xy())
        active, n_agents = s.active[b], core.n_agents
        per_m = 1.0 / NM if self.vec.config.minima.horizontal_m > 2000 else 1.0  # en-route in NM, UAVs in m
        unit = "NM" if per_m != 1.0 else "m"
        x, y = x * per_m, y * per_m
        r = self.vec.config.minima.horizontal_m * per_m
        ahead_x = s.gs[b] * np.sin(s.trk[b]) * AHEAD_S * per_m  # the velocity vector: where it is in AHEAD_S
        ahead_y = s.gs[b] * np.cos(s.trk[b]) * AHEAD_S * per_m
        conf = core.detect()
        pairs = conf.batch == b
        ci, cj = conf.i[pairs], conf.j[pairs]
        live = np.flatnonzero(active[:n_agents])
        colours = np.asarray(AGENT_COLOURS)[live % len(AGENT_COLOURS)]

        fig = self._figure()
        fig.clear()
        ax = fig.add_subplot(1, 1, 1)
        ax.set_aspect("equal")
        other = active.copy()
        other[:n_agents] = False
        ax.scatter(x[other], y[other], s=12, c="0.55", marker="^", label="surrounding")
        segments = np.stack([np.c_[x[ci], y[ci]], np.c_[x[cj], y[cj]]], axis=1)  # (conflicts, 2 ends, xy)
        ax.add_collection(LineCollection(segments, colors="red", linewidths=1.5, zorder=1))
        ax.scatter(x[live], y[live], s=40, c=colours, marker="^", zorder=3)
        ax.quiver(x[live], y[live], ahead_x[live], ahead_y[live], color=colours,
                  angles="xy", scale_units="xy", scale=1, width=0.004, zorder=2)  # fmt: skip
        ax.add_collection(
            EllipseCollection(2 * r, 2 * r, 0.0, units="xy", offsets=np.c_[x[live], y[live]],
                              offset_transform=ax.transData, facecolors="none", edgecolors=colours,
                              linestyles="--", linewidths=0.8)
        )  # fmt: skip
        for k, c in zip(live, colours, strict=True):  # matplotlib draws text one artist at a time
            ax.annotate(str(k), (x[k], y[k]), textcoords="offset points", xytext=(4, 4), fontsize=8, color=c)
        pts_x = np.concatenate([x[live], x[live] + ahead_x[live]])  # the frame: the agents and where they head
        pts_y = np.concatenate([y[live], y[live] + ahead_y[live]])
        cx, cy = (pts_x.min() + pts_x.max()) / 2, (pts_y.min() + pts_y.max()) / 2
        half = max(pts_x.max() - pts_x.min(), pts_y.max() - pts_y.min()) / 2 + 2 * r
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        ax.set_xlabel(f"east [{unit}]")
        ax.set_ylabel(f"north [{unit}]")
        t = core.elapsed_s[b]
        ax.set_title(f"scenario {int(core.scenario[b])}, t = {t:.0f} s, {int(pairs.sum())} conflict(s)", fontsize=9)
        fig.tight_layout()
        if self.mode == "human":
            import matplotlib.pyplot as plt

            fig.canvas.draw_idle()
            plt.pause(0.001)
            return None
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self.fig is not None and self.mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None
