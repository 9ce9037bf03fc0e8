"""Off-screen video of a stimulus: a point-light wrist, a point-light arm or a stick-figure arm, rasterised with NumPy,
encoded to MP4.

No GPU and no display: lab-frame points [m] go through a pinhole camera (:class:`Camera`, a perspective
projection looking from ``eye`` at ``target``) and are drawn as soft discs and lines into RGB frames. The point-light
display is a white dot on black, optionally with the table and the cubes drawn faintly; the point-light arm is four
dots, the avatar's shoulder, elbow, wrist and hand (:mod:`kinencode.stimuli.arm`); the stick figure joins the
frames of the robot's or avatar's kinematic tree, posed by forward kinematics of the IK joint trajectory.

Timing: the movement sampled every ``dt`` is shown at ``fps``; frame k shows time ``k / fps`` (positions or joint
angles interpolated linearly between samples), and a movement of T samples gives ``round(T · dt · fps)`` frames
(at least one). Encoding is H.264 (libx264), yuv420p, constant frame rate, no audio stream, ``+faststart``,
even dimensions: the form experiment software (PsychoPy, jsPsych in a browser) plays reliably. x264 runs on one
thread: the file then does not depend on the machine's number of cores (x264's threads change its bitstream), and a
stimulus of a few dozen frames costs a sixth less CPU so (here; the export still uses two cores, the encoder beside
the frames' rasteriser).
"""

from __future__ import annotations

import dataclasses
import functools
import subprocess
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinencode import lab
from kinencode.errors import InputError
from kinencode.io.atomic import atomic_path

if TYPE_CHECKING:
    from kinencode.robots.registry import Robot

