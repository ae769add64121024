"""Episode configuration, per-view records and results, and their JSON files (schema 1)."""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from ._errors import ConfigError, ViewgraspError
from ._validate import require
from .geometry import spawn_quat_wxyz
from .grasp.registry import DEFAULT_DETECTOR, check_detector_name
from .perception.fusion import FusedCloud
from .planners import PLANNERS
from .robot.registry import ROBOTS
from .sim.collision_shape import DEFAULT_SHAPE, check_shape

SCHEMA_VERSION: Final = 1
#: ``EpisodeConfig`` fields added after records were first written, and their defaults: left
#: out of an episode's record and of a benchmark's settings at the default
#: (``without_later_defaults``), so that earlier episodes read and earlier folders resume.
LATER_FIELD_DEFAULTS: Final[dict[str, Any]] = {"stable_views": 1, "physics_shape": DEFAULT_SHAPE}
StopReason = Literal[
    "grasp_found",
    "view_limit",
    "object_lost",
    "planner_gave_up",
    "unreachable",
    "settle_failed",
    "error",
]


@dataclass(frozen=True)
class EpisodeConfig:
    """Everything that decides an episode's outcome.

    Attributes:
        object: catalogue name, alias (``pitcher``) or mesh file path.
        pose: the seed's spawn pose index, 0-9.
        planner: planner name (``pca``, ``fixed``).
        max_views: depth images allowed before FAILED(view_limit) (seed: 10).
        seed: seeds the depth noise and RANSAC; seed 0 is a seed.
        noise: add the D400 depth noise.
        scale: mesh scale factor to metres (0.001 for a mesh in millimetres).
        detector: grasp detector name (default
            ``antipodal2-tips6-smooth10-flatlast8-edge20-thinlast-patches256``, the
            antipodal detector with the map, fingertip grasps, normals smoothed over 10 mm,
            thin walls pinched last, flat objects' footprint pairs as a last resort and the
            pads of 256 pairs measured, whose grasps hold;
            ``report`` for the report's rule).
        robot: camera motion: ``panda`` (the arm: IK, planning, self-occlusion) or ``free``
            (a free-flying camera that reaches every view).
        radius_m, step_deg: view sphere radius [m] and planner step [deg].
        settle: let the spawned object fall to rest in physics before the first view
            (False: the static placement, lowest point on the table).
        quantise: take the simulated quantities at the resolution the real ones have, so that
            an episode comes out the same on machines whose BLAS kernels, ``libm`` or SIMD paths
            differ in the last bits: depth in the D435's 1 mm units, the camera pose a move
            reports on a 0.1 mm / 0.1 mrad grid (the Panda's repeatability), the settled rest
            pose on the same grid (and the drop pose handed to Bullet on a 1 um / 1 urad one).
            False gives the float episode of before (#12), which differs between machines.
        stable_views: the stop rule (``Explorer``): 1, the report's, stops at the first grasp;
            N > 1 stops on a grasp accepted in each of the last N views (active_grasp's rule).
        physics_shape: the collision shape the settling and the lift simulate the object with
            (``sim.collision_shape.SHAPES``): ``vhacd``, V-HACD's defaults, or ``vhacd-fine``,
            hulls that lie closer to the mesh.
    """

    object: str
    pose: int
    planner: str = "pca"
    max_views: int = 10
    seed: int = 0
    noise: bool = True
    scale: float = 1.0
    detector: str = DEFAULT_DETECTOR
    robot: str = "panda"
    radius_m: float = 0.5
    step_deg: float = 10.0
    settle: bool = True
    quantise: bool = True
    stable_views: int = 1
    physics_shape: str = DEFAULT_SHAPE

    def __post_init__(self) -> None:
        require(self, positive=("scale", "radius_m", "step_deg"), integers=(("stable_views", 1),))
        check_shape(self.physics_shape)
        for name in ("noise", "settle", "quantise"):  # Python's: the record is JSON
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be True or False, got {getattr(self, name)!r}")
        for name in ("scale", "radius_m", "step_deg"):  # a numpy number too, as JSON's
            object.__setattr__(self, name, float(getattr(self, name)))
        if isinstance(self.max_views, bool) or not isinstance(self.max_views, int):
            raise ConfigError(f"max_views must be an integer >= 1, got {self.max_views!r}")
        if self.max_views < 1:
            raise ConfigError(f"max_views must be >= 1, got {self.max_views}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {self.seed!r}")
        spawn_quat_wxyz(self.pose)  # raises ConfigError naming the valid range
        object.__setattr__(self, "pose", int(self.pose))  # a numpy integer too, as JSON's
        object.__setattr__(self, "stable_views", int(self.stable_views))
        if self.planner not in PLANNERS:
            raise ConfigError(f"unknown planner '{self.planner}'; valid: {', '.join(PLANNERS)}")
        check_detector_name(self.detector)  # raises ConfigError naming what is valid
        if self.robot not in ROBOTS:
            raise ConfigError(f"unknown robot '{self.robot}'; valid: {', '.join(ROBOTS)}")


