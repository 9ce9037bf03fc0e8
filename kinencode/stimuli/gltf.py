"""A stimulus as an animated binary glTF 2.0 (``.glb``): the robot's or avatar's meshes moving, and the wrist paths.

For engines (Unity, Unreal, three.js) and DCC tools (Blender). The scene (metres, glTF's y up) holds:

- ``lab``: the root node, turning the lab frame (z up, y forward, x to the person's right) into glTF's y up
  (−90° about x); every other node is its child, so each child's transform is in the lab frame.
- ``base``: the robot's base (URDF root) and every mesh that does not move (the avatar's body and left arm).
- one node per moving joint, named after it, carrying the meshes of the link that joint moves; its translation and
  rotation are animated with the link's lab-frame pose from Pinocchio's forward kinematics, one keyframe per sample
  of the movement (``LINEAR``: rotations slerped).
- ``wrist``: a 1 cm sphere whose translation follows the stimulus's wrist path.
- ``human_wrist_path`` (the person's recorded movement) and, for an altered stimulus, ``altered_wrist_path``: static
  line strips.

One animation, ``movement``: keyframe k at time k·dt [s], so it lasts (T − 1)·dt, from the first sample to the last.
The JSON and the GLB container (header, chunks, their padding) are pygltflib's; pygltflib takes the binary chunk as
bytes, so the arrays behind the accessors are laid end to end here, each on a 4-byte boundary.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import pygltflib as gl

import kinencode
from kinencode.io.atomic import atomic_write

if TYPE_CHECKING:
    from kinencode.robots.registry import Robot

__all__ = ["GLTF_FROM_LAB", "link_poses", "write_glb"]

GLTF_FROM_LAB = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""Rotation taking lab-frame vectors (z up) to glTF's frame (y up): the ``lab`` node's rotation."""

_LAB_ROTATION = [-np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]  # (x, y, z, w): −90° about x, GLTF_FROM_LAB
_PATH_COLOURS = {"human_wrist_path": (0.85, 0.85, 0.85, 1.0), "altered_wrist_path": (1.0, 0.55, 0.1, 1.0)}
_COMPONENT = {np.dtype(np.float32): gl.FLOAT, np.dtype(np.uint32): gl.UNSIGNED_INT}
_TYPE = {1: gl.SCALAR, 3: gl.VEC3, 4: gl.VEC4}


class _Binary:
    """The binary chunk being filled: each array appended gets a buffer view and an accessor of the glTF."""

    def __init__(self, gltf: gl.GLTF2) -> None:
        self.gltf, self.parts, self.size = gltf, [], 0

    def add(self, array: np.ndarray, *, target: int | None = None, bounds: bool = False) -> int:
        """Append an (N,) or (N, k) float32/uint32 array; returns its accessor's index (min/max when ``bounds``)."""
        a = np.ascontiguousarray(array)
        data = a.tobytes()
        self.gltf.bufferViews.append(gl.BufferView(buffer=0, byteOffset=self.size, byteLength=len(data),
                                                   target=target))
        self.parts += [data, bytes(-len(data) % 4)]
        self.size += len(data) + (-len(data) % 4)
        flat = a.reshape(len(a), -1)
        acc = gl.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=_COMPONENT[a.dtype],
                          count=len(a), type=_TYPE[flat.shape[1]])
        if bounds:
            acc.min, acc.max = flat.min(0).astype(float).tolist(), flat.max(0).astype(float).tolist()
        else:
            acc.min = acc.max = None
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def blob(self) -> bytes:
        """The chunk's bytes."""
        return b"".join(self.parts)


@functools.lru_cache(maxsize=64)
def _mesh_file(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a mesh file, its parts merged (trimesh)."""
    import trimesh

    mesh = trimesh.load(path, force="mesh")
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)


@functools.lru_cache(maxsize=256)
def _baked(robot: Robot, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (V, 3) [m] in the joint's frame, unit vertex normals (V, 3), float32, and triangles (F·3,) uint32 of
    the robot's visual ``index``, computed once per process."""
    import trimesh

    geom = robot.visual_model.geometryObjects[index]
    vertices, faces = _mesh_file(geom.meshPath)
    # Triangles repeating a vertex draw nothing (the validator counts them); the URDFs' meshes hold a few.
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    v = (vertices * np.asarray(geom.meshScale)) @ geom.placement.rotation.T + geom.placement.translation
    normals = np.asarray(trimesh.Trimesh(v, faces, process=False).vertex_normals, np.float64)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 1e-9, normals / np.where(length > 1e-9, length, 1.0), [0.0, 0.0, 1.0])
    return v.astype(np.float32), normals.astype(np.float32), faces.astype(np.uint32).ravel()


