"""Top view of a mission with matplotlib (the paper's Fig. 2(b)), headless-safe.

``rgb_array`` draws on an off-screen Agg canvas and returns the frame; ``human`` opens a
pyplot window when a display backend is available (otherwise it logs why nothing is shown)
and ``render()`` returns ``None``, as Gymnasium asks.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from .trail import Trail

log = logging.getLogger(__name__)

__all__ = ["Renderer", "RenderMixin", "draw_top_view", "plan_points"]

FOLLOWER_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")
LEADER_COLORS = ("k", "tab:red", "tab:olive", "tab:gray")  # leader 0 black, as with one


def draw_top_view(ax, scenario, leader_trail, follower_trails, estimates, serviced_points=(),
                  title: str = "", plans=()) -> None:
    """Draw D, stations, E, the feedback region, trails, estimates and the service radius;
    ``leader_trail`` ``(T, 3)`` for one leader, ``(K, T, 3)`` for a team (a colour each);
    ``plans``: per leader, the point its ``target`` plan in flight flies to (``None``
    without one), drawn as a dashed line in its colour."""
    from matplotlib.patches import Circle, Rectangle

    for name, box in scenario.regions.items():
        station = name in scenario.stations
        style = dict(fill=station, alpha=0.35 if station else 1.0, lw=1.5,
                     ec="goldenrod" if name == "D" else ("tab:red" if not station else "k"),
                     fc="tab:cyan" if station else "none", ls="-" if station else "--")
        ax.add_patch(Rectangle(box.lo[:2], box.hi[0] - box.lo[0], box.hi[1] - box.lo[1],
                               **style))
        ax.annotate(name, (box.lo[0], box.hi[1]), fontsize=8, va="bottom")
    goal = scenario.x_goal
    ax.add_patch(Circle(goal[:2], scenario.Rg, color="tab:green", alpha=0.2,
                        label="feedback region"))
    for i, trail in enumerate(follower_trails):
        c = FOLLOWER_COLORS[i % len(FOLLOWER_COLORS)]
        trail = np.asarray(trail)
        label = (f"follower {i + 1}" if len(follower_trails) <= len(FOLLOWER_COLORS)
                 else "followers" if i == 0 else None)  # a legend line each, up to 6
        ax.plot(trail[:, 0], trail[:, 1], color=c, lw=1.5, label=label)
        ax.plot(*trail[-1, :2], "o", color=c)
        ax.plot(*np.asarray(estimates[i])[:2], "o", mfc="none", color=c)
    trails = np.asarray(leader_trail)
    for k, trail in enumerate(trails if trails.ndim == 3 else trails[None]):
        c = LEADER_COLORS[k % len(LEADER_COLORS)]
        ax.plot(trail[:, 0], trail[:, 1], "-", color=c, lw=1,
                label="leader" if trails.ndim == 2 else f"leader {k}")
        ax.plot(*trail[-1, :2], "^", color=c, ms=8)
        ax.add_patch(Circle(trail[-1, :2], scenario.eta, fill=False, ls=":", color=c))
        if k < len(plans) and plans[k] is not None:
            first = all(p is None for p in plans[:k])  # one legend line for the plans
            ax.plot([trail[-1, 0], plans[k][0]], [trail[-1, 1], plans[k][1]], "--", color=c,
                    lw=1, alpha=0.8, label="target plan" if first else None)
    for p in serviced_points:
        ax.plot(p[0], p[1], "k*", ms=7)
    # the map: every region and start, not the trails (a lost follower's drift is unbounded)
    corners = [abs(v) for box in scenario.regions.values() for v in box.lo[:2] + box.hi[:2]]
    starts = [abs(v) for f in scenario.followers for v in f.position[:2]]
    starts += [abs(v) for leader in scenario.team for v in leader.start[:2]]
    lim = max(corners + starts) + 8.0
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("x1 (m)")
    ax.set_ylabel("x2 (m)")
    ax.legend(loc="upper right", fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)


def plan_points(mission, e: int) -> list:
    """Per leader of env ``e``, where its ``target`` plan in flight flies to (``(3,)``, m)
    or ``None`` (no plan, or ``input`` and ``velocity`` actions)."""
    actions = mission.actions if isinstance(mission.actions, list) else [mission.actions]
    if actions[0].action_type != "target":
        return [None] * len(actions)
    return [a.plan_point(mission.sim, e) for a in actions]


class Renderer:
    """Keeps the :class:`Trail` of one environment of a mission and draws frames."""

    def __init__(self, mode: str):
        self.mode = mode
        self.fig: Any = None  # a matplotlib Figure once drawn
        self.trail = Trail()

    def clear(self) -> None:
        self.trail.clear()

    def record(self, mission, e: int) -> None:
        self.trail.record(mission, e)

    def draw(self, mission, e: int):
        import matplotlib

        if self.fig is None:
            if self.mode == "human" and matplotlib.get_backend().lower() != "agg":
                import matplotlib.pyplot as plt

                self.fig = plt.figure(figsize=(6, 6))
            else:
                from matplotlib.backends.backend_agg import FigureCanvasAgg
                from matplotlib.figure import Figure

                if self.mode == "human":
                    log.warning("render_mode='human' needs a display, but matplotlib's "
                                "backend is %r: nothing is shown (use render_mode="
                                "'rgb_array' for frames)", matplotlib.get_backend())

                self.fig = Figure(figsize=(6, 6), dpi=80)
                FigureCanvasAgg(self.fig)
        self.fig.clear()
        ax = self.fig.add_subplot(111)
        sim = mission.sim
        leaders = (self.trail.leader_array() if mission.sim.K == 1
                   else self.trail.leader_arrays())
        draw_top_view(ax, mission.scenario, leaders,
                      self.trail.follower_arrays(), sim.follower_est[e], self.trail.serviced,
                      title=f"{mission.scenario.name}  t = {sim.t[e] * mission.scenario.Ts:.1f} s",
                      plans=plan_points(mission, e))
        canvas = self.fig.canvas
        canvas.draw()
        if self.mode == "human" and matplotlib.get_backend().lower() != "agg":
            import matplotlib.pyplot as plt

            plt.pause(1e-3)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self.fig is not None and self.mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None


class RenderMixin:
    """``render``/``close`` for an env holding ``self.mission`` and ``self.render_mode``;
    call ``_record()`` after every reset and step."""

    _renderer: Renderer | None = None
    render_mode: str | None

    def _record(self) -> None:
        if self.render_mode is not None:
            if self._renderer is None:
                self._renderer = Renderer(self.render_mode)
            self._renderer.record(self.mission, 0)  # type: ignore[attr-defined]

    def render(self):
        if self.render_mode is None:
            import gymnasium as gym

            gym.logger.warn("render() called without a render_mode; pass render_mode=")
            return None
        if self._renderer is None:
            self._record()
        frame = self._renderer.draw(self.mission, 0)  # type: ignore[union-attr,attr-defined]
        return None if self.render_mode == "human" else frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
