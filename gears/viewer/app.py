"""``gears view``: clips in the browser (viser). The GUI picks the object and the take of a
:class:`~gears.viewer.sources.ClipCatalog`, plays the clip (play/pause, frame slider, speed),
toggles its hands, lays them out side by side or overlaid and prints each visible hand's
PD and C-IoU at the current frame.

:func:`build_viewer` makes the viewer on a running server (tests drive it through
:meth:`Viewer.set_frame`); :func:`serve` runs one until Ctrl-C.
"""

from __future__ import annotations

import signal
import threading
import time

import numpy as np
import viser

from gears.viewer.scene import LAYOUTS, OVERLAID, TINT_NAMES, ClipScene
from gears.viewer.sources import ClipCatalog
from model.clips import Clip, HandContacts, clip_contacts
from pipeline.errors import UserError, error_line

SPEEDS = {"0.25x": 0.25, "0.5x": 0.5, "1x": 1.0, "2x": 2.0}


def frame_text(clip: Clip, contacts: dict[str, HandContacts], t: int, labels, layout: str) -> str:
    """The GUI's markdown for frame t (0-based) of ``clip``: the frame number and each of
    ``labels``' PD (mm) and C-IoU (%, against the truth) at that frame."""
    lines = [f"**frame {t + 1} / {clip.num_frames}** ({clip.fps:g} fps)", ""]
    for i, label in enumerate(clip.hands):
        if label not in labels:
            continue
        c = contacts[label]
        name = f"{label} ({TINT_NAMES[i % len(TINT_NAMES)]})" if layout == OVERLAID else label
        line = f"- {name}: PD {c.pd_mm[t]:.1f} mm"
        if clip.truth and label != clip.truth:
            line += f", C-IoU {c.ciou_pct[t]:.0f} %" if np.isfinite(c.ciou_pct[t]) else ", C-IoU - (no true contact)"
        lines.append(line)
    return "\n".join(lines)


def legend(clip: Clip) -> str:
    """What the object's colours mean."""
    if clip.truth:
        return ("object faces: *orange* predicted contact only, *green* true only, *magenta* both, "
                "*blue-grey* none (the ground truth's own: green)")
    return "object faces: *orange* in contact, *blue-grey* not"


