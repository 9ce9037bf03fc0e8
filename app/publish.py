"""One alteration as one self-contained HTML file that plays offline: the app's scene, recorded frame by frame.

viser records the scene's messages with the time between them (``get_scene_serializer`` and ``insert_sleep``) and
writes them, compressed, into its own client build, which is one HTML file with every script inline: the file loads
nothing from the network. The meshes are sent once, when the arm is drawn; each frame after that only moves the
arm's links and the markers, so a frame costs a few hundred bytes. The arm is drawn by the app's
:class:`~kinencode_app.scene.Scene`, from the joint trajectory of the app's IK, with its meshes decimated.

The CLI (``kinencode publish``, ``kinencode export --html``) and the app's Publish button call this module.
"""

from __future__ import annotations

import dataclasses
import socket
from pathlib import Path

import viser

from kinencode.alter.alteration import Alteration
from kinencode.robots.ik import IKResult
from kinencode.io.atomic import atomic_write
from kinencode_app.scene import CAMERA_LOOK_AT, CAMERA_POSITION, Scene
from kinencode_app.readout import Readout
from kinencode_app.session import Computations, View
from kinencode_app.settings import Settings

__all__ = ["COMPARE_OFFSET", "MAX_FACES", "demo_html", "frames_of", "legend", "publish", "stimulus_html", "write_html"]

MAX_FACES = 2000
"""Faces per mesh part of a published arm (the Panda's 135 000 faces become about 48 000)."""
COMPARE_OFFSET = 0.6
"""Half the distance [m] between the two rooms of ``--compare``, along the lab's x axis."""
_COMPARE_CAMERA = (0.3, 2.0, 1.1)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def legend(view: View, *, original: bool = False) -> str:
    """The legend's lines: trial, method, c, ε̂ before and after, final distance (the figures of the readout)."""
    a = view.alteration
    if original:
        return f"trial {a.trial.id} · original (control)\nε̂ = {a.eps_original:.2f}"
    c = f"c = {a.c[-1]:.2f}" if view.settings.entry.timing == "offline" else f"mean c = {a.mean_c:.2f}"
    return (f"trial {a.trial.id} · {a.method} · e_des = {a.e_des}\n{c}\n"
            f"ε̂ {a.eps_original:.2f} → {a.eps:.2f}\nfinal distance {1000 * a.final_distance:.1f} mm")


def demo_html(view: View, *, compare: bool = False, original: bool = False, max_faces: int | None = MAX_FACES) -> str:
    """The view as one standalone HTML page that loops at the movement's real speed.

    Args:
        view: What to show; its ghost (the IK of the human path) must be solved for ``compare`` and ``original``.
        compare: The original movement (on the left, its arm on the human path) and the altered one (right) in one scene,
            playing in sync.
        original: The original movement alone (the control stimulus of a set).
        max_faces: Faces per mesh part of the arm (None: the full meshes).
    """
    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        return _record(server, view, compare=compare, original=original, max_faces=max_faces)
    finally:
        server.stop()


def _record(server: viser.ViserServer, view: View, *, compare: bool, original: bool, max_faces: int | None) -> str:
    if compare:
        # The camera looks back at the arms from across the table, so the lab's +x is on the observer's left.
        sides = [("/original", COMPARE_OFFSET, "human"), ("/altered", -COMPARE_OFFSET, "altered")]
    else:
        sides = [("/kinencode", 0.0, "human" if original else "altered")]
    scenes = []
    for prefix, dx, follow in sides:
        server.scene.add_frame(prefix, position=(dx, 0.0, 0.0), show_axes=False)
        scene = Scene(server, prefix=prefix, max_faces=max_faces)
        scene.show(view, 0, follow=follow)
        top = "original" if follow == "human" else "altered"
        text = legend(view, original=follow == "human")
        if compare:
            text = f"{top.upper()}\n{text}"
        server.scene.add_label(f"{prefix}/legend", text, position=(-0.45, 0.6, 0.45), anchor="bottom-left")
        scenes.append(scene)
    server.scene.add_label("/credit", "kinencode · De Lellis et al., IEEE L-CSS 2024", position=(-0.5, -0.2, -0.05),
                           font_screen_scale=0.7)
    camera = server.initial_camera
    camera.up = (0.0, 0.0, 1.0)
    if compare:
        camera.position, camera.look_at = _COMPARE_CAMERA, (0.0, 0.15, 0.0)
    else:
        camera.position, camera.look_at = CAMERA_POSITION, CAMERA_LOOK_AT

    serializer = server.get_scene_serializer()
    for k in range(view.n_frames):
        for scene in scenes:
            scene.pose(k)
        serializer.insert_sleep(view.dt)
    return serializer.as_html()


def publish(computations: Computations, settings: Settings, *, compare: bool = False,
            max_faces: int | None = MAX_FACES) -> str:
    """The HTML page of a trial and settings, as the app computes them (alteration, IK, ghost)."""
    if compare:
        # The left room's arm follows the human path: its IK is the ghost's, which the right room does not draw.
        view = computations.view(dataclasses.replace(settings, ghost=True))
        view = dataclasses.replace(view, settings=settings)
    else:
        view = computations.view(settings)
    return demo_html(view, compare=compare, max_faces=max_faces)


def stimulus_html(alteration: Alteration, ik: IKResult, human: IKResult, robot: str, original: bool) -> str:
    """The page of one stimulus of a set (a :data:`kinencode.stimuli.write.PageWriter`): the altered movement, or
    (``original``) the person's own."""
    a = alteration
    view = View(Settings(a.trial.id, e_des=a.e_des, robot=robot), a, ik, human, float(a.c[0]),
                Readout.of(a, ik, None))  # a page of a set: the set's manifest has the plausibility checks
    return demo_html(view, original=original)


def write_html(text: str, path: str | Path) -> Path:
    """Write a page atomically (a temporary file renamed into place)."""
    path = Path(path)
    with atomic_write(path, "w", encoding="utf-8") as f:
        f.write(text)
    return path


def frames_of(page: str) -> list[tuple[float, dict]]:
    """The recorded (time [s], message) pairs embedded in a page (for tests and inspection)."""
    import base64
    import re

    import msgspec
    import zstandard

    data = base64.b64decode(re.search(r'__VISER_EMBED_DATA__="([^"]+)"', page).group(1))
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=int.from_bytes(data[:8], "little"))
    n = int.from_bytes(inner[:8], "little")
    return [(float(t), m) for t, m in msgspec.msgpack.decode(inner[8:8 + n])["messages"]]