__all__ = ["VIEWS", "Camera", "VideoInfo", "arm_frames", "camera_for", "ffmpeg_exe", "frame_count",
           "point_light_frames", "render_video", "stick_frames", "write_mp4"]


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera in the lab frame: eye and target [m], vertical field of view [deg], image size [px]."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 45.0
    width: int = 640
    height: int = 480

    def __post_init__(self) -> None:
        if self.width % 2 or self.height % 2 or self.width < 2 or self.height < 2:
            raise InputError(f"video size must be even and positive (yuv420p), got {self.width}x{self.height}")
        if not 1.0 < self.fov_deg < 170.0:
            raise InputError(f"field of view must be in (1, 170) degrees, got {self.fov_deg}")

    def sized(self, width: int, height: int) -> Camera:
        """The same view at another image size."""
        return dataclasses.replace(self, width=width, height=height)

    def basis(self) -> np.ndarray:
        """Rows: the camera's right, up and forward axes in the lab frame."""
        f = np.subtract(self.target, self.eye).astype(np.float64)
        f /= np.linalg.norm(f)
        r = np.cross(f, self.up)
        if np.linalg.norm(r) < 1e-9:
            raise InputError("the camera's up vector is parallel to its viewing direction")
        r /= np.linalg.norm(r)
        return np.stack([r, np.cross(r, f), f])

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (..., 2) (x right, y down) and depth (..., ) [m] of lab-frame points (..., 3)."""
        cam = (np.asarray(points, np.float64) - np.asarray(self.eye)) @ self.basis().T
        depth = cam[..., 2]
        focal = 0.5 * self.height / np.tan(np.radians(self.fov_deg) / 2)
        z = np.where(depth > 1e-6, depth, np.nan)
        px = np.stack([0.5 * self.width + focal * cam[..., 0] / z, 0.5 * self.height - focal * cam[..., 1] / z], -1)
        return px, depth


VIEWS: dict[str, Camera] = {
    # Across the table, facing the person, eyes 45 cm above the table: where an observer of the study sits.
    "observer": Camera(eye=(-0.05, 1.30, 0.45), target=(-0.05, 0.15, 0.12)),
    "front": Camera(eye=(-0.05, 1.30, 0.15), target=(-0.05, 0.15, 0.12)),
    # From the person's right, level with the reach: the speed profile and the lift read best here.
    "side": Camera(eye=(1.15, 0.15, 0.25), target=(-0.05, 0.15, 0.12)),
    "top": Camera(eye=(-0.05, 0.15, 1.40), target=(-0.05, 0.15, 0.0), up=(0.0, 1.0, 0.0)),
}
"""The named viewpoints (lab frame: z up, y forward, x to the person's right)."""


def camera_for(view: str, kind: str = "point-light", size: tuple[int, int] = (640, 480)) -> Camera:
    """The named view at an image size; for a stick figure widened and raised to hold a whole arm or seated body."""
    if view not in VIEWS:
        raise InputError(f"unknown view {view!r}; choose one of {', '.join(VIEWS)}")
    camera = VIEWS[view].sized(*size)
    if kind in ("robot", "point-light-arm"):
        tx, ty, tz = camera.target
        target = (tx, ty - 0.1, tz) if view == "top" else (tx, ty - 0.1, 0.35)
        camera = dataclasses.replace(camera, fov_deg=65.0, target=target)
    return camera


def frame_count(n_samples: int, dt: float, fps: float) -> int:
    """Frames of a movement of ``n_samples`` samples every ``dt`` [s] shown at ``fps``: round(T · dt · fps), ≥ 1."""
    return max(1, int(round(n_samples * dt * fps)))


def _resample(x: np.ndarray, dt: float, fps: float) -> np.ndarray:
    """Rows of x (T, D) sampled every dt, linearly interpolated at the frame times k / fps."""
    t_src = np.arange(len(x)) * dt
    t = np.arange(frame_count(len(x), dt, fps)) / fps
    return np.stack([np.interp(t, t_src, x[:, j]) for j in range(x.shape[1])], axis=1)


class _Canvas:
    """An RGB uint8 image with soft-disc stamping (maximum compositing, so overlaps never darken)."""

    def __init__(self, camera: Camera, background: np.ndarray | None = None) -> None:
        self.camera = camera
        self.img = np.zeros((camera.height, camera.width, 3), np.uint8) if background is None else background.copy()

    def discs(self, px: np.ndarray, radius: float, colour: tuple[float, float, float]) -> None:
        """Soft discs of ``radius`` [px] at pixel centres (K, 2), colour in [0, 1]; NaN centres (behind the camera)
        skipped."""
        px = px[np.isfinite(px).all(axis=1)]
        if not len(px):
            return
        h, w = self.img.shape[:2]
        r = int(np.ceil(radius + 1))
        off = np.stack(np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1)), -1).reshape(-1, 2)
        pix = np.floor(px).astype(np.int64)[:, None, :] + off[None]
        alpha = np.clip(radius + 0.5 - np.linalg.norm(pix + 0.5 - px[:, None, :], axis=-1), 0.0, 1.0)
        ok = (pix[..., 0] >= 0) & (pix[..., 0] < w) & (pix[..., 1] >= 0) & (pix[..., 1] < h) & (alpha > 0)
        flat = pix[ok][:, 1] * w + pix[ok][:, 0]
        value = np.rint(alpha[ok][:, None] * (255.0 * np.asarray(colour))[None]).astype(np.uint8)
        out = self.img.reshape(-1, 3)
        for ch in range(3):
            np.maximum.at(out[:, ch], flat, value[:, ch])

    def lines(self, a: np.ndarray, b: np.ndarray, width: float, colour: tuple[float, float, float]) -> None:
        """Segments from pixel points a (K, 2) to b (K, 2), drawn as discs every half pixel."""
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        a, b = a[ok], b[ok]
        if not len(a):
            return
        n = np.minimum(np.ceil(2 * np.linalg.norm(b - a, axis=1)).astype(np.int64) + 2, 4000)
        s = np.concatenate([np.linspace(0.0, 1.0, k) for k in n])
        seg = np.repeat(np.arange(len(a)), n)
        self.discs(a[seg] + s[:, None] * (b[seg] - a[seg]), width / 2, colour)

    def polygon(self, px: np.ndarray, colour: tuple[float, float, float]) -> None:
        """Fill the convex hull of pixel points (K, 2) with a flat colour in [0, 1]."""
        from scipy.spatial import ConvexHull, QhullError

        px = px[np.isfinite(px).all(axis=1)]
        if len(px) < 3:
            return
        try:
            hull = px[ConvexHull(px).vertices]
        except QhullError:
            return
        h, w = self.img.shape[:2]
        ys, xs = np.mgrid[0:h, 0:w] + 0.5
        inside = np.ones((h, w), bool)
        for p, q in zip(hull, np.roll(hull, -1, axis=0)):  # Qhull lists 2-D hulls counter-clockwise
            inside &= (q[0] - p[0]) * (ys - p[1]) - (q[1] - p[1]) * (xs - p[0]) >= 0
        self.img[inside] = np.maximum(self.img[inside], np.rint(255.0 * np.asarray(colour)).astype(np.uint8))


