"""Demonstrations from videos: fiducial markers seen by a calibrated camera become the state vector.

Every frame is searched for ArUco/AprilTag markers (OpenCV's detector with sub-pixel corners); each marker's pose
in the camera frame comes from ``solvePnP`` (IPPE for squares) with the configured intrinsics and distortion (the
``[camera]`` table, or ``camera = "camera.toml"`` naming a file written by ``ifobench datasets calibrate``). A
fixed world marker, if configured, defines the world frame: the camera is assumed static within a video, so the
world marker's pose is solved once from its corners averaged over every frame where it is seen. The config maps (marker, position or
quaternion) pairs to slots of ``observation.state``; the marker streams are resampled to the dataset's fps and
split at long gaps (see :mod:`ifobench.converters.resample`). One video gives one episode, or several when split.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ifobench.converters.resample import GapPolicy, Stream, resample
from ifobench.data.errors import DatasetError
from ifobench.data.tomlfile import Table, read_toml
from ifobench.data.video_feature import video_feature
from ifobench.data.writer import DatasetWriter, Episode, state_features

FIELDS = {"position": 3, "quaternion": 4}
VIDEO_KEY = "observation.image"
AMBIGUITY_PX = 0.5


@dataclass(frozen=True)
class Slot:
    """One part of the state vector: a marker's ``position`` (x, y, z metres) or ``quaternion`` (x, y, z, w)."""

    marker: int
    field: str


@dataclass(frozen=True)
class VideoConfig:
    """How to turn marker videos into states; loaded from TOML by :meth:`load`."""

    fps: int
    task: str
    dictionary: str
    camera_matrix: tuple[tuple[float, ...], ...]
    distortion: tuple[float, ...]
    marker_lengths: dict[int, float]
    slots: tuple[Slot, ...]
    gaps: GapPolicy
    world_marker: int | None = None
    keep_video: bool = False
    success_at_end: bool = True

    @property
    def state_dim(self) -> int:
        return sum(FIELDS[s.field] for s in self.slots)

    @classmethod
    def load(cls, path: str | Path) -> VideoConfig:
        import cv2

        root = read_toml(path)
        root.check_unknown({"fps", "task", "dictionary", "camera", "world", "state", "max_gap_s", "on_long_gap",
                            "min_episode_s", "keep_video", "success_at_end"})
        dictionary = root.get("dictionary", str, "DICT_4X4_50")
        if not dictionary.startswith("DICT_") or not hasattr(cv2.aruco, dictionary):
            raise root.error("dictionary", f"unknown marker dictionary {dictionary!r} (e.g. DICT_4X4_50, DICT_APRILTAG_36h11)")
        camera = _camera_table(root)
        camera.check_unknown({"matrix", "distortion"})
        matrix = camera.numbers("matrix", (3, 3))
        distortion = np.array(camera.get("distortion", list, [0.0] * 5), dtype=np.float64)
        if distortion.ndim != 1 or len(distortion) not in (4, 5, 8, 12, 14):
            raise camera.error("distortion", f"expected 4, 5, 8, 12 or 14 coefficients, got {len(distortion)}")
        lengths: dict[int, float] = {}
        world_marker = None
        if "world" in root.data:
            world = root.table("world")
            world.check_unknown({"marker", "length"})
            world_marker = world.get("marker", int)
            lengths[world_marker] = world.positive("length")
        slots = []
        for entry in root.tables("state"):
            entry.check_unknown({"marker", "field", "length"})
            marker = entry.get("marker", int)
            if marker == world_marker:
                raise entry.error("marker", f"marker {marker} is the world marker")
            length = entry.positive("length")
            if lengths.setdefault(marker, length) != length:
                raise entry.error("length", f"marker {marker} was given another length before ({lengths[marker]})")
            slots.append(Slot(marker, entry.get("field", str, choices=tuple(FIELDS))))
        return cls(
            fps=root.positive("fps", kind=int),
            task=root.get("task", str),
            dictionary=dictionary,
            camera_matrix=tuple(map(tuple, matrix.tolist())),
            distortion=tuple(distortion.tolist()),
            marker_lengths=lengths,
            slots=tuple(slots),
            gaps=GapPolicy.from_table(root),
            world_marker=world_marker,
            keep_video=root.get("keep_video", bool, False),
            success_at_end=root.get("success_at_end", bool, True),
        )


