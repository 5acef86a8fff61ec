"""Grayscale frames of FrankaKitchen states, rendered at the target size directly.

The one renderer for training frames and env frames: both go through
:meth:`KitchenRenderer.render_qpos_qvel`, so the diffusion model and the agent see the
same world. It owns a private copy of the kitchen model, so changing its visual quality
never touches a live env's own renderer.

The default preset, ``lite``, draws simplified geometry: every visual mesh over
:data:`DECIMATE_ABOVE_FACES` faces decimated (``fast-simplification``) and coarser
tessellation of MuJoCo's primitives, because a kitchen frame's cost is vertex work.
The simplified meshes are built once and cached in one ``.npz`` per (asset files,
ratio, fast-simplification version) under :func:`default_mesh_cache_dir`:
``$DREAMER_RENDER_MESH_CACHE`` when set, else ``$XDG_CACHE_HOME/dreamer-policy/
render_meshes``, else ``~/.cache/dreamer-policy/render_meshes``. The cache is per user,
not per working directory, so envs started from any directory (Ray Tune trials, vector
env workers) share it.
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import json
import os
import warnings
import weakref
import zipfile
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import cv2
import fast_simplification
import gymnasium_robotics
import mujoco
import numpy as np

from src.kitchen.gl import gl_error
from src.kitchen.state import NQ, NV, observation_to_qpos, observation_to_qvel
from src.utils.io import atomic_path

KITCHEN_XML = (
    Path(gymnasium_robotics.__file__).parent
    / "envs/assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml"
)

# FrankaKitchen-v1's default free camera (franka_env.DEFAULT_CAMERA_CONFIG).
CAMERA_DISTANCE = 2.2
CAMERA_AZIMUTH = 70.0
CAMERA_ELEVATION = -35.0
CAMERA_LOOKAT = (-0.2, 0.5, 2.0)


# Only the Franka's nine visual meshes (7k–22k faces each, ≈134k of the scene's 142k)
# are over this; the kitchen's own meshes (≤ 704 faces) are already cheap.
DECIMATE_ABOVE_FACES = 2000
MESH_CACHE_ENV = "DREAMER_RENDER_MESH_CACHE"
# Bump when the way simplified meshes are made or stored changes: old cache files then
# mismatch their key and are rebuilt.
MESH_CACHE_FORMAT_VERSION = 1


@dataclass(frozen=True)
class RenderPreset:
    """Visual quality. The cost of a kitchen frame is the shadow pass and multisampling
    over ≈142k mesh faces, not the pixel count, so ``fast`` drops those, and ``lite``
    also cuts the faces: meshes over :data:`DECIMATE_ABOVE_FACES` faces keep
    ``mesh_ratio`` of them, and MuJoCo tessellates its primitives (≈50 cylinders and
    capsules) with ``numslices``/``numstacks``/``numquads`` (None: the model's own)."""

    shadows: bool
    reflections: bool
    multisamples: int
    mesh_ratio: float | None = None
    numslices: int | None = None
    numstacks: int | None = None
    numquads: int | None = None

    def __post_init__(self) -> None:
        if self.mesh_ratio is not None and not 0.0 < self.mesh_ratio < 1.0:
            raise ValueError(
                f"mesh_ratio is the fraction of faces kept, in (0, 1), or None for the "
                f"original meshes; got {self.mesh_ratio!r}"
            )

    @property
    def full_geometry(self) -> bool:
        return self == self.with_full_geometry()

    def with_full_geometry(self) -> RenderPreset:
        """This preset's lighting with the original meshes and tessellation: the frames
        against which its geometry simplification is judged."""
        return dataclasses.replace(
            self, mesh_ratio=None, numslices=None, numstacks=None, numquads=None
        )


RENDER_PRESETS: dict[str, RenderPreset] = {
    # The default (DEFAULT_RENDER_PRESET): several times the frames/s of ``fast``, and
    # close to the same lighting drawn with the full geometry, as ``bench render``
    # measures them (docs/rendering.md, "Speed and fidelity", holds the numbers).
    "lite": RenderPreset(
        shadows=False,
        reflections=False,
        multisamples=0,
        mesh_ratio=0.05,
        numslices=8,
        numstacks=3,
        numquads=1,
    ),
    "fast": RenderPreset(shadows=False, reflections=False, multisamples=0),
    # What FrankaKitchen-v1's own rgb_array renderer shows (its XML: offsamples 8,
    # shadowsize 4096; MuJoCo's default scene flags: shadows and reflections on).
    "full": RenderPreset(shadows=True, reflections=True, multisamples=8),
}
# The preset of training frames and env frames unless a caller chooses another.
DEFAULT_RENDER_PRESET = "lite"


# GL contexts must be freed while EGL is still up. MuJoCo's EGL module terminates the
# display in an atexit hook that it registers when the first context is made; atexit
# runs hooks last-in first-out, so ours is registered after that, at the first render
# context, and closes the live renderers before EGL goes away.
_LIVE_RENDERERS: weakref.WeakSet[KitchenRenderer] = weakref.WeakSet()
_EXIT_HOOK_REGISTERED = False


def _close_live_renderers() -> None:
    for renderer in list(_LIVE_RENDERERS):
        renderer.close()


def _track(renderer: KitchenRenderer) -> None:
    global _EXIT_HOOK_REGISTERED
    if not _EXIT_HOOK_REGISTERED:
        atexit.register(_close_live_renderers)
        _EXIT_HOOK_REGISTERED = True
    _LIVE_RENDERERS.add(renderer)


def get_preset(name: str) -> RenderPreset:
    if name not in RENDER_PRESETS:
        raise ValueError(f"unknown render preset {name!r}; choose one of {list(RENDER_PRESETS)}")
    return RENDER_PRESETS[name]


class MeshCacheError(Exception):
    """A simplified-mesh cache file that cannot be used (corrupt, stale or foreign)."""


def default_mesh_cache_dir() -> Path:
    """Where simplified meshes are cached (see the module docstring for the order)."""
    if os.environ.get(MESH_CACHE_ENV):
        return Path(os.environ[MESH_CACHE_ENV])
    cache_home = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache_home) / "dreamer-policy" / "render_meshes"


