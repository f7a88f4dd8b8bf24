"""The viewer: a viser scene of one episode at a time, its controls and its playback.

Contract: :class:`ViewerApp` takes a started ``viser.ViserServer`` and an opened
:class:`~fluidmanip.data.trajectories.TrajectoryFile` (an episode file, or a rollout file whose
episodes carry predictions), optionally a second rollout file whose ``predicted`` trajectories
belong to the first file's episodes of the same names. It draws the ground truth and, where there
are predictions, the prediction beside it or on top of it (:mod:`fluidmanip.viewer.sides`), and
adds the controls: episode choice, a frame slider, play / pause, playback speed (x real time),
layout, colouring (speed on viridis, or truth blue / prediction orange), the colour scale's top,
point size, mesh visibility, and for rollouts the per-frame Chamfer curve (mm; filled in the
background, :mod:`fluidmanip.viewer.chamfer`) with the current frame's value below it.

Frames are streamed: each change of frame sends that frame's particles (positions and colours)
and object poses, nothing else, so the page's memory and the start-up time do not grow with the
episode's length. Playback runs on a thread that sends at most ``MAX_UPDATES_PER_S`` frames a
second and skips frames to keep real time when a frame takes longer; viser drops updates of a
node that the browser has not received yet, and the browser applies what arrived between two of
its animation frames as one batch, so a slow browser shows fewer frames, never late ones. The
time readout and the Chamfer value follow playback four times a second.
All state changes go through one lock: slider callbacks, playback and the GUI may come from
different threads.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import viser
import viser.uplot

from fluidmanip.data.trajectories import EpisodeView, TrajectoryFile
from fluidmanip.errors import DataError
from fluidmanip.viewer import colors
from fluidmanip.viewer.chamfer import ChamferCurve
from fluidmanip.viewer.layout import camera_for, episode_extent, side_offset
from fluidmanip.viewer.sides import Side

MAX_UPDATES_PER_S = 30.0
LAYOUTS = ("side by side", "overlay", "ground truth only", "prediction only")
COLORINGS = ("speed", "source")
_TEXT_UPDATE_S = 0.25  # during playback, the time readout and the Chamfer value follow at this interval at most


def shared_episodes(truth: TrajectoryFile, rollout: TrajectoryFile | None) -> list[str]:
    """Episode names to offer: the truth file's, or those it shares with the rollout file."""
    if rollout is None:
        return list(truth.names)
    names = [n for n in truth.names if n in set(rollout.names)]
    if not names:
        raise DataError(f"{rollout.path} holds none of the episodes of {truth.path} "
                        f"({', '.join(rollout.names[:4])} vs {', '.join(truth.names[:4])}); was it rolled out on that file?")
    return names