SCENE_TABLE = 0.16
"""Grey level of the table top in [0, 1] (its edge is drawn at twice this): clearly visible, well below the dot."""

SCENE_CUBES = 0.5
"""Fraction of each cube's own colour it is drawn at (its visible faces' edges at 1.4 times this, capped at 1)."""


@functools.lru_cache(maxsize=16)
def _scene(camera: Camera, table: float = SCENE_TABLE, cubes: float = SCENE_CUBES) -> np.ndarray:
    """The static background: the table top (with its edge) and both cubes (with their edges), faint on black;
    drawn once per camera and kept (read-only: every frame copies it), as every stimulus of a set shares it.

    Faint but clearly visible: the table's fill is 16 % grey and its outline 32 %, a cube is drawn at half of its
    colour and its edges at 70 %, while the wrist dot stays pure white, so it is by far the brightest thing in view.
    """
    canvas = _Canvas(camera)
    cx, cy = lab.TABLE_CENTRE[:2]
    sx, sy = lab.TABLE_SIZE / 2
    corners_t = np.array([[cx - sx, cy - sy, 0], [cx + sx, cy - sy, 0], [cx + sx, cy + sy, 0], [cx - sx, cy + sy, 0]])
    px = camera.project(corners_t)[0]
    canvas.polygon(px, (table,) * 3)
    canvas.lines(px, np.roll(px, -1, axis=0), 2.0, (min(2 * table, 1.0),) * 3)
    unit = np.array([[i, j, k] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (-0.5, 0.5)])
    edges = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if np.abs(unit[a] - unit[b]).sum() == 1])
    for name, centre in lab.CUBE_POSITIONS.items():
        rgb = np.asarray(lab.CUBE_COLOURS[name]) / 255.0
        cpx = camera.project(centre + unit * lab.CUBE_SIZE)[0]
        canvas.polygon(cpx, tuple(cubes * rgb))
        canvas.lines(cpx[edges[:, 0]], cpx[edges[:, 1]], 1.5, tuple(np.minimum(1.4 * cubes * rgb, 1.0)))
    canvas.img.setflags(write=False)
    return canvas.img


def point_light_frames(positions: np.ndarray, dt: float, *, fps: float, camera: Camera, scene: bool = False,
                       radius_px: float = 6.0) -> Iterator[np.ndarray]:
    """Frames (H, W, 3) uint8 of a white dot following lab-frame wrist positions (T, 3) [m] sampled every dt [s]."""
    background = _scene(camera) if scene else None
    for px in camera.project(_resample(np.asarray(positions, np.float64), dt, fps))[0]:
        canvas = _Canvas(camera, background)
        canvas.discs(px[None], radius_px, (1.0, 1.0, 1.0))
        yield canvas.img


def arm_frames(robot: Robot, q: np.ndarray, dt: float, *, fps: float, camera: Camera, scene: bool = True,
               radius_px: float = 6.0, scramble: int | None = None) -> Iterator[np.ndarray]:
    """Frames of the avatar's arm as four white dots (shoulder, elbow, wrist, hand), posed by FK of the joint
    trajectory q (T, nq) [rad] interpolated at the frame times; ``scramble`` (a seed) moves each dot to a start drawn
    uniformly in the first frame's bounding box of the four, keeping its own trajectory."""
    from kinencode.stimuli.arm import arm_points

    background = _scene(camera) if scene else None
    pts = arm_points(robot, _resample(np.asarray(q, np.float64), dt, fps))
    if scramble is not None:
        lo, hi = pts[0].min(0), pts[0].max(0)
        pts = pts + (np.random.default_rng(scramble).uniform(lo, hi, pts[0].shape) - pts[0])
    for px in camera.project(pts)[0]:
        canvas = _Canvas(camera, background)
        canvas.discs(px, radius_px, (1.0, 1.0, 1.0))
        yield canvas.img