def _camera_table(root: Table) -> Table:
    """The ``[camera]`` table, or the camera of the file named by ``camera = "..."``: a calibration TOML written by
    ``ifobench datasets calibrate``, a JSON file (``K`` or ``camera_matrix``, and ``D``, ``dist`` or
    ``distortion``), or a YAML file, OpenCV's ``FileStorage`` (``camera_matrix``, ``distortion_coefficients``) or
    ROS's ``camera_info`` (the same keys with ``data`` lists)."""
    if not isinstance(root.get("camera", (dict, str)), str):
        return root.table("camera")
    path = root.path.parent / root.data["camera"]
    if path.suffix == ".toml":
        return read_toml(path).table("camera")
    if not path.is_file():
        raise DatasetError(path, "camera file not found")
    return Table(path, "", _camera_file(path))


def _matrix_values(value: object) -> object:
    """A matrix given as nested lists, a flat list, or ROS's ``{rows, cols, data}``, as nested lists or flat."""
    if isinstance(value, dict) and "data" in value:
        return value["data"]
    return value


def _camera_file(path: Path) -> dict:
    """``{"matrix": [[3x3]], "distortion": [...]}`` from a JSON or YAML camera file."""
    import json

    import cv2

    if path.suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise DatasetError(path, f"not valid JSON ({e})") from None
        if not isinstance(data, dict):
            raise DatasetError(path, "a camera file must be a JSON object")
    elif path.suffix in (".yaml", ".yml"):
        if path.read_text(errors="replace").startswith("%YAML"):  # OpenCV's FileStorage
            storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
            data = {k: storage.getNode(k).mat() for k in ("camera_matrix", "distortion_coefficients")
                    if not storage.getNode(k).empty()}
            data = {k: v.tolist() for k, v in data.items() if v is not None}
            storage.release()
        else:
            import yaml

            try:
                data = yaml.safe_load(path.read_text())
            except yaml.YAMLError as e:
                raise DatasetError(path, f"not valid YAML ({e})") from None
        if not isinstance(data, dict):
            raise DatasetError(path, "a camera file must be a YAML mapping")
    else:
        raise DatasetError(path, "a camera file is .toml, .json, .yaml or .yml")
    matrix = next((data[k] for k in ("K", "camera_matrix", "matrix") if k in data), None)
    if matrix is None:
        raise DatasetError(path, "no camera matrix (K, camera_matrix or matrix)")
    matrix = _matrix_values(matrix)
    if isinstance(matrix, list) and len(matrix) == 9 and not any(isinstance(v, list) for v in matrix):
        matrix = [matrix[0:3], matrix[3:6], matrix[6:9]]
    distortion = next((data[k] for k in ("D", "dist", "distortion", "distortion_coefficients") if k in data), [0.0] * 5)
    distortion = _matrix_values(distortion)
    if isinstance(distortion, list) and distortion and isinstance(distortion[0], list):
        distortion = [v for row in distortion for v in row]
    return {"matrix": matrix, "distortion": distortion}


@dataclass
class Track:
    """What one video showed: frame times, each marker's detections, and the frames when kept."""

    times: np.ndarray
    positions: dict[int, list[tuple[float, np.ndarray]]]
    rotations: dict[int, list[tuple[float, np.ndarray]]]
    frames: list[np.ndarray] | None
    world: tuple[np.ndarray, np.ndarray] = (np.eye(3), np.zeros(3))