class ViewerApp:
    def __init__(self, server: viser.ViserServer, truth: TrajectoryFile, rollout: TrajectoryFile | None = None,
                 episode: int = 0, frame: int = 0, layout: str = "side by side"):
        self.server, self.truth_file, self.rollout_file = server, truth, rollout
        self.names = shared_episodes(truth, rollout)
        self.has_prediction = rollout is not None or truth.is_rollout
        self.dt = truth.dt
        self._lock = threading.RLock()
        self._closed = threading.Event()
        self._wake = threading.Event()
        self.playing = False
        self.frame = 0
        self.frames = 1
        self.vmax = 1.0
        self.sides: dict[str, Side] = {}
        self.curve: ChamferCurve | None = None
        self._text_sent = 0.0
        self._plotted = -1
        if not 0 <= episode < len(self.names):
            raise DataError(f"--episode {episode} is out of range: {len(self.names)} episode(s) to show")
        server.scene.set_up_direction("+z")
        self._build_gui(layout)
        self.load_episode(self.names[episode], frame)
        self._player = threading.Thread(target=self._play_loop, name="viewer-playback", daemon=True)
        self._player.start()

    # ----------------------------------------------------------------------------------- GUI
    def _build_gui(self, layout: str) -> None:
        gui = self.server.gui
        with gui.add_folder("Episode"):
            self.episode_menu = gui.add_dropdown("episode", self.names, initial_value=self.names[0])
            self.info = gui.add_markdown("")
        with gui.add_folder("Time"):
            self.slider = gui.add_slider("frame", 0, 1, 1, 0)
            self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.speed = gui.add_slider("speed (x real time)", 0.1, 4.0, 0.1, 1.0)
            self.loop = gui.add_checkbox("loop", True)
            self.clock = gui.add_markdown("")
        with gui.add_folder("Display"):
            self.layout = gui.add_dropdown("layout", LAYOUTS, initial_value=layout.replace("-", " "),
                                           visible=self.has_prediction)
            self.coloring = gui.add_dropdown("colour", COLORINGS,
                                             initial_value="source" if layout == "overlay" else "speed")
            self.vmax_input = gui.add_number("max speed (m/s)", 1.0, min=0.001, step=0.01)
            self.point_size = gui.add_slider("point size (spacings)", 0.2, 3.0, 0.1, 0.6)
            self.show_meshes = gui.add_checkbox("meshes", True)
            self.legend = gui.add_html("")
        self.plot = None
        if self.has_prediction:
            with gui.add_folder("Chamfer distance"):
                self.plot = gui.add_uplot(
                    (np.zeros(1), np.zeros(1)),
                    (viser.uplot.Series(label="frame"), viser.uplot.Series(label="mm", stroke="#d62728", width=1.5)),
                    scales={"x": {"time": False, "auto": True}, "y": {"auto": True}}, aspect=1.6)
                self.chamfer_text = gui.add_markdown("")

        self.slider.on_update(lambda _: self.show(int(self.slider.value)))
        self.play_button.on_click(lambda _: self.set_playing(not self.playing))
        self.episode_menu.on_update(lambda _: self.load_episode(self.episode_menu.value, 0))
        self.layout.on_update(lambda _: self._apply_layout())
        self.coloring.on_update(lambda _: self.redraw())
        self.vmax_input.on_update(lambda _: self._set_vmax(float(self.vmax_input.value)))
        self.point_size.on_update(lambda _: self._apply_point_size())
        self.show_meshes.on_update(lambda _: [s.set_meshes_visible(self.show_meshes.value) for s in self.sides.values()])

    # ------------------------------------------------------------------------------ episodes
    def _episode_views(self, name: str) -> tuple[EpisodeView, EpisodeView | None]:
        ep = self.truth_file.episode(name)
        if self.rollout_file is not None:
            pred = self.rollout_file.episode(name)
            if pred.particles != ep.particles:
                raise DataError(f"episode {name}: the rollout predicts {pred.particles} particles, "
                                f"{self.truth_file.path} records {ep.particles}")
            return ep, pred
        return ep, (ep if ep.predicted is not None else None)

    def load_episode(self, name: str, frame: int = 0) -> None:
        """Replace the scene by episode ``name`` at ``frame``."""
        with self._lock:
            self.set_playing(False)
            if self.curve is not None:
                self.curve.cancel()
            for side in self.sides.values():
                side.remove()
            self.sides = {}
            ep, pred = self._episode_views(name)
            self.ep, self.pred_ep = ep, pred
            self.truth = ep.reader()
            self.pred = pred.reader(predicted=True) if pred is not None else None
            self.frames = ep.frames if pred is None else min(ep.frames, pred.frames)
            if not 0 <= frame < self.frames:
                raise DataError(f"--frame {frame} is out of range: episode {name} has {self.frames} frames")
            first = self.truth[frame]  # for the scene's extent
            sample = np.unique(np.linspace(0, self.frames - 1, min(8, self.frames)).astype(int))
            self.vmax = colors.default_vmax([self.truth.speed(int(t), self.dt) for t in sample])
            self.vmax_input.value = round(self.vmax, 3)
            self.extent = episode_extent(ep, first)
            self.offset = side_offset(self.extent)
            size = self.point_size.value * self.truth_file.spacing
            self.sides["truth"] = Side(self.server, "truth", "ground truth", ep, self.extent, size, first,
                                       self._colors(self.truth, frame, colors.TRUTH_RGB))
            if self.pred is not None:
                model = str(pred.attrs.get("model", "")) or "model"
                self.sides["prediction"] = Side(self.server, "prediction", f"prediction ({model})", ep, self.extent,
                                                size, self.pred[frame], self._colors(self.pred, frame, colors.PREDICTION_RGB),
                                                offset=self.offset)
            self._apply_layout(move_camera=True)
            self.slider.max = self.frames - 1
            self.info.content = (f"**{name}** · {ep.particles:,} particles · {self.frames} frames at "
                                 f"{1.0 / self.dt:.0f} fps · scene `{self.truth_file.meta.get('scene', '')}`")
            if self.episode_menu.value != name:
                self.episode_menu.value = name
            self.frame = -1
            if self.pred is not None:
                self._plotted = -1
                self.curve = ChamferCurve(ep.reader(), pred.reader(predicted=True), self.frames,
                                          on_progress=lambda _: self._locked(self._update_plot)).start()
            self.slider.value = frame
            self.show(frame)

    # ------------------------------------------------------------------------------- drawing
    def _by_source(self) -> bool:
        return self.coloring.value == "source" and self.has_prediction

    def _colors(self, reader, t: int, rgb) -> np.ndarray:
        """``[N, 3]`` speed colours, or in source colouring the side's one colour ``[3]``."""
        if self._by_source():
            return np.asarray(rgb, np.uint8)
        return colors.speed_colors(reader.speed(t, self.dt), self.vmax)

    def show(self, t: int, force: bool = False) -> None:
        """Send frame ``t`` (clipped to the episode) to every browser."""
        with self._lock:
            t = int(np.clip(t, 0, self.frames - 1))
            if "truth" not in self.sides or (t == self.frame and not force):
                return  # nothing drawn yet (an episode is loading), or already shown
            self.frame = t
            with self.server.atomic():
                self.sides["truth"].update(t, self.truth[t], self._colors(self.truth, t, colors.TRUTH_RGB))
                if "prediction" in self.sides:
                    self.sides["prediction"].update(t, self.pred[t], self._colors(self.pred, t, colors.PREDICTION_RGB))
            # Text and plot are extra messages per frame: during playback they follow at a slower pace.
            now = time.perf_counter()
            if not self.playing or now - self._text_sent >= _TEXT_UPDATE_S:
                self._text_sent = now
                self.clock.content = f"t = {t * self.dt:.3f} s (frame {t} of {self.frames - 1})"
                self._update_plot()

    def redraw(self) -> None:
        with self._lock:
            self.legend.content = (colors.colorbar_html(self.vmax) if self.coloring.value == "speed" or not self.has_prediction
                                   else "<small>ground truth: blue · prediction: orange</small>")
            self.show(self.frame, force=True)

    def _set_vmax(self, vmax: float) -> None:
        with self._lock:
            self.vmax = max(vmax, 1e-6)
            self.redraw()

    def _apply_point_size(self) -> None:
        for s in self.sides.values():
            s.set_point_size(self.point_size.value * self.truth_file.spacing)

    def _apply_layout(self, move_camera: bool = False) -> None:
        with self._lock:
            mode = self.layout.value if self.has_prediction else "ground truth only"
            pred = self.sides.get("prediction")
            self.sides["truth"].set_visible(mode != "prediction only")
            if pred is not None:
                pred.set_visible(mode != "ground truth only")
                pred.set_offset(self.offset if mode == "side by side" else np.zeros(3))
                pred.label.visible = mode != "overlay"
            if mode == "overlay" and self.coloring.value == "speed" and not move_camera:
                self.coloring.value = "source"  # two speed-coloured clouds in one place cannot be told apart
            if move_camera:
                pos, look = camera_for(self.extent, self.offset if mode == "side by side" and pred is not None else None)
                self.server.initial_camera.position = pos
                self.server.initial_camera.look_at = look
                self.server.initial_camera.up = (0.0, 0.0, 1.0)
                for client in self.server.get_clients().values():
                    client.camera.position, client.camera.look_at = pos, look
            self.redraw()

    def _locked(self, fn) -> None:
        with self._lock:
            fn()

    def _update_plot(self) -> None:
        if self.plot is None or self.curve is None:
            return
        values = self.curve.values.copy()
        done = np.count_nonzero(~np.isnan(values))  # a prefix: the curve is computed in frame order
        if done != self._plotted:  # the plot gets the frames computed so far (uPlot takes no NaN)
            self._plotted = done
            self.plot.data = (np.arange(done, dtype=np.float64), values[:done])
        v = values[self.frame]
        mean = np.nanmean(values) if done else float("nan")
        self.chamfer_text.content = (f"frame {self.frame}: {'…' if np.isnan(v) else f'{v:.2f} mm'} · mean "
                                     f"{mean:.2f} mm" + ("" if done == self.frames else f" ({done}/{self.frames} frames)"))

    # ------------------------------------------------------------------------------ playback
    def set_playing(self, playing: bool) -> None:
        with self._lock:
            self.playing = bool(playing)
            self.play_button.label = "Pause" if self.playing else "Play"
            self.play_button.icon = viser.Icon.PLAYER_PAUSE if self.playing else viser.Icon.PLAYER_PLAY
            if self.playing and self.frame >= self.frames - 1:
                self.slider.value = 0
        self._wake.set()

    def _play_loop(self) -> None:
        budget, last = 0.0, time.perf_counter()
        while not self._closed.is_set():
            if not self.playing:
                self._wake.wait(0.2)
                self._wake.clear()
                budget, last = 0.0, time.perf_counter()
                continue
            start = time.perf_counter()
            budget += (start - last) * float(self.speed.value) / self.dt  # frames owed to real time
            last = start
            step = int(budget)
            if step >= 1:
                budget -= step
                with self._lock:
                    nxt, stop = self.frame + step, False
                    if nxt >= self.frames:
                        if self.loop.value:
                            nxt %= self.frames
                        else:
                            nxt, stop = self.frames - 1, True
                    self.slider.value = nxt
                    # The slider's callback may run later, on the server's thread: shown here, the last frame is
                    # drawn before playback reports itself stopped (the callback then finds it already shown).
                    self.show(nxt)
                    if stop:
                        self.set_playing(False)
                        self.show(nxt, force=True)  # with the frame's text, which playback sends at a slower pace
            time.sleep(max(0.0, 1.0 / MAX_UPDATES_PER_S - (time.perf_counter() - start)))

    def close(self) -> None:
        self._closed.set()
        self._wake.set()
        if self.curve is not None:
            self.curve.cancel()
        self._player.join(timeout=2.0)
