"""The 3D scene of one tab: the table and cubes, the three wrist paths with their markers, the arm (and its ghost).

Colours follow the paper's figure: human red, reference green, altered blue. Everything is drawn into the
``scene`` of a target (a viser ``ClientHandle`` for a tab, or the server for benchmarks) under one name prefix.
"""

from __future__ import annotations

import functools
import io
import threading
from typing import Any, Literal

import coal
import numpy as np
import pinocchio as pin
import trimesh
from pinocchio.visualize import ViserVisualizer

from kinencode import lab
from kinencode.robots.registry import Robot, load_robot
from kinencode_app.session import View

__all__ = ["COLOURS", "LIGHT_MAX_FACES", "Scene", "light_lighting", "preload"]

COLOURS = {"human": (220, 40, 40), "reference": (30, 160, 60), "altered": (30, 90, 230)}
"""RGB of the three signals (the paper's Fig. 6)."""

_GHOST_RGBA = (0.55, 0.55, 0.6, 0.35)
_FLOOR_Z = -0.72
"""The floor [m, lab frame]: a table top 72 cm high."""
LIGHT_MAX_FACES = 2000
"""Faces per mesh part in the light scene (as in a published demo)."""
CAMERA_POSITION = (0.8, 0.75, 0.55)
CAMERA_LOOK_AT = (-0.05, 0.08, 0.08)
"""An observer's three-quarter view from across the table, to the right: the arm reaches toward it [m, lab frame]."""


Follow = Literal["altered", "human"]
"""Which movement a scene's arm follows: the altered one (the app), or the person's own (the original, alone)."""


_MESH_LOCK = threading.Lock()
"""Held while a mesh file loads: tabs that connect together load each file once, not once each (20 tabs opened at
once used to load the Panda's meshes 20 times over, a minute before the first readout)."""


def _mesh(path: str, scale: tuple[float, float, float], single: bool, max_faces: int | None = None) -> Any:
    """A mesh file loaded once per process (loading COLLADA is the slow part of drawing an arm), under a lock."""
    with _MESH_LOCK:
        return _load_mesh(path, scale, single, max_faces)


def _glb(path: str, scale: tuple[float, float, float], max_faces: int | None) -> bytes:
    """A mesh file with its own materials as GLB bytes, exported once per process (what ``add_mesh_trimesh`` would
    export again for every tab)."""
    with _MESH_LOCK:
        return _export_glb(path, scale, max_faces)


@functools.lru_cache(maxsize=256)
def _export_glb(path: str, scale: tuple[float, float, float], max_faces: int | None) -> bytes:
    with io.BytesIO() as buffer:
        _load_mesh(path, scale, False, max_faces).export(buffer, file_type="glb")
        return buffer.getvalue()


def preload(robot: str, max_faces: int | None = None) -> None:
    """Load a robot's meshes into the process's cache (a server does it before its first tab connects)."""
    for g in load_robot(robot).visual_model.geometryObjects:
        if g.meshPath and isinstance(g.geometry, (coal.BVHModelBase, coal.Convex)):
            _glb(g.meshPath, tuple(map(float, g.meshScale)), max_faces)


@functools.lru_cache(maxsize=256)
def _load_mesh(path: str, scale: tuple[float, float, float], single: bool, max_faces: int | None) -> Any:
    """A mesh file as trimesh loads it (see :func:`_mesh`).

    With ``max_faces``, every part with more faces is decimated to that many (quadric decimation), keeping its
    colour: a published demo embeds the meshes, and the Panda's full meshes are most of its size.
    """
    mesh = trimesh.load_mesh(path, force="mesh") if single else trimesh.load_scene(path)
    mesh.apply_scale(scale)
    if max_faces is None:
        return mesh
    if single:
        return _decimated(mesh, max_faces)
    for name, part in list(mesh.geometry.items()):
        mesh.geometry[name] = _decimated(part, max_faces)
    return mesh