class MarkerTracker:
    """Detects the configured markers in a grey image and estimates their poses in the camera frame."""

    def __init__(self, config: VideoConfig):
        import cv2

        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, config.dictionary))
        self.detector = cv2.aruco.ArucoDetector(dictionary, params)
        self.matrix = np.array(config.camera_matrix)
        self.distortion = np.array(config.distortion)
        self.corners = {m: _square(length) for m, length in config.marker_lengths.items()}
        self.last: dict[int, np.ndarray] = {}
        self.world_marker = config.world_marker
        self.world_corners: list[np.ndarray] = []

    def poses(self, grey: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """{marker id: (rotation 3x3, translation 3)} of the wanted markers seen in ``grey``."""
        import cv2

        corners, ids, _ = self.detector.detectMarkers(grey)
        found, seen = {}, set()
        for image_points, marker in zip(corners, [] if ids is None else ids.ravel()):
            marker = int(marker)
            if marker not in self.corners or marker in seen:
                continue
            seen.add(marker)
            if marker == self.world_marker:
                self.world_corners.append(image_points.reshape(4, 2))
            elif (pose := self._solve(marker, image_points.reshape(4, 2))) is not None:
                found[marker] = pose
        return found

    def world_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The static world marker's pose in the camera frame, from its corners averaged over all frames."""
        self.last.pop(self.world_marker, None)
        return self._solve(self.world_marker, np.mean(self.world_corners, axis=0))

    def _solve(self, marker: int, image_points: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        import cv2

        n, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            self.corners[marker], image_points, self.matrix, self.distortion, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        if not n:
            return None
        return self._pick(marker, [cv2.Rodrigues(r)[0] for r in rvecs], tvecs, errors.ravel())

    def _pick(self, marker: int, rotations: list, tvecs: list, errors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Resolve IPPE's two-fold ambiguity: the solution nearest the marker's last rotation, unless it
        reprojects clearly worse; the lowest reprojection error on first sight."""
        best = int(np.argmin(errors))
        last = self.last.get(marker)
        if last is not None and len(rotations) == 2:
            distance = [np.arccos(np.clip((np.trace(last.T @ r) - 1) / 2, -1, 1)) for r in rotations]
            nearest = int(np.argmin(distance))
            if errors[nearest] <= 2 * errors[best] + AMBIGUITY_PX:
                best = nearest
        self.last[marker] = rotations[best]
        return rotations[best], tvecs[best].ravel()


def _square(length: float) -> np.ndarray:
    h = length / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)


def track(video: Path, config: VideoConfig, progress: bool = True) -> Track:
    """Decode ``video`` with PyAV and record the pose of every configured marker in every frame."""
    import av

    tracker = MarkerTracker(config)
    times: list[float] = []
    positions: dict[int, list] = {s.marker: [] for s in config.slots}
    rotations: dict[int, list] = {s.marker: [] for s in config.slots}
    frames: list[np.ndarray] | None = [] if config.keep_video else None
    try:
        with av.open(str(video)) as container:
            if not container.streams.video:
                raise DatasetError(video, "no video stream in file")
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            rate = float(stream.average_rate or stream.guessed_rate or config.fps)
            with tqdm(total=stream.frames or None, desc=video.name, unit="frame", disable=not progress, leave=False) as bar:
                for i, frame in enumerate(container.decode(stream)):
                    t = float(frame.time) if frame.time is not None else i / rate
                    times.append(t)
                    for marker, (rotation, translation) in tracker.poses(frame.to_ndarray(format="gray")).items():
                        positions[marker].append((t, translation))
                        rotations[marker].append((t, rotation))
                    if frames is not None:
                        frames.append(frame.to_ndarray(format="rgb24"))
                    bar.update()
    except av.error.FFmpegError as e:
        raise DatasetError(video, f"not a readable video ({e.strerror or e}); is it truncated or not a video?") from None
    if not times:
        raise DatasetError(video, "no frames decoded (empty or truncated video)")
    seen = {m: len(p) for m, p in positions.items()}
    if config.world_marker is not None:
        seen[config.world_marker] = len(tracker.world_corners)
    for marker, count in seen.items():
        if not count:
            raise DatasetError(video, f"marker {marker} ({config.dictionary}) never detected in {len(times)} frames")
    world = tracker.world_pose() if config.world_marker is not None else (np.eye(3), np.zeros(3))
    return Track(np.array(times), positions, rotations, frames, world)


def marker_streams(track: Track, config: VideoConfig) -> list[Stream]:
    """One stream per state slot, in the world frame when a world marker is configured."""
    from scipy.spatial.transform import Rotation

    world_r, world_t = track.world
    streams = []
    for slot in config.slots:
        times = np.array([t for t, _ in track.positions[slot.marker]])
        if slot.field == "position":
            values = np.stack([world_r.T @ (p - world_t) for _, p in track.positions[slot.marker]])
        else:
            values = Rotation.from_matrix(np.stack([world_r.T @ r for _, r in track.rotations[slot.marker]])).as_quat()
            values = _continuous(values)
        streams.append(Stream(f"marker {slot.marker} {slot.field}", times, values))
    return streams


def _continuous(quaternions: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions lie in the same hemisphere (q and -q are the same rotation)."""
    out = quaternions.copy()
    if out[0, 3] < 0:
        out[0] = -out[0]
    for i in range(1, len(out)):
        if out[i] @ out[i - 1] < 0:
            out[i] = -out[i]
    return out


def _normalise_quaternions(states: np.ndarray, slots: tuple[Slot, ...]) -> np.ndarray:
    offset = 0
    for slot in slots:
        width = FIELDS[slot.field]
        if slot.field == "quaternion":
            block = states[:, offset : offset + width]
            states[:, offset : offset + width] = block / np.linalg.norm(block, axis=1, keepdims=True)
        offset += width
    return states


def _nearest_frames(track: Track, start: float, count: int, fps: int) -> np.ndarray:
    grid = start + np.arange(count) / fps
    index = np.clip(np.searchsorted(track.times, grid), 1, len(track.times) - 1)
    index -= (grid - track.times[index - 1]) < (track.times[index] - grid)
    return np.stack([track.frames[i] for i in index])


def _frame_size(video: Path) -> tuple[int, int]:
    import av

    try:
        with av.open(str(video)) as container:
            stream = container.streams.video[0]
            return stream.height, stream.width
    except (av.error.FFmpegError, IndexError) as e:
        raise DatasetError(video, f"not a readable video ({e})") from None


def convert_video(videos: list[str | Path], config: VideoConfig, out: str | Path, progress: bool = True) -> Path:
    """Track the markers in ``videos`` and write the state-only dataset to ``out`` (atomically)."""
    videos = [Path(v) for v in videos]
    for video in videos:
        if not video.is_file():
            raise DatasetError(video, "video file not found")
    features = state_features(config.state_dim)
    if config.keep_video:
        features[VIDEO_KEY] = video_feature(*_frame_size(videos[0]))
    reports = []
    with DatasetWriter(out, fps=config.fps, features=features) as writer:
        for video in tqdm(videos, desc="videos", unit="video", disable=not progress or len(videos) < 2):
            tracked = track(video, config, progress)
            if config.keep_video and tracked.frames[0].shape != features[VIDEO_KEY]["shape"]:
                raise DatasetError(video, f"frame size {tracked.frames[0].shape[:2]} differs from the first video's")
            segments, gaps = resample(marker_streams(tracked, config), config.fps, config.gaps.max_gap_s)
            kept, report = config.gaps.apply(segments, gaps, config.fps)
            for i, segment in enumerate(kept):
                states = _normalise_quaternions(segment.values, config.slots).astype(np.float32)
                success = np.zeros(len(states), bool)
                success[-1] = config.success_at_end and i == len(kept) - 1 and segment is segments[-1]
                videos_kept = {VIDEO_KEY: _nearest_frames(tracked, segment.start, len(states), config.fps)} if config.keep_video else {}
                writer.add_episode(Episode(task=config.task, frames={"observation.state": states, "next.success": success}, videos=videos_kept))
            detected = {m: len(p) for m, p in tracked.positions.items()}
            reports.append({"file": video.name, "frames": len(tracked.times), "detected": detected,
                            "episodes": len(kept), **report,
                            # the video's own clock: 0 is its first frame; where each episode's grid starts on it
                            "start_time_s": float(tracked.times[0]) if len(tracked.times) else 0.0,
                            "episode_grid_offsets_s": [round(s.start - float(tracked.times[0]), 9) for s in kept]})
        if not writer.episode_rows:
            raise DatasetError(videos[0], "no episode left after gap handling (see --config max_gap_s, min_episode_s)")
        config_record = {**asdict(config), "marker_lengths": {str(k): v for k, v in config.marker_lengths.items()}}
        return writer.finish({"kind": "video", "config": config_record, "inputs": reports})