class Viewer:
    """The viewer on ``server``: ``scene`` (the current clip's :class:`ClipScene`, its
    handles in ``scene.panels``), ``frame``, :meth:`set_frame`, :meth:`load`."""

    def __init__(self, server: viser.ViserServer, catalog: ClipCatalog):
        self.server, self.catalog = server, catalog
        self.scene: ClipScene | None = None
        self.key: str | None = None
        self.playing = False
        self._lock = threading.RLock()           # the scene and the frame
        self._load_lock = threading.Lock()       # one clip load at a time
        self._stop = threading.Event()
        server.scene.set_up_direction("+z")
        gui = server.gui
        gui.add_markdown(f"**{catalog.title}**")
        first = catalog.objects[0]
        self.object_menu = gui.add_dropdown("object", catalog.objects, initial_value=first,
                                            disabled=len(catalog.objects) == 1)
        self.take_menu = gui.add_dropdown("take", tuple(catalog.takes[first]),
                                          disabled=len(catalog.takes[first]) == 1 and len(catalog.objects) == 1)
        self.status = gui.add_markdown("")
        self.play_button = gui.add_button("Play")
        self.slider = gui.add_slider("frame", 1, 2, 1, 1)
        self.speed_menu = gui.add_dropdown("speed", tuple(SPEEDS), initial_value="1x")
        self.layout_menu = gui.add_dropdown("layout", LAYOUTS, initial_value=LAYOUTS[0])
        self.colour_menu = gui.add_dropdown("contacts of", ("-",), visible=False)
        self.hand_folder = gui.add_folder("hands")
        self.checkboxes: dict[str, viser.GuiCheckboxHandle] = {}
        self.text = gui.add_markdown("")
        self.legend = gui.add_markdown("")

        self.object_menu.on_update(lambda _: self._object_chosen())
        self.take_menu.on_update(lambda _: self._take_chosen())
        self.play_button.on_click(lambda _: self.toggle_play())
        self.slider.on_update(lambda _: self._slider_moved())
        self.layout_menu.on_update(lambda _: self._arrange(aim=True))
        self.colour_menu.on_update(lambda _: self._arrange())
        self.load(next(iter(catalog.takes[first].values())))
        self._player = threading.Thread(target=self._play, name="gears-view-player", daemon=True)
        self._player.start()

    @property
    def frame(self) -> int:
        return self.scene.frame if self.scene else 0

    def load(self, key: str) -> None:
        """Show the clip ``key`` of the catalog (from frame 0); a clip that cannot be read
        is reported in the GUI and the previous one stays."""
        with self._load_lock:
            if key == self.key:
                return
            self.status.content = f"*loading {key} ...*"
            try:
                clip = self.catalog.load(key)
                contacts = clip_contacts(clip)
            except UserError as exc:
                self.status.content = f"could not load {key}: {error_line(exc)}"
                return
            with self._lock:
                self.playing = False
                self.play_button.label = "Play"
                if self.scene is not None:
                    self.scene.remove()
                self.key, self.scene = key, ClipScene(self.server, clip, contacts)
                for box in self.checkboxes.values():
                    box.remove()
                with self.hand_folder:
                    self.checkboxes = {label: self.server.gui.add_checkbox(label, True) for label in clip.hands}
                for box in self.checkboxes.values():
                    box.on_update(lambda _: self._arrange())
                self.colour_menu.options = tuple(clip.hands)
                self.colour_menu.value = next(iter(clip.hands))
                self.slider.max = max(clip.num_frames, 2)
                self.slider.disabled = clip.num_frames == 1
                self.legend.content = legend(clip)
                self._arrange(aim=True)
                self.set_frame(0)
            self.status.content = ""

    def set_frame(self, t: int) -> None:
        """Draw frame t (0-based, clamped to the clip) and move the slider there."""
        with self._lock:
            scene = self.scene
            t = int(min(max(t, 0), scene.clip.num_frames - 1))
            scene.show(t)
            self.text.content = frame_text(scene.clip, scene.contacts, t, scene.visible, scene.layout)
            self.slider.value = t + 1

    def toggle_play(self) -> None:
        with self._lock:
            self.playing = not self.playing
            self.play_button.label = "Pause" if self.playing else "Play"

    def close(self) -> None:
        """Stop the player thread."""
        self._stop.set()
        self._player.join(timeout=2.0)

    def _object_chosen(self) -> None:
        takes = self.catalog.takes[self.object_menu.value]
        self.take_menu.options = tuple(takes)
        self.take_menu.value = next(iter(takes))
        self._take_chosen()

    def _take_chosen(self) -> None:
        key = self.catalog.takes[self.object_menu.value].get(self.take_menu.value)
        if key is not None:
            self.load(key)

    def _slider_moved(self) -> None:
        with self._lock:
            if self.scene is not None and int(self.slider.value) - 1 != self.scene.frame:
                self.set_frame(int(self.slider.value) - 1)

    def _arrange(self, aim: bool = False) -> None:
        with self._lock:
            scene = self.scene
            if scene is None:
                return
            layout = self.layout_menu.value
            visible = [label for label, box in self.checkboxes.items() if box.value]
            colour_by = self.colour_menu.value if self.colour_menu.value in scene.labels else scene.labels[0]
            self.colour_menu.visible = layout == OVERLAID
            scene.arrange(layout, visible, colour_by)
            self.text.content = frame_text(scene.clip, scene.contacts, scene.frame, scene.visible, scene.layout)
            if aim:
                position, look_at = scene.camera()
                self.server.initial_camera.position = position
                self.server.initial_camera.look_at = look_at
                for client in self.server.get_clients().values():
                    if client.camera.update_timestamp == 0.0:   # its camera not reported yet
                        continue
                    with client.atomic():
                        client.camera.position = position
                        client.camera.look_at = look_at

    def _play(self) -> None:
        due = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                scene, playing = self.scene, self.playing
            if scene is None or not playing:
                due = time.monotonic()
                self._stop.wait(0.05)
                continue
            interval = 1.0 / (scene.clip.fps * SPEEDS[self.speed_menu.value])
            due = max(due + interval, time.monotonic() - interval)    # late (a busy machine): no catch-up burst
            self._stop.wait(max(0.0, due - time.monotonic()))
            with self._lock:
                if self.playing and self.scene is scene:
                    self.set_frame((scene.frame + 1) % scene.clip.num_frames)


def build_viewer(server: viser.ViserServer, catalog: ClipCatalog) -> Viewer:
    """The viewer of ``catalog`` on ``server``, its first clip loaded."""
    return Viewer(server, catalog)


def _interrupt_once(signum, frame) -> None:
    """SIGINT handler: the first Ctrl-C stops the viewer, later ones (an impatient second
    press during the shutdown) are ignored, so the exit stays clean."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def serve(catalog: ClipCatalog, host: str, port: int) -> int:
    """Run the viewer of ``catalog`` at http://host:port until Ctrl-C (-> 0)."""
    server = viser.ViserServer(host=host, port=port, verbose=False)
    viewer = None
    previous = signal.signal(signal.SIGINT, _interrupt_once)
    try:
        viewer = build_viewer(server, catalog)
        print(f"gears view: open http://{host}:{server.get_port()} in a browser (Ctrl-C stops)", flush=True)
        while True:
            # short sleeps: the kernel may hand SIGINT to one of viser's threads, and Python runs
            # the handler only when the main thread next runs (a long sleep would not notice)
            time.sleep(0.2)
    except KeyboardInterrupt:   # the process is on its way out: further Ctrl-C stay ignored
        previous = signal.SIG_IGN
        return 0
    finally:
        try:
            if viewer is not None:
                viewer.close()
            server.stop()
        finally:
            signal.signal(signal.SIGINT, previous)