def _decimated(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    if len(mesh.faces) <= max_faces:
        return mesh
    colour = mesh.visual.main_color if mesh.visual.kind != "texture" else mesh.visual.material.main_color
    # COLLADA parts come as triangle soups (vertices split at every face): welded first, or decimation tears them.
    welded = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    welded.merge_vertices(merge_tex=True, merge_norm=True)
    simple = welded.simplify_quadric_decimation(face_count=max_faces)
    trimesh.repair.fix_normals(simple)
    simple.visual = trimesh.visual.ColorVisuals(simple, face_colors=colour)
    return simple


class _RobotDrawing(ViserVisualizer):
    """Pinocchio's viser visualizer drawing into one target's scene under ``root``, meshes from a shared cache."""

    def __init__(self, target: Any, robot: Robot, root: str, rgba: tuple[float, float, float, float] | None,
                 max_faces: int | None = None) -> None:
        super().__init__(robot.model, None, robot.visual_model)
        self.viewer = target
        self.frames = {}
        self._rgba = rgba
        self._max_faces = max_faces
        base = robot.base_in_lab()
        target.scene.add_frame(root, position=base.translation,
                               wxyz=pin.Quaternion(base.rotation).coeffs()[[3, 0, 1, 2]], show_axes=False)
        self.loadViewerModel(rootNodeName=root, visual_color=list(rgba) if rgba else None)

    def loadViewerGeometryObject(self, geometry_object, prefix="", color=None):  # noqa: N802 (Pinocchio's name)
        """Pinocchio's own for every geometry but a mesh file, which comes from the shared cache (decimated to
        ``max_faces`` when given) in the URDF's materials, or in ``rgba`` (the ghost)."""
        path = getattr(geometry_object, "meshPath", "")
        if not path or not isinstance(geometry_object.geometry, (coal.BVHModelBase, coal.Convex)):
            return super().loadViewerGeometryObject(geometry_object, prefix, color)
        name = f"{prefix}/{geometry_object.name}" if prefix else geometry_object.name
        scale = tuple(map(float, geometry_object.meshScale))
        if self._rgba is None:
            # The URDF's own materials (COLLADA scenes keep their textures and colours).
            handle = self.viewer.scene.add_glb(name, _glb(path, scale, self._max_faces))
        else:
            mesh = _mesh(path, scale, True, self._max_faces)
            handle = self.viewer.scene.add_mesh_simple(name, mesh.vertices, mesh.faces, color=tuple(self._rgba[:3]),
                                                       opacity=float(self._rgba[3]))
        self.frames[name] = handle
        return None

    def displayCollisions(self, visibility):  # noqa: N802 (Pinocchio's name) — no collision model is drawn
        pass

    def displayFrames(self, visibility):  # noqa: N802
        pass

    def display(self, q=None):
        if q is not None:
            pin.forwardKinematics(self.model, self.data, q)
        self.updatePlacements(pin.GeometryType.VISUAL)

    def loadViewerModel(self, rootNodeName="pinocchio", collision_color=None, visual_color=None, **_):  # noqa: N802,N803
        self.viewerRootNodeName = rootNodeName
        self.visualRootNodeName = rootNodeName + "/visual"
        self.visualRootFrame = self.viewer.scene.add_frame(self.visualRootNodeName, show_axes=False)
        for visual in self.visual_model.geometryObjects:
            self.loadViewerGeometryObject(visual, self.visualRootNodeName, visual_color)

    def remove(self) -> None:
        """Take the drawing out of the scene."""
        for handle in self.frames.values():
            handle.remove()
        self.visualRootFrame.remove()


def light_lighting(scene: Any) -> None:
    """The light scene's lighting on a viser scene (a server's, for all clients, or one client's): the default
    lights without shadows, and no environment map."""
    scene.configure_default_lights(enabled=True, cast_shadow=False)
    scene.configure_environment_map(hdri=None)


def _segments(path: np.ndarray) -> np.ndarray:
    return np.stack([path[:-1], path[1:]], axis=1).astype(np.float32)


class Scene:
    """One tab's scene; :meth:`show` draws a view, :meth:`pose` moves everything to a frame of it.

    ``max_faces`` decimates the arm's meshes (see :func:`_mesh`); the app draws them whole.
    """

    def __init__(self, target: Any, *, prefix: str = "/kinencode", max_faces: int | None = None) -> None:
        self.target = target
        self.prefix = prefix
        self.max_faces = max_faces
        self._follow: Follow = "altered"
        self.robot_name: str | None = None
        self._robot: _RobotDrawing | None = None
        self._ghost: _RobotDrawing | None = None
        self._paths: dict[str, Any] = {}
        self._markers: dict[str, Any] = {}
        self._view: View | None = None
        self._draw_static()

    def _draw_static(self) -> None:
        scene, p = self.target.scene, self.prefix
        scene.set_up_direction("+z")
        centre = lab.TABLE_CENTRE
        scene.add_box(f"{p}/table", dimensions=(*lab.TABLE_SIZE, 0.03), color=(205, 185, 160),
                      position=(centre[0], centre[1], -0.015))
        for colour, pos in lab.CUBE_POSITIONS.items():
            scene.add_box(f"{p}/cube_{colour}", dimensions=(lab.CUBE_SIZE,) * 3, color=lab.CUBE_COLOURS[colour],
                          position=tuple(pos))
        scene.add_grid(f"{p}/floor", width=3.0, height=3.0, position=(0.0, 0.0, _FLOOR_Z), cell_size=0.25)
        for name, rgb in COLOURS.items():
            self._markers[name] = scene.add_icosphere(f"{p}/marker_{name}", radius=0.012, color=rgb,
                                                      position=tuple(lab.START_POSITION))

    def set_robot(self, name: str, ghost: bool) -> None:
        """Draw ``name`` (replacing the previous arm) and its ghost when asked."""
        if name != self.robot_name:
            self._remove_robot()
            robot = load_robot(name)
            self._robot = _RobotDrawing(self.target, robot, f"{self.prefix}/robot", None, self.max_faces)
            self.robot_name = name
            self._draw_pedestal(robot)
        if ghost and self._ghost is None:
            self._ghost = _RobotDrawing(self.target, load_robot(name), f"{self.prefix}/ghost", _GHOST_RGBA,
                                        self.max_faces)
        elif not ghost and self._ghost is not None:
            self._ghost.remove()
            self._ghost = None

    def _remove_robot(self) -> None:
        for drawing in (self._robot, self._ghost):
            if drawing is not None:
                drawing.remove()
        self._robot = self._ghost = None
        self.robot_name = None

    def lighten(self) -> None:
        """Switch to the light scene: decimated meshes for the arm (redrawn by the next :meth:`show`) and
        :func:`light_lighting` in this target's scene."""
        with self.target.atomic():
            self.max_faces = LIGHT_MAX_FACES
            self._remove_robot()
            light_lighting(self.target.scene)

    def _draw_pedestal(self, robot) -> None:
        # The arms stand behind the table's near edge: a column from the floor carries the base (the avatar sits).
        name = f"{self.prefix}/pedestal"
        if robot.name == "avatar":
            self.target.scene.remove_by_name(name)
            return
        x, y, z = robot.base_in_lab().translation
        height = z - _FLOOR_Z
        self.target.scene.add_box(name, dimensions=(0.16, 0.16, height), color=(120, 120, 130),
                                  position=(x, y, _FLOOR_Z + height / 2))

    def show(self, view: View, frame: int, *, follow: Follow = "altered") -> None:
        """Draw a whole view (paths, arm, ghost) at ``frame``, in one batch.

        ``follow="human"`` draws the original movement alone: the human path, the arm on it (``view.ghost``, which
        must be solved), no reference, no altered path and no ghost.
        """
        s, a = view.settings, view.alteration
        original = follow == "human"
        if original and view.ghost is None:
            raise ValueError("following the human path needs the view's ghost (the IK of the human path)")
        with self.target.atomic():
            self.set_robot(s.robot, s.ghost and not original)
            paths = {"human": a.human_position}
            if not original:
                paths |= {"reference": a.reference_position, "altered": a.position}
            for name in set(self._paths) - set(paths):
                self._paths.pop(name).remove()
            for name, path in paths.items():
                self._paths[name] = self.target.scene.add_line_segments(
                    f"{self.prefix}/path_{name}", _segments(path), COLOURS[name],
                    thickness=4.0 if name == "altered" else 3.0, thickness_units="screen")
            self._view = view
            self._follow = follow
            self._markers["reference"].visible = self._markers["altered"].visible = not original
            self._pose(frame)

    def show_live(self, robot: str, human: np.ndarray, altered: np.ndarray, q: np.ndarray | None) -> None:
        """Draw a live reach (human red, altered blue; no reference) with the arm at ``q``, in one batch."""
        with self.target.atomic():
            self.set_robot(robot, False)
            self._view = None
            for name, path in (("human", human), ("altered", altered)):
                if len(path) == 0:
                    path = np.repeat(np.asarray(lab.START_POSITION, np.float64)[None], 2, axis=0)
                elif len(path) == 1:
                    path = np.repeat(path, 2, axis=0)
                self._paths[name] = self.target.scene.add_line_segments(
                    f"{self.prefix}/path_{name}", _segments(path), COLOURS[name],
                    thickness=4.0 if name == "altered" else 3.0, thickness_units="screen")
                self._markers[name].position = tuple(path[-1])
            if "reference" in self._paths:
                self._paths["reference"].remove()
                del self._paths["reference"]
            self._markers["reference"].visible = False
            self._markers["altered"].visible = True
            self._follow = "altered"
            if self._robot is not None and q is not None:
                self._robot.display(q)

    def pose(self, frame: int) -> None:
        """Move the arm, ghost and markers to ``frame`` of the shown view, in one batch."""
        with self.target.atomic():
            self._pose(frame)

    def _pose(self, frame: int) -> None:
        view = self._view
        if view is None:
            return
        a = view.alteration
        k = int(np.clip(frame, 0, view.n_frames - 1))
        self._markers["altered"].position = tuple(a.position[k])
        self._markers["human"].position = tuple(a.human_position[min(k, len(a.human_position) - 1)])
        self._markers["reference"].position = tuple(a.reference_position[min(k, len(a.reference_position) - 1)])
        if self._robot is not None and self._follow == "human":
            self._robot.display(view.ghost.q[min(k, len(view.ghost.q) - 1)])
        elif self._robot is not None:
            self._robot.display(view.ik.q[k])
        if self._ghost is not None and view.ghost is not None:
            self._ghost.display(view.ghost.q[min(k, len(view.ghost.q) - 1)])