def _primitive(binary: _Binary, robot: Robot, index: int, material: int) -> gl.Primitive:
    """One triangle primitive of the robot's URDF visual ``index``, in its joint's frame [m], with vertex normals."""
    v, normals, faces = _baked(robot, index)
    attrs = gl.Attributes(POSITION=binary.add(v, target=gl.ARRAY_BUFFER, bounds=True),
                          NORMAL=binary.add(normals, target=gl.ARRAY_BUFFER))
    return gl.Primitive(attributes=attrs, indices=binary.add(faces, target=gl.ELEMENT_ARRAY_BUFFER),
                        material=material)


def _material(gltf: gl.GLTF2, rgba: tuple[float, ...], name: str) -> int:
    """A matte material of a base colour (RGBA in [0, 1]), shared by every primitive of that colour."""
    rgba = [float(np.clip(c, 0.0, 1.0)) for c in rgba]
    for i, m in enumerate(gltf.materials):
        if m.pbrMetallicRoughness.baseColorFactor == rgba:
            return i
    gltf.materials.append(gl.Material(name=name, pbrMetallicRoughness=gl.PbrMetallicRoughness(
        baseColorFactor=rgba, metallicFactor=0.0, roughnessFactor=0.8), doubleSided=True))
    return len(gltf.materials) - 1


def link_poses(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lab-frame poses of every moving joint's link over postures q (T, nq) [rad]: positions (T, J, 3) [m] and
    rotation matrices (T, J, 3, 3), joints in the model's order (Pinocchio's forward kinematics)."""
    model = robot.model
    data = model.createData()
    base = robot.base_in_lab()
    qs = np.atleast_2d(np.asarray(q, np.float64))
    pos = np.empty((len(qs), model.njoints - 1, 3))
    rot = np.empty((len(qs), model.njoints - 1, 3, 3))
    for t, qt in enumerate(qs):
        pin.forwardKinematics(model, data, qt)
        for j in range(1, model.njoints):
            m = base * data.oMi[j]
            pos[t, j - 1], rot[t, j - 1] = m.translation, m.rotation
    return pos, rot


def _quaternions(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions (T, 4) (x, y, z, w) of rotation matrices (T, 3, 3), each in the previous one's hemisphere."""
    quat = np.array([pin.Quaternion(r).normalized().coeffs() for r in rot])
    flip = np.sign(np.einsum("ij,ij->i", quat[1:], quat[:-1]))
    quat[1:] *= np.cumprod(np.where(flip == 0, 1.0, flip))[:, None]
    return quat


def _link_nodes(gltf: gl.GLTF2, binary: _Binary, robot: Robot) -> list[int]:
    """The ``base`` node and one node per moving joint, each with the meshes of its link; returns their indices."""
    model, visuals = robot.model, robot.visual_model.geometryObjects
    base = robot.base_in_lab()
    nodes = []
    for j in range(model.njoints):
        prims = [_primitive(binary, robot, i, _material(gltf, tuple(g.meshColor), g.name))
                 for i, g in enumerate(visuals) if g.parentJoint == j and g.meshPath and Path(g.meshPath).is_file()]
        node = gl.Node(name="base" if j == 0 else model.names[j])
        if j == 0:
            node.translation = base.translation.tolist()
            node.rotation = pin.Quaternion(base.rotation).normalized().coeffs().tolist()
        if prims:
            gltf.meshes.append(gl.Mesh(name=f"{node.name}_mesh", primitives=prims))
            node.mesh = len(gltf.meshes) - 1
        gltf.nodes.append(node)
        nodes.append(len(gltf.nodes) - 1)
    return nodes


