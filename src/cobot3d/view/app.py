"""``cobot3d view``: the viser server, its panel, and the update loop (docs/viewer.md).

:class:`Viewer` owns a :class:`viser.ViserServer` bound to ``host`` (127.0.0.1 unless
told), a :class:`~cobot3d.view.scene.CobotScene` and one source of states
(:mod:`cobot3d.view.sources`): a real-time simulation in a child process, a running
``cobot3d run``'s telemetry, or a log with a timeline. :meth:`Viewer.step` poses the
scene from the latest state (≈ 30 Hz in :meth:`Viewer.run`); the panel and the plots
follow at 5 Hz.

The viewer's API (used by the panel, the gizmo and the tests):
:meth:`~Viewer.set_drag_target` (the gizmo's callback calls it), :meth:`~Viewer.frame`,
:meth:`~Viewer.request_mode`, :meth:`~Viewer.request_guide`, :meth:`~Viewer.seek`,
:meth:`~Viewer.play` / :meth:`~Viewer.pause`.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Any

import numpy as np
import viser
import viser.uplot

from cobot3d.params import RobotParams
from cobot3d.types import Mode, SafeState, Vec3, WatchdogState
from cobot3d.view.scene import CobotScene
from cobot3d.view.sources import LogSource, SimSource, TelemetrySource, guide_points

__all__ = ["SPEEDS", "Viewer"]

#: Replay speeds offered by the timeline.
SPEEDS: tuple[str, ...] = ("0.25×", "0.5×", "1×", "2×", "4×", "10×")
_PLOT_S = 10.0  # seconds of history in the live plots
_FRAME_S = 1.0 / 30.0
_PANEL_S = 0.2


def _name(enum: Any, value: Any) -> str:
    try:
        return str(enum(int(value)).name).lower()
    except (TypeError, ValueError):
        return "?" if value is None else str(value)


def _mode_guides(specs: Any) -> dict[int, Any]:
    """The guides of a schedule's modes by :class:`Mode` number (:func:`guide_of`)."""
    from cobot3d.view.modes import guide_of

    return {int(Mode[s.mode.upper()]): guide_of(s) for s in specs}


def _fmt(v: Any, scale: float = 1.0, digits: int = 2) -> str:
    if v is None or not isinstance(v, int | float) or not math.isfinite(v):
        return "–"
    return f"{v * scale:.{digits}f}"