def _mesh_path(spec: mujoco.MjSpec, mesh: mujoco.MjsMesh) -> Path:
    return Path(spec.modelfiledir) / spec.meshdir / mesh.file


def _stl_face_count(path: Path) -> int:
    with path.open("rb") as stl:
        header = stl.read(84)
    return int(np.frombuffer(header, np.uint32, count=1, offset=80)[0])


def read_binary_stl(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and faces (F, 3) int32 of a binary STL (the only STL
    MuJoCo reads), with the corners that STL repeats per triangle merged, in the file's
    own frame: not re-centred as a compiled model's ``mesh_vert`` is."""
    raw = Path(path).read_bytes()
    count = int(np.frombuffer(raw, np.uint32, count=1, offset=80)[0])
    triangle = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
    if len(raw) != 84 + count * triangle.itemsize:
        raise ValueError(
            f"{path} is not a binary STL of {count} triangles ({len(raw)} bytes); "
            "reinstall gymnasium-robotics if its kitchen assets are damaged"
        )
    corners = np.frombuffer(raw, triangle, count=count, offset=84)["corners"].reshape(-1, 3)
    vertices, corner_to_vertex = np.unique(corners, axis=0, return_inverse=True)
    return vertices.astype(np.float64), corner_to_vertex.reshape(-1, 3).astype(np.int32)


def _meshes_to_decimate(spec: mujoco.MjSpec) -> dict[str, Path]:
    return {
        mesh.name: _mesh_path(spec, mesh)
        for mesh in spec.meshes
        if mesh.file and _stl_face_count(_mesh_path(spec, mesh)) > DECIMATE_ABOVE_FACES
    }


def mesh_cache_key(sources: dict[str, Path], ratio: float) -> str:
    """Hash of everything that changes the simplified meshes: the source files' bytes,
    the ratio, the face threshold, the simplifier's version and the cache format."""
    digest = hashlib.sha256()
    settings = {
        "format_version": MESH_CACHE_FORMAT_VERSION,
        "ratio": ratio,
        "decimate_above_faces": DECIMATE_ABOVE_FACES,
        "fast_simplification": version("fast-simplification"),
    }
    digest.update(json.dumps(settings, sort_keys=True).encode())
    for name, path in sorted(sources.items()):
        digest.update(name.encode())
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def _simplify_meshes(
    sources: dict[str, Path], ratio: float
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    simplified = {}
    for name, path in sources.items():
        vertices, faces = read_binary_stl(path)
        vertices, faces = fast_simplification.simplify(
            vertices, faces, target_reduction=1.0 - ratio
        )
        simplified[name] = (vertices.astype(np.float32), faces.astype(np.int32))
    return simplified


def _write_mesh_cache(
    path: Path, key: str, meshes: dict[str, tuple[np.ndarray, np.ndarray]]
) -> None:
    """Write atomically: a reader sees no file, the old one or the whole new one."""
    arrays = {"key": np.array(key)}
    for name, (vertices, faces) in meshes.items():
        arrays[f"vertices_{name}"] = vertices
        arrays[f"faces_{name}"] = faces
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)


def _read_mesh_cache(
    path: Path, key: str, names: list[str]
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    try:
        with np.load(path, allow_pickle=False) as archive:
            stored_key = str(archive["key"])
            meshes = {
                name: (archive[f"vertices_{name}"], archive[f"faces_{name}"]) for name in names
            }
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as error:
        raise MeshCacheError(f"cannot read it ({type(error).__name__}: {error})") from error
    if stored_key != key:
        raise MeshCacheError("its key does not match its assets and settings")
    for name, (vertices, faces) in meshes.items():
        well_formed = (
            vertices.ndim == 2
            and vertices.shape[1] == 3
            and vertices.dtype == np.float32
            and np.isfinite(vertices).all()
            and faces.ndim == 2
            and faces.shape[1] == 3
            and faces.dtype == np.int32
            and len(faces) > 0
            and faces.min() >= 0
            and faces.max() < len(vertices)
        )
        if not well_formed:
            raise MeshCacheError(f"mesh {name!r} is malformed")
    return meshes


def load_or_build_simplified_meshes(
    spec: mujoco.MjSpec, ratio: float, cache_dir: str | os.PathLike | None = None
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Simplified (vertices, faces) of ``spec``'s meshes over the face threshold, from
    the cache when it holds them, else built from the STL files and cached."""
    sources = _meshes_to_decimate(spec)
    key = mesh_cache_key(sources, ratio)
    cache_dir = Path(cache_dir) if cache_dir is not None else default_mesh_cache_dir()
    path = cache_dir / f"kitchen_meshes_{key[:16]}.npz"
    if path.exists():
        try:
            return _read_mesh_cache(path, key, sorted(sources))
        except MeshCacheError as error:
            warnings.warn(
                f"render mesh cache {path} is unusable: {error}; rebuilding it", stacklevel=2
            )
    meshes = _simplify_meshes(sources, ratio)
    try:
        _write_mesh_cache(path, key, meshes)
    except OSError as error:
        # The cache only saves the build time; a read-only or full disk must not stop
        # rendering.
        warnings.warn(
            f"could not write the render mesh cache {path} ({error}); using the meshes "
            f"built in memory. Set {MESH_CACHE_ENV} to a writable directory to cache them.",
            stacklevel=2,
        )
    return meshes


def render_fingerprint(preset: str | RenderPreset) -> dict:
    """Everything about a preset that changes its frames, as plain JSON values: its
    settings and, when it simplifies meshes, the key of those meshes (source files,
    ratio, simplifier version). Caches of rendered frames key on it, so frames made
    with other meshes are never reused."""
    preset = get_preset(preset) if isinstance(preset, str) else preset
    fingerprint = dataclasses.asdict(preset)
    if preset.mesh_ratio is not None:
        spec = mujoco.MjSpec.from_file(str(KITCHEN_XML))
        fingerprint["meshes"] = mesh_cache_key(_meshes_to_decimate(spec), preset.mesh_ratio)
    return fingerprint


def _check_same_kinematics(original: mujoco.MjModel, render_model: mujoco.MjModel) -> None:
    """The render model must place every body where the env's model does for a state."""
    for field in ("nq", "nv", "nbody", "njnt"):
        if getattr(original, field) != getattr(render_model, field):
            raise RuntimeError(
                f"the simplified render model changed {field} "
                f"({getattr(original, field)} → {getattr(render_model, field)}); "
                "only visual meshes may change: check the lite preset's mesh replacement"
            )
    for field in (
        "body_parentid",
        "body_pos",
        "body_quat",
        "jnt_type",
        "jnt_bodyid",
        "jnt_qposadr",
        "jnt_dofadr",
        "jnt_pos",
        "jnt_axis",
        "qpos0",
    ):
        if not np.array_equal(getattr(original, field), getattr(render_model, field)):
            raise RuntimeError(
                f"the simplified render model changed {field}; only visual meshes may "
                "change: check the lite preset's mesh replacement"
            )


def build_render_model(
    preset: RenderPreset, mesh_cache_dir: str | os.PathLike | None = None
) -> mujoco.MjModel:
    """A private kitchen model with ``preset``'s geometry; kinematics as the env's."""
    original = mujoco.MjModel.from_xml_path(str(KITCHEN_XML))
    model = original
    if preset.mesh_ratio is not None:
        spec = mujoco.MjSpec.from_file(str(KITCHEN_XML))
        simplified = load_or_build_simplified_meshes(spec, preset.mesh_ratio, mesh_cache_dir)
        for mesh in spec.meshes:
            if mesh.name in simplified:
                vertices, faces = simplified[mesh.name]
                mesh.file = ""
                mesh.uservert = vertices.ravel()
                mesh.userface = faces.ravel()
        model = spec.compile()
        _check_same_kinematics(original, model)
    quality = model.vis.quality
    # Primitive tessellation and multisampling are fixed when the GL context is made.
    quality.numslices = preset.numslices if preset.numslices is not None else quality.numslices
    quality.numstacks = preset.numstacks if preset.numstacks is not None else quality.numstacks
    quality.numquads = preset.numquads if preset.numquads is not None else quality.numquads
    quality.offsamples = preset.multisamples
    return model


def default_camera() -> mujoco.MjvCamera:
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance = CAMERA_DISTANCE
    camera.azimuth = CAMERA_AZIMUTH
    camera.elevation = CAMERA_ELEVATION
    camera.lookat[:] = CAMERA_LOOKAT
    return camera


class KitchenRenderer:
    """Render FrankaKitchen states as grayscale ``image_size × image_size`` uint8 frames.

    >>> renderer = KitchenRenderer(image_size=120)   # the default preset, lite
    >>> frame = renderer.render_observation(obs)   # (120, 120) uint8
    >>> frames = renderer.render_observations(episode_obs)   # (T, 120, 120) uint8

    ``preset`` is a name in :data:`RENDER_PRESETS` or a :class:`RenderPreset`;
    ``mesh_cache_dir`` overrides :func:`default_mesh_cache_dir` for simplified meshes.
    """

    def __init__(
        self,
        image_size: int = 120,
        preset: str | RenderPreset = DEFAULT_RENDER_PRESET,
        mesh_cache_dir: str | os.PathLike | None = None,
    ) -> None:
        if not isinstance(image_size, int) or image_size < 8:
            raise ValueError(f"image_size must be an int ≥ 8, got {image_size!r}")
        self.image_size = image_size
        if isinstance(preset, RenderPreset):
            self.preset = preset
            names = [name for name, known in RENDER_PRESETS.items() if known == preset]
            self.preset_name = names[0] if names else "custom"
        else:
            self.preset = get_preset(preset)
            self.preset_name = preset
        self.model = build_render_model(self.preset, mesh_cache_dir)
        if self.model.nq != NQ or self.model.nv != NV:
            raise RuntimeError(
                f"kitchen model has nq={self.model.nq}, nv={self.model.nv}; expected {NQ}, {NV}"
            )
        self.data = mujoco.MjData(self.model)
        try:
            self._renderer = mujoco.Renderer(self.model, height=image_size, width=image_size)
        except Exception as error:  # mujoco raises several types for missing GL
            raise gl_error(error) from error
        self._camera = default_camera()
        _track(self)

    def render_qpos_qvel(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Frame (H, W) uint8 of the sim state (qpos 30, qvel 29)."""
        if self._renderer is None:
            raise RuntimeError("this KitchenRenderer is closed")
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)
        self._renderer.update_scene(self.data, camera=self._camera)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.preset.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.preset.reflections
        rgb = self._renderer.render()
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)

    def render_observation(self, observation: np.ndarray) -> np.ndarray:
        """Frame (H, W) uint8 of one 59-dim kitchen observation (a dataset step)."""
        return self.render_qpos_qvel(
            observation_to_qpos(observation), observation_to_qvel(observation)
        )

    def render_observations(self, observations: np.ndarray) -> np.ndarray:
        """Frames (T, H, W) uint8 of observations (T, 59)."""
        observations = np.asarray(observations)
        qpos, qvel = observation_to_qpos(observations), observation_to_qvel(observations)
        frames = np.empty((len(observations), self.image_size, self.image_size), np.uint8)
        for i in range(len(observations)):
            frames[i] = self.render_qpos_qvel(qpos[i], qvel[i])
        return frames

    def render_env(self, env) -> np.ndarray:
        """Frame (H, W) uint8 of a live FrankaKitchen env's true (noise-free) sim state."""
        data = env.unwrapped.data
        return self.render_qpos_qvel(data.qpos, data.qvel)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        _LIVE_RENDERERS.discard(self)

    def __enter__(self) -> KitchenRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