@dataclass(frozen=True)
class Transition:
    """One state of the state machine: its name, when it began and how long it took, [ms]."""

    state: str
    view: int
    start_ms: float
    duration_ms: float
    note: str = ""


@dataclass(frozen=True)
class ViewRecord:
    """One depth image and what came of it.

    Attributes:
        view: 1-based view number.
        T_world_cam: camera pose (4x4 as nested lists), optical frame.
        camera_position_world: (x, y, z) [m].
        points_seen: object points segmented in this view (after the voxel grid).
        fused_points: points in the fused cloud after this view.
        segmentation_status: ``ok`` or why nothing was segmented.
        pixels_nonfinite: NaN/inf pixels of the depth image.
        num_grasps: grasps that passed the detector and the collision check.
        best_quality_deg: quality of the best such grasp, or None.
        timings_ms: stage durations (render, segment, fuse, map, grasp, next_view, total = their
            sum) and, with a robot, ``self_filter``: the part of the render that is the robot's
            model depth and pixel mask (in ``render``, not added again to ``total``).
        planner: the planner's info for the move that followed this view.
        motion: the move that brought the camera here (GOHOME for view 1): ``fallback``,
            ``ik_ms``, ``planning_ms``, ``joint_path_rad``, ``camera_path_m``,
            ``camera_path_deg``, ``execution_s``, ... (see ``robot.panda``).
        occlusion: how much the robot hid the object in this image: ``robot_pixels``,
            ``object_pixels``, ``object_pixels_hidden``, ``hidden_fraction``,
            ``self_filtered_pixels`` (empty for a camera with no body).
        volume: the explorer's map after this view: voxels ``unknown`` / ``free`` /
            ``occupied``, ``frames``, ``points_outside`` (empty in records written before the
            map existed).
    """

    view: int
    T_world_cam: list[list[float]]
    camera_position_world: tuple[float, float, float]
    points_seen: int
    fused_points: int
    segmentation_status: str
    pixels_nonfinite: int
    num_grasps: int
    best_quality_deg: float | None
    timings_ms: dict[str, float]
    planner: dict[str, Any] = field(default_factory=dict)
    motion: dict[str, Any] = field(default_factory=dict)
    occlusion: dict[str, Any] = field(default_factory=dict)
    volume: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeResult:
    """The record of one episode, as written to JSON.

    ``views`` counts the depth images taken up to and including the one that gave the grasp.
    ``grasp_verified`` (geometric check on the true mesh) and ``grasp_lifted`` (physics lift
    test) are None until the grasp is checked after the episode (``truth.verify_episode``);
    the explorer never sees them. ``verification`` holds their reasons and numbers, ``settle``
    the physics settling of the spawned object (empty with ``settle=False``). ``motion`` holds
    the camera motion's totals (moves, unreachable targets, fallbacks, path lengths, planning
    and execution time), ``occlusion`` how often and how much the arm hid the object.
    """

    config: EpisodeConfig
    object_name: str
    object_source: str
    object_path: str
    object_extents_m: tuple[float, float, float]
    spawn_quat_wxyz: tuple[float, float, float, float]
    spawn_position_world: tuple[float, float, float]
    rest_quat_wxyz: tuple[float, float, float, float]
    rest_position_world: tuple[float, float, float]
    success: bool
    views: int
    stop_reason: StopReason
    stop_detail: str
    grasp: dict[str, Any] | None
    view_records: tuple[ViewRecord, ...]
    transitions: tuple[Transition, ...]
    wall_time_s: float
    versions: dict[str, str] = field(default_factory=dict)
    settle: dict[str, Any] = field(default_factory=dict)
    grasp_verified: bool | None = None
    grasp_lifted: bool | None = None
    verification: dict[str, Any] = field(default_factory=dict)
    motion: dict[str, Any] = field(default_factory=dict)
    occlusion: dict[str, Any] = field(default_factory=dict)
    #: SHA-256 of a mesh file's bytes when the episode ran (None for catalogue objects): the
    #: truth checks and the replay refuse a file that has changed since (``check_object_file``).
    object_sha256: str | None = None
    #: The fused cloud at the end (in memory; ``write_json`` puts it beside the JSON as
    #: ``<stem>.cloud.npz``: points_world (N, 3) float32, view_ids (N,) int16, normals_world).
    fused: FusedCloud | None = field(default=None, compare=False, repr=False)

    @property
    def outcome(self) -> str:
        """``DONE`` or ``FAILED(reason)``."""
        return "DONE" if self.success else f"FAILED({self.stop_reason})"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with the schema version and the field names of DESIGN.md."""
        cfg = without_later_defaults(asdict(self.config))
        return {
            "schema": SCHEMA_VERSION,
            "object": self.object_name,
            "object_source": self.object_source,
            "object_path": self.object_path,
            **({"object_sha256": self.object_sha256} if self.object_sha256 else {}),
            "object_extents_m": list(self.object_extents_m),
            "pose_index": self.config.pose,
            "spawn_pose": {
                "quat_wxyz": list(self.spawn_quat_wxyz),
                "position_world": list(self.spawn_position_world),
            },
            "rest_pose": {
                "quat_wxyz": list(self.rest_quat_wxyz),
                "position_world": list(self.rest_position_world),
            },
            "planner": self.config.planner,
            "robot": self.config.robot,
            "detector": self.config.detector,
            "seed": self.config.seed,
            "success": self.success,
            "views": self.views,
            "stop_reason": self.stop_reason,
            "stop_detail": self.stop_detail,
            "grasp": self.grasp,
            "view_records": [asdict(v) for v in self.view_records],
            "transitions": [asdict(t) for t in self.transitions],
            "wall_time_s": self.wall_time_s,
            "settle": self.settle,
            "grasp_verified": self.grasp_verified,
            "grasp_lifted": self.grasp_lifted,
            "verification": self.verification,
            "motion": self.motion,
            "occlusion": self.occlusion,
            "config": cfg,
            "versions": self.versions,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EpisodeResult:
        """Read back what ``to_dict`` wrote (schema 1)."""
        if "schema" not in data:
            raise ViewgraspError(
                "not an episode record: it has no 'schema' field (`viewgrasp run` and"
                " `viewgrasp benchmark` write episode records)"
            )
        if data.get("schema") != SCHEMA_VERSION:
            raise ViewgraspError(
                f"episode schema {data.get('schema')!r} is not supported; this version reads"
                f" schema {SCHEMA_VERSION}"
            )
        return cls(
            config=EpisodeConfig(**data["config"]),
            object_name=data["object"],
            object_source=data["object_source"],
            object_path=data["object_path"],
            object_extents_m=tuple(data["object_extents_m"]),
            spawn_quat_wxyz=tuple(data["spawn_pose"]["quat_wxyz"]),
            spawn_position_world=tuple(data["spawn_pose"]["position_world"]),
            rest_quat_wxyz=tuple(data["rest_pose"]["quat_wxyz"]),
            rest_position_world=tuple(data["rest_pose"]["position_world"]),
            success=data["success"],
            views=data["views"],
            stop_reason=data["stop_reason"],
            stop_detail=data["stop_detail"],
            grasp=data["grasp"],
            view_records=tuple(
                ViewRecord(**{**v, "camera_position_world": tuple(v["camera_position_world"])})
                for v in data["view_records"]
            ),
            transitions=tuple(Transition(**t) for t in data["transitions"]),
            wall_time_s=data["wall_time_s"],
            versions=data.get("versions", {}),
            settle=data.get("settle", {}),
            grasp_verified=data.get("grasp_verified"),
            grasp_lifted=data.get("grasp_lifted"),
            verification=data.get("verification", {}),
            motion=data.get("motion", {}),
            occlusion=data.get("occlusion", {}),
            object_sha256=data.get("object_sha256"),
        )

    def check_object_file(self) -> None:
        """Refuse (``ViewgraspError``) a mesh file that changed or went since the episode ran:
        the truth checks and the replay would judge another object."""
        if self.object_sha256 is None:
            return
        from .sim.objects import file_digest  # not at the top: records stay light to import

        path = Path(self.object_path)
        now = file_digest(path) if path.is_file() else None
        if now != self.object_sha256:
            what = "is gone" if now is None else "has changed (its SHA-256 differs)"
            raise ViewgraspError(
                f"the episode's mesh file '{path}' {what} since the episode ran: the checks would"
                " judge another object; run the episode again on the file as it is"
            )

    def file_name(self) -> str:
        """``<object>_pose<k>_<planner>_seed<s>.json`` (see ``episode_file_name``)."""
        return episode_file_name(self.object_name, self.config)

    def cloud_npz_bytes(self) -> bytes | None:
        """The fused cloud as the bytes of its ``.cloud.npz`` file (None without a cloud)."""
        if self.fused is None:
            return None
        buffer = io.BytesIO()
        np.savez_compressed(
            buffer,
            points_world=self.fused.points_world.astype(np.float32),
            view_ids=self.fused.view_ids.astype(np.int16),
            normals_world=self.fused.normals_world.astype(np.float32),
        )
        return buffer.getvalue()

    def _write_cloud(self, path: Path) -> None:
        data = self.cloud_npz_bytes()
        assert data is not None
        write_bytes_atomic(path, data)

    def write_json(self, out_dir: str | os.PathLike[str]) -> Path:
        """Write atomically (temporary file, then rename) into ``out_dir``; returns the path.

        The fused cloud, when held, goes beside it as ``<stem>.cloud.npz`` (see ``cloud_path``).
        """
        folder = Path(out_dir)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / self.file_name()
            text = json.dumps(self.to_dict(), indent=1)  # before any file: all or nothing
            if self.fused is not None:
                self._write_cloud(path.with_suffix(".cloud.npz"))
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".json")
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except OSError as exc:
            raise ViewgraspError(
                f"cannot write the episode to '{folder}': {exc.strerror}"
            ) from None
        return path


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (a temporary file beside it, then rename)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def cloud_path(episode_json: str | os.PathLike[str]) -> Path:
    """The fused-cloud file written beside an episode JSON (it may not exist)."""
    return Path(episode_json).with_suffix(".cloud.npz")


def without_later_defaults(fields: dict[str, Any]) -> dict[str, Any]:
    """``fields`` (a config's or settings' dict) without the ``LATER_FIELD_DEFAULTS`` at their
    default."""
    return {k: v for k, v in fields.items() if k not in LATER_FIELD_DEFAULTS
            or v != LATER_FIELD_DEFAULTS[k]}  # fmt: skip


def episode_file_name(object_name: str, config: EpisodeConfig) -> str:
    """``<object>_pose<k>_<planner>_seed<s>.json`` for a resolved object name (catalogue name or
    mesh path; made file-safe). A mesh file's name is its stem and 8 hex digits of its path's
    hash (``box-1a2b3c4d``): two files of one name in two folders (a dataset's ``model.obj``
    in every object's folder) do not write over each other's episodes."""
    stem = Path(object_name).stem
    if Path(object_name).suffix:  # a mesh path (catalogue names have no suffix)
        stem += "-" + hashlib.sha1(str(object_name).encode()).hexdigest()[:8]
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in stem)
    return f"{safe}_pose{config.pose}_{config.planner}_seed{config.seed}.json"


def read_episode(path: str | os.PathLike[str]) -> EpisodeResult:
    """An episode JSON file written by ``EpisodeResult.write_json``."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ViewgraspError(
            f"cannot read episode file '{path}' (an episode .json of `viewgrasp run` or"
            f" `benchmark`): {exc}"
        ) from None
    if not isinstance(data, dict):
        raise ViewgraspError(
            f"'{path}' is JSON but not an episode: it holds a {type(data).__name__}"
        )
    try:
        return EpisodeResult.from_dict(data)
    except (KeyError, TypeError, ValueError) as exc:
        # A missing, extra or mistyped field: written by other code, or edited.
        raise ViewgraspError(
            f"'{path}' is not an episode this version can read (schema {SCHEMA_VERSION}):"
            f" {type(exc).__name__}: {exc}"
        ) from None