class Viewer:
    """The browser view (module docstring). ``source`` is a started
    :class:`SimSource`, :class:`TelemetrySource` or :class:`LogSource`."""

    def __init__(
        self,
        source: SimSource | TelemetrySource | LogSource,
        params: RobotParams,
        *,
        path: Any = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        push: bool = False,
        title: str = "cobot3d",
        guides: tuple[str, ...] = (),
        mode_guides: dict[int, Any] | None = None,
    ) -> None:
        self.source, self.params, self.push = source, params, push
        self.md: Any = None
        self.mode_in: Any = None
        self.guide_in: Any = None
        self.play_btn: Any = None
        self.time_in: Any = None
        self.speed_in: Any = None
        self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        self.host, self.port = host, int(self.server.get_port())
        self.server.initial_camera.position = (0.62, -0.56, 0.78)
        self.server.initial_camera.look_at = (0.13, 0.0, 0.14)
        self.scene = CobotScene(self.server, params)
        self.scene.set_guide(guide_points(path) if path is not None else None)
        self.scene.set_mode_guides(mode_guides or {})
        self._lock = threading.Lock()
        self._target: Vec3 | None = None
        self._dragging = False
        self._last: dict[str, Any] | None = None
        self._t_panel = 0.0
        self._hist: deque[tuple[float, ...]] = deque(maxlen=int(_PLOT_S * 60))
        self.frames = 0  #: frames posed so far
        # timeline (replay)
        self._t_play = 0.0
        self._playing = False
        self._speed = 1.0
        self._wall = time.monotonic()
        self._build_panel(guides)
        self.drags = 0  #: gizmo gestures started (mouse drags in a browser)
        if push:
            self.scene.add_gizmo().on_update(self._on_gizmo)

        if isinstance(source, LogSource):
            self._t_play = source.t0

    def _on_gizmo(self, event: Any) -> None:
        """The gizmo moved: its position is the drag target; released: let go."""
        phase = getattr(event, "phase", "update")
        if phase == "end":
            self._dragging = False
            self.set_drag_target(None)
            return
        if phase == "start":
            self.drags += 1
        self._dragging = True
        x, y, z = (float(v) for v in self.scene.gizmo.position)
        self.set_drag_target((x, y, z))

    # -- panel -------------------------------------------------------------------------
    def _build_panel(self, guides: tuple[str, ...]) -> None:
        gui = self.server.gui
        src = self.source
        kind = {SimSource: "simulation (real time)", TelemetrySource: "attached"}.get(
            type(src), "replay"
        )
        gui.add_markdown(f"**3D Cobot** — {kind}")
        self.md = gui.add_markdown("waiting for the first state…")
        if isinstance(src, SimSource):
            with gui.add_folder("Drive"):
                self.mode_in = gui.add_dropdown("Mode", src.modes, initial_value=src.modes[0])
                self.mode_in.on_update(lambda _: self.request_mode(self.mode_in.value))
                if len(guides) > 1:
                    self.guide_in = gui.add_dropdown("Guide", guides, initial_value=guides[0])
                    self.guide_in.on_update(lambda _: self.request_guide(self.guide_in.value))
                gui.add_markdown(
                    "Drag the orange handle's gizmo: the drag pulls the handle "
                    "(a spring); the cobot steers it along the guide."
                    if self.push
                    else "Pushing is off (`--no-push`)."
                )
        elif isinstance(src, TelemetrySource):
            with gui.add_folder("Run"):
                names = src.modes
                self.mode_in = gui.add_dropdown("Mode", names, initial_value=names[0])
                self.mode_in.on_update(lambda _: src.command("mode", self.mode_in.value))
                estop = gui.add_button("E-stop (LOCK)", color="red")
                estop.on_click(lambda _: src.command("estop"))
                rearm = gui.add_button("Re-arm")
                rearm.on_click(lambda _: src.command("rearm"))
                gui.add_markdown(
                    "Drag the orange handle's gizmo: the drag pulls the simulated person's "
                    "hand (the run must be `cobot3d run --io sim --accept-push`)."
                    if self.push
                    else "Pushing is off (`--push` turns it on)."
                )
        else:
            with gui.add_folder("Timeline"):
                self.play_btn = gui.add_button("Play")
                self.play_btn.on_click(lambda _: self.pause() if self._playing else self.play())
                self.time_in = gui.add_slider(
                    "t (s)",
                    min=src.t0,
                    max=max(src.t1, src.t0 + 1e-3),
                    step=0.01,
                    initial_value=src.t0,
                )
                self.time_in.on_update(self._on_slider)
                self.speed_in = gui.add_dropdown("Speed", SPEEDS, initial_value="1×")
                self.speed_in.on_update(
                    lambda _: setattr(self, "_speed", float(self.speed_in.value.rstrip("×")))
                )
        z = np.zeros(2)
        self.err_plot = gui.add_uplot(
            data=(z, z),
            series=(
                viser.uplot.Series(label="t (s)"),
                viser.uplot.Series(label="guide error (mm)", stroke="green", width=2),
            ),
            title="guide error",
            scales={"x": viser.uplot.Scale(time=False, auto=True)},
            aspect=2.0,
        )
        colors = ("red", "green", "blue")
        self.steer_plot = gui.add_uplot(
            data=(z, z, z, z, z, z, z),
            series=(
                viser.uplot.Series(label="t (s)"),
                *(viser.uplot.Series(label=f"φ{i + 1} cmd", stroke=colors[i]) for i in range(3)),
                *(
                    viser.uplot.Series(label=f"φ{i + 1} meas", stroke=colors[i], dash=(4.0, 4.0))
                    for i in range(3)
                ),
            ),
            title="steering angles (rad)",
            scales={"x": viser.uplot.Scale(time=False, auto=True)},
            aspect=2.0,
        )

    def _panel(self, f: dict[str, Any]) -> None:
        mode = _name(Mode, f.get("mode"))
        safe = _name(SafeState, f.get("safe_state"))
        wd = f.get("watchdog_name") or _name(WatchdogState, f.get("watchdog"))
        late = f.get("lateness_max_s")
        lines = [
            f"| t | {_fmt(f.get('t_s'))} s |",
            "|---|---|",
            f"| mode | {mode}{'' if safe in ('none', '?') else f' ({safe})'} |",
            f"| guide error | {_fmt(f.get('guide_error_m'), 1e3)} mm |",
            f"| δ | {_fmt(f.get('delta_meas'), 1.0, 4)} |",
            f"| σ_min | {_fmt(f.get('sigma_min_meas'), 1.0, 4)} |",
            f"| i_ac | {_fmt(f.get('iac_meas'), 1.0, 3)} |",
            f"| speed | {_fmt(f.get('speed_est_m_per_s'), 1e3, 0)} mm/s |",
            f"| loop rate | {_fmt(f.get('rate_hz'), 1.0, 0)} Hz |",
            f"| lateness | {_fmt(f.get('lateness_s'), 1e6, 0)} µs "
            f"(worst recent {_fmt(late, 1e6, 0)} µs) |",
            f"| watchdog | {str(wd).lower()} |",
        ]
        if isinstance(self.source, SimSource):
            ev = self.source.last_event()
            if ev:
                lines.append(f"| last event | {ev} |")
        elif isinstance(self.source, TelemetrySource) and self.source.error:
            lines.append(f"| the run said | {self.source.error} |")
        self.md.content = "\n".join(lines)

    def _plots(self) -> None:
        src = self.source
        if isinstance(src, LogSource):
            names = ("guide_error_m", "steering_cmd_rad", "steering_meas_rad")
            t, e, c, m = src.window(self._t_play, _PLOT_S, names)
            self.err_plot.data = (t, e * 1e3)
            self.steer_plot.data = (t, *(c[:, i] for i in range(3)), *(m[:, i] for i in range(3)))
            return
        if len(self._hist) < 2:
            return
        h = np.asarray(self._hist, dtype=float)
        h = np.where(np.isfinite(h), h, np.nan)
        self.err_plot.data = (h[:, 0], h[:, 1] * 1e3)
        self.steer_plot.data = tuple(h[:, k] for k in (0, 2, 3, 4, 5, 6, 7))

    # -- API ---------------------------------------------------------------------------
    def set_drag_target(self, target: Vec3 | None) -> None:
        """Drag the handle toward ``target`` ({B}, m), or let go (None). Only with
        pushing on: a simulation, or a run that accepts pushes (attached)."""
        if not self.push or not isinstance(self.source, SimSource | TelemetrySource):
            return
        with self._lock:
            self._target = target
        if target is not None and not self._dragging and self.scene.gizmo is not None:
            self.scene.gizmo.position = target  # moved by the API: the gizmo shows where
        self.source.set_target(target)

    @property
    def drag_target(self) -> Vec3 | None:
        """The point being dragged to (None: not dragging)."""
        return self._target

    def request_mode(self, name: str) -> None:
        """A mode of the simulation's ``SimSource.modes`` or a
        :class:`~cobot3d.types.Mode` name (attached run)."""
        if isinstance(self.source, SimSource):
            self.source.request_mode(name)
        elif isinstance(self.source, TelemetrySource):
            self.source.command("mode", name)

    def request_guide(self, name: str) -> None:
        """Guide along the path of the shipped scenario ``name`` (simulation)."""
        if not isinstance(self.source, SimSource):
            return
        from cobot3d.scenario import load_scenario

        self.source.request_guide(name)
        self.scene.set_guide(guide_points(load_scenario(name).simulation.path))
        self.scene.clear_trail()

    def load_guide_later(self, simulation: Any) -> threading.Thread:
        """Draw the guides of ``simulation()`` (a :class:`~cobot3d.sim.runner.Simulation`
        or None) once a thread has built it: the replay starts without waiting for it."""

        def work() -> None:
            sim = simulation()
            if sim is not None:
                self.scene.set_guide(guide_points(sim.path))
                self.scene.set_mode_guides(_mode_guides(sim.modes))

        th = threading.Thread(target=work, daemon=True, name="guide")
        th.start()
        return th

    def frame(self) -> dict[str, Any] | None:
        """The state shown last."""
        return self._last

    def play(self) -> None:
        """Replay: play from the timeline's time."""
        self._playing, self._wall = True, time.monotonic()
        if self.play_btn is not None:
            self.play_btn.label = "Pause"

    def pause(self) -> None:
        """Replay: pause."""
        self._playing = False
        if self.play_btn is not None:
            self.play_btn.label = "Play"

    def seek(self, t: float) -> None:
        """Replay: go to time ``t`` (s)."""
        if self.time_in is not None:
            self.time_in.value = t  # the slider's callback scrubs
        self._scrub(t)

    def _on_slider(self, event: Any) -> None:
        """The timeline's slider moved in a browser (the server's own updates of it, while
        playing, come with no client and are not scrubs)."""
        if getattr(event, "client", None) is not None:
            self._scrub(float(self.time_in.value))

    def _scrub(self, t: float) -> None:
        if isinstance(self.source, LogSource):
            if abs(t - self._t_play) > 0.05:
                self.scene.clear_trail()
            self._t_play = min(max(t, self.source.t0), self.source.t1)
            self._wall = time.monotonic()

    @property
    def time(self) -> float:
        """Replay: the timeline's time (s)."""
        return self._t_play

    # -- loop --------------------------------------------------------------------------
    def step(self) -> bool:
        """Pose the scene from the latest state; True if there was one."""
        src = self.source
        now = time.monotonic()
        if isinstance(src, LogSource):
            if self._playing:
                t = self._t_play + (now - self._wall) * self._speed
                self._wall = now
                if t >= src.t1:
                    t = src.t1
                    self.pause()
                self._t_play = t
                if self.time_in is not None and now - self._t_panel >= _PANEL_S:
                    self.time_in.value = round(t, 2)
            f = src.frame(src.index(self._t_play))
        else:
            got = src.latest()
            if got is None or "theta_rad" not in got or "steering_meas_rad" not in got:
                return False
            f = got
        if f is self._last:
            return True
        self._last = f
        poses = self.scene.update(f)
        if self.push and self.scene.gizmo is not None:
            target = self._target
            if target is None and not self._dragging:
                self.scene.gizmo.position = poses.handle.position
            self.scene.show_drag(poses.handle.position, target)
        if not isinstance(src, LogSource):
            c, m = f.get("steering_cmd_rad", (math.nan,) * 3), f["steering_meas_rad"]
            self._hist.append((f["t_s"], f.get("guide_error_m", math.nan), *c, *m))
        if now - self._t_panel >= _PANEL_S:
            self._t_panel = now
            self._panel(f)
            self._plots()
        self.frames += 1
        return True

    def run(self, stop: threading.Event | None = None) -> None:
        """Update at ≈ 30 Hz until ``stop`` is set (or Ctrl-C)."""
        stop = stop or threading.Event()
        nxt = time.monotonic()
        while not stop.is_set():
            self.step()
            if isinstance(self.source, SimSource) and not self.source.alive:
                raise RuntimeError(self.source.last_event() or "the simulation ended")
            nxt += _FRAME_S
            delay = nxt - time.monotonic()
            if delay < 0:
                nxt = time.monotonic()
            else:
                stop.wait(delay)

    def close(self) -> None:
        """Stop the server and the source."""
        try:
            self.server.stop()
        finally:
            self.source.close() if not isinstance(self.source, LogSource) else None