def _path_node(gltf: gl.GLTF2, binary: _Binary, name: str, path: np.ndarray) -> int:
    """A static line strip through lab-frame points (T, 3) [m]."""
    attrs = gl.Attributes(POSITION=binary.add(np.asarray(path, np.float32), target=gl.ARRAY_BUFFER, bounds=True))
    prim = gl.Primitive(attributes=attrs, mode=gl.LINE_STRIP, material=_material(gltf, _PATH_COLOURS[name], name))
    gltf.meshes.append(gl.Mesh(name=name, primitives=[prim]))
    gltf.nodes.append(gl.Node(name=name, mesh=len(gltf.meshes) - 1))
    return len(gltf.nodes) - 1


def _wrist_node(gltf: gl.GLTF2, binary: _Binary) -> int:
    """A white sphere of 1 cm radius, to be moved along the wrist path."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
    normals = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    attrs = gl.Attributes(POSITION=binary.add(sphere.vertices.astype(np.float32), target=gl.ARRAY_BUFFER, bounds=True),
                          NORMAL=binary.add(normals.astype(np.float32), target=gl.ARRAY_BUFFER))
    prim = gl.Primitive(attributes=attrs, material=_material(gltf, (1.0, 1.0, 1.0, 1.0), "wrist"),
                        indices=binary.add(sphere.faces.astype(np.uint32).ravel(), target=gl.ELEMENT_ARRAY_BUFFER))
    gltf.meshes.append(gl.Mesh(name="wrist", primitives=[prim]))
    gltf.nodes.append(gl.Node(name="wrist", mesh=len(gltf.meshes) - 1))
    return len(gltf.nodes) - 1


def write_glb(path: str | Path, robot: Robot, q: np.ndarray, dt: float, *, wrist: np.ndarray, human: np.ndarray,
              altered: bool) -> Path:
    """Write one stimulus as an animated ``.glb`` (layout in the module docstring), atomically.

    Args:
        path: The file to write.
        robot: The robot or avatar whose meshes move.
        q: Its joint trajectory (T, nq) [rad], one posture per sample.
        dt: Sampling time [s].
        wrist: The stimulus's wrist path (T, 3) [m], lab frame (the IK's targets).
        human: The person's recorded wrist path (T_h, 3) [m].
        altered: Whether ``wrist`` is an alteration (then drawn as ``altered_wrist_path`` beside the human's).
    """
    path = Path(path)
    gltf = gl.GLTF2(asset=gl.Asset(generator=f"kinencode {kinencode.__version__} (pygltflib)", version="2.0"))
    binary = _Binary(gltf)
    links = _link_nodes(gltf, binary, robot)
    paths = [_path_node(gltf, binary, "human_wrist_path", human)]
    if altered:
        paths.append(_path_node(gltf, binary, "altered_wrist_path", wrist))
    marker = _wrist_node(gltf, binary)
    gltf.nodes.append(gl.Node(name="lab", rotation=list(_LAB_ROTATION), children=[*links, *paths, marker]))
    gltf.scenes = [gl.Scene(name=f"kinencode stimulus ({robot.name})", nodes=[len(gltf.nodes) - 1])]
    gltf.scene = 0

    times = binary.add((np.arange(len(q)) * dt).astype(np.float32), bounds=True)
    pos, rot = link_poses(robot, q)
    targets = [(links[j + 1], pos[:, j], _quaternions(rot[:, j])) for j in range(pos.shape[1])]
    targets.append((marker, np.asarray(wrist, np.float64), None))
    animation = gl.Animation(name="movement")
    for node, translation, rotation in targets:
        for kind, values in (("translation", translation), ("rotation", rotation)):
            if values is None:
                continue
            animation.samplers.append(gl.AnimationSampler(input=times, output=binary.add(values.astype(np.float32)),
                                                          interpolation=gl.ANIM_LINEAR))
            animation.channels.append(gl.AnimationChannel(sampler=len(animation.samplers) - 1,
                                                          target=gl.AnimationChannelTarget(node=node, path=kind)))
    gltf.animations = [animation]
    gltf.buffers = [gl.Buffer(byteLength=binary.size)]
    gltf.set_binary_blob(binary.blob())
    with atomic_write(path, "wb") as f:
        f.write(b"".join(gltf.save_to_bytes()))
    return path
