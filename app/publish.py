"""One alteration as one self-contained HTML file that plays offline: the app's scene, recorded frame by frame.

viser records the scene's messages with the time between them (``get_scene_serializer`` and ``insert_sleep``) and
writes them, compressed, into its own client build, which is one HTML file with every script inline: the file loads
nothing from the network. The meshes are sent once, when the arm is drawn; each frame after that only moves the
arm's links and the markers, so a frame costs a few hundred bytes. The arm is drawn by the app's
:class:`~kinencode_app.scene.Scene`, from the joint trajectory of the app's IK, with its meshes decimated.

The page keeps time. viser's player adds the wall-clock time between two firings of its timer, whenever they come,
but where the recording ends it starts again from zero and drops the time by which that firing overshot the end. A
movement lasts under a second, and a loaded machine fires the timer about once a second: every firing overshot the
end, so the page showed one still frame. :func:`keep_time` changes that one expression of viser's client in the page:
the time past the end is carried into the next loop, so the frame shown is the frame of the elapsed time modulo the
movement's duration, however late the timer fires (it fails, naming viser's version, where the client differs).

The CLI (``kinencode publish``, ``kinencode export --html``) and the app's Publish button call this module.
"""

from __future__ import annotations

import dataclasses
import functools
import socket
from pathlib import Path

import viser

from kinencode.alter.alteration import Alteration
from kinencode.io.atomic import atomic_write
from kinencode.robots.ik import IKResult
from kinencode_app.readout import Readout
from kinencode_app.scene import CAMERA_LOOK_AT, CAMERA_POSITION, Scene
from kinencode_app.session import Computations, View
from kinencode_app.settings import Settings

__all__ = ["COMPARE_OFFSET", "MAX_FACES", "demo_html", "frames_of", "keep_time", "legend", "publish", "stimulus_html",
           "write_html"]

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
        compare: The original movement (on the left, its arm on the human path) and the altered one (right) in one
            scene, playing in sync.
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
    return keep_time(serializer.as_html())


_PLAYER_TICK = "C.current.currentTime+=(r-t)/1e3*e,t=r,w()"
"""viser's player (``FilePlayback.tsx``, as built): add the time since the last firing, then play up to it."""
_PLAYER_TICK_KEEPING_TIME = (
    "C.current.currentTime+=(r-t)/1e3*e,t=r,"
    "f.durationSeconds>0&&C.current.currentTime>=f.durationSeconds&&(C.current.currentTime=f.messages[0][0]+"
    "(C.current.currentTime-f.messages[0][0])%(f.durationSeconds-f.messages[0][0]||f.durationSeconds),"
    "C.current.currentIndex=0),w()")
"""The same, with the time past the end carried into the next loop (index 0: the scene is replayed up to it)."""
_BASE88 = "!#$%()*+,-./0123456789:;=?@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_abcdefghijklmnopqrstuvwxyz{|}~"
"""The alphabet of viser's packed client (5 characters per 4 bytes; the page's ``de``)."""


def keep_time(page: str) -> str:
    """A viser page whose player takes the time shown from the elapsed time across loops (see the module docstring)."""
    import re

    m = re.search(r'<script data-p="([^"]*)" data-ss="(\d+)" data-cs="(\d+)">', page)
    if m is None:
        raise RuntimeError(f"viser {viser.__version__}: its page holds no packed client to make keep time")
    return page[:m.start()] + _patched_client(m.group(0)) + page[m.end():]


@functools.lru_cache(maxsize=2)
def _patched_client(tag: str) -> str:
    import re

    import zstandard

    packed, ss, cs = re.fullmatch(r'<script data-p="([^"]*)" data-ss="(\d+)" data-cs="(\d+)">', tag).groups()
    data = zstandard.ZstdDecompressor().decompress(_unpack(packed), max_output_size=int(ss) + int(cs))
    style, code = data[: int(ss)], data[int(ss):].decode("utf-8")
    if code.count(_PLAYER_TICK) != 1:
        raise RuntimeError(f"viser {viser.__version__}: its player's tick is not the one kinencode makes keep time")
    code_bytes = code.replace(_PLAYER_TICK, _PLAYER_TICK_KEEPING_TIME).encode("utf-8")
    packed = _pack(zstandard.ZstdCompressor(level=10).compress(style + code_bytes))
    return f'<script data-p="{packed}" data-ss="{len(style)}" data-cs="{len(code_bytes)}">'


def _unpack(text: str) -> bytes:
    """viser's base-88 text as bytes (the page's ``de``)."""
    digit = {ch: i for i, ch in enumerate(_BASE88)}
    out = bytearray()
    whole = len(text) // 5 * 5
    for i in range(0, len(text), 5):
        v = 0
        for ch in text[i:i + 5]:
            v = v * 88 + digit[ch]
        out += v.to_bytes(4 if i < whole else len(text) - whole - 1, "big")
    return bytes(out)


def _pack(data: bytes) -> str:
    """Bytes as viser's base-88 text (the inverse of :func:`_unpack`)."""
    out = []
    whole = len(data) // 4 * 4
    for i in range(0, len(data), 4):
        chunk = data[i:i + 4]
        v = int.from_bytes(chunk, "big")
        n = 5 if i < whole else len(chunk) + 1
        out.append("".join(_BASE88[v // 88**k % 88] for k in reversed(range(n))))
    return "".join(out)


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