def _full_posture(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Indices into the complete model's configuration of the reduced model's joints, in the reduced order."""
    full, model = robot.full_model, robot.model
    src, dst = [], []
    for name in robot.joint_names:
        jr, jf = model.joints[model.getJointId(name)], full.joints[full.getJointId(name)]
        src.extend(range(jr.idx_q, jr.idx_q + jr.nq))
        dst.extend(range(jf.idx_q, jf.idx_q + jf.nq))
    return np.array(src, np.int64), np.array(dst, np.int64)


def stick_frames(robot: Robot, q: np.ndarray, dt: float, *, fps: float, camera: Camera, scene: bool = True,
                 width_px: float = 3.0, radius_px: float = 6.0, scramble: int | None = None) -> Iterator[np.ndarray]:
    """Frames of the robot or avatar as a stick figure, posed by FK of joint trajectory q (T, nq) [rad], with the
    end effector as a white dot.

    The bones join every joint of the complete URDF tree (locked ones included: the avatar's body and left arm)
    to its parent, and the end effector to its joint; bones wholly below the table top are not drawn. With
    ``scramble`` (a seed), the biological-motion control: no bones, one dot per joint seen in the first frame, each
    moved to a start drawn uniformly in the figure's first-frame bounding box and keeping its own trajectory.
    """
    import pinocchio as pin

    full = robot.full_model
    data = full.createData()
    src, dst = _full_posture(robot)
    ee = full.getFrameId(robot.spec.ee_frame)
    parents = np.array(full.parents[1:], np.int64)
    children = np.arange(1, full.njoints)
    background = _scene(camera) if scene else None
    q_full = robot.q_full.copy()
    offsets = seen = None
    for qk in _resample(np.asarray(q, np.float64), dt, fps):
        q_full[dst] = qk[src]
        pin.forwardKinematics(full, data, q_full)
        tip = pin.updateFramePlacement(full, data, ee).translation
        joints = np.array([m.translation for m in data.oMi])
        pts = robot.base_to_lab(np.vstack([joints, tip]))
        px = camera.project(pts)[0]
        a = np.append(parents, full.frames[ee].parentJoint)
        b = np.append(children, len(joints))
        # Bones under the table top (the avatar's legs) are out of the observer's sight.
        long = (np.linalg.norm(pts[a] - pts[b], axis=1) > 1e-4) & ((pts[a, 2] >= 0) | (pts[b, 2] >= 0))
        canvas = _Canvas(camera, background)
        if scramble is not None:
            if offsets is None:
                seen = np.unique(np.append(b[long], a[long]))
                lo, hi = pts[seen].min(0), pts[seen].max(0)
                offsets = np.random.default_rng(scramble).uniform(lo, hi, (len(seen), 3)) - pts[seen]
            canvas.discs(camera.project(pts[seen] + offsets)[0], radius_px, (1.0, 1.0, 1.0))
            yield canvas.img
            continue
        canvas.lines(px[a[long]], px[b[long]], width_px, (0.7, 0.7, 0.7))
        canvas.discs(px[-1][None], radius_px, (1.0, 1.0, 1.0))
        yield canvas.img


def ffmpeg_exe() -> str:
    """The ffmpeg used to encode: imageio-ffmpeg's (``$IMAGEIO_FFMPEG_EXE`` when set, else the static build it
    bundles, else the system's).

    The bundled build first: its version is pinned with kinencode's dependencies, so a set's videos do not change
    with the distribution's ffmpeg, and it is cheaper here: a static binary starts in 16 ms of CPU against 97 ms for
    Debian's dynamically linked ffmpeg 5.1, and its x264 encoded the same stimuli in about 2/3 of the CPU time (one
    video: 198 against 294 ms, interleaved runs on this machine).
    """
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


@dataclasses.dataclass(frozen=True)
class VideoInfo:
    """What was written: frames, rate [frames/s], size [px] and the encoder's settings."""

    n_frames: int
    fps: float
    width: int
    height: int
    codec: str = "h264"
    pix_fmt: str = "yuv420p"
    crf: int = 18
    ffmpeg: str = ""


def write_mp4(frames: Iterable[np.ndarray], path: str | Path, *, fps: float, crf: int = 18) -> VideoInfo:
    """Encode RGB frames (H, W, 3) uint8 as H.264 / yuv420p MP4 at a constant ``fps``, no audio; atomically."""
    if not fps > 0:
        raise InputError(f"frame rate must be positive, got {fps}")
    path = Path(path)
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise InputError(f"{path}: no frames to encode")
    h, w = first.shape[:2]
    if first.shape != (h, w, 3) or first.dtype != np.uint8 or h % 2 or w % 2:
        raise InputError(f"{path}: frames must be (H, W, 3) uint8 with even H and W, got {first.shape} {first.dtype}")
    exe = ffmpeg_exe()
    rate = f"{fps:g}"
    with atomic_path(path) as tmp:
        cmd = [exe, "-hide_banner", "-loglevel", "error", "-nostdin", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-framerate", rate, "-i", "pipe:0",
               "-an", "-c:v", "libx264", "-preset", "veryfast", "-crf", str(crf), "-threads", "1",
               "-pix_fmt", "yuv420p", "-r", rate, "-fps_mode", "cfr", "-movflags", "+faststart", "-f", "mp4", str(tmp)]
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        n = 0
        try:
            for frame in _chain(first, it):
                if frame.shape != first.shape:
                    raise InputError(f"{path}: frame {n} has shape {frame.shape}, the first {first.shape}")
                proc.stdin.write(np.ascontiguousarray(frame, np.uint8).data)  # the frame's buffer, not a copy
                n += 1
            proc.stdin.close()
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        err = proc.stderr.read().decode(errors="replace")
        if proc.wait() != 0:
            raise RuntimeError(f"{path}: ffmpeg failed ({exe}): {err.strip() or 'no message'}")
    return VideoInfo(n, float(fps), w, h, crf=crf, ffmpeg=exe)


def _chain(first: np.ndarray, rest: Iterator[np.ndarray]) -> Iterator[np.ndarray]:
    yield first
    yield from rest


def render_video(path: str | Path, *, positions: np.ndarray, dt: float, fps: float = 50.0,
                 view: str | Camera = "observer",
                 kind: str = "point-light", robot: Robot | None = None, q: np.ndarray | None = None,
                 scene: bool = True, size: tuple[int, int] = (640, 480), inverted: bool = False,
                 scramble: int | None = None) -> VideoInfo:
    """Render one stimulus to MP4: ``kind`` "point-light" (wrist positions (T, 3) [m]), "point-light-arm" (the
    avatar's arm as four dots) or "robot" (stick figure of ``robot``), the last two posed by q (T, nq) [rad], seen
    from a named view (:func:`camera_for`) or a :class:`Camera`; ``inverted`` turns the picture upside down,
    ``scramble`` (a seed, not for the wrist alone) scrambles the dots."""
    camera = camera_for(view, kind, size) if isinstance(view, str) else view
    if kind == "point-light":
        frames = point_light_frames(positions, dt, fps=fps, camera=camera, scene=scene)
    elif kind in ("robot", "point-light-arm"):
        if robot is None or q is None:
            raise InputError(f"a {kind} video needs the robot and its joint trajectory q")
        draw = stick_frames if kind == "robot" else arm_frames
        frames = draw(robot, q, dt, fps=fps, camera=camera, scene=scene, scramble=scramble)
    else:
        raise InputError(f"unknown video kind {kind!r}; choose point-light, point-light-arm or robot")
    if scramble is not None and kind == "point-light":
        raise InputError("only the stick figure or the point-light arm can be scrambled, not the wrist alone")
    if inverted:
        frames = (np.ascontiguousarray(f[::-1]) for f in frames)
    return write_mp4(frames, path, fps=fps)
