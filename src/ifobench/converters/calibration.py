"""Camera calibration from images of a checkerboard or ChArUco board, for the video converter's ``[camera]``.

Zhang's method as OpenCV implements it: the board's inner corners are found in every image
(``findChessboardCorners`` refined by ``cornerSubPix``, or the ChArUco detector, whose markers say which corner is
which, so a partly hidden board still counts), then ``calibrateCamera`` fits the intrinsics and five distortion
coefficients (k1, k2, p1, p2, k3) to all views at once. Board sizes count squares, as on the printed board. The
result is the ``[camera]`` table of the video config, plus the RMS reprojection error and the views used.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ifobench.data.atomic import check_new_file, write_text_atomic
from ifobench.data.errors import DatasetError

BOARDS = ("checkerboard", "charuco")
MIN_VIEWS = 3
MIN_CHARUCO_CORNERS = 6


@dataclass(frozen=True)
class Board:
    """A calibration board: ``rows`` x ``cols`` squares of side ``square`` metres (ChArUco: markers ``marker``)."""

    kind: str
    rows: int
    cols: int
    square: float
    marker: float | None = None
    dictionary: str = "DICT_4X4_50"

    def __post_init__(self) -> None:
        import cv2

        if self.kind not in BOARDS:
            raise ValueError(f"--board must be one of {', '.join(BOARDS)}, got {self.kind!r}")
        if min(self.rows, self.cols) < 3:
            raise ValueError(f"--rows and --cols count squares and must be at least 3, got {self.rows}x{self.cols}")
        if self.square <= 0:
            raise ValueError(f"--square must be positive (metres), got {self.square}")
        if self.kind == "charuco":
            if self.marker is None or not 0 < self.marker < self.square:
                raise ValueError(f"--board charuco needs --marker, the marker side in metres (0 < marker < square), got {self.marker}")
            if not self.dictionary.startswith("DICT_") or not hasattr(cv2.aruco, self.dictionary):
                raise ValueError(f"unknown marker dictionary {self.dictionary!r} (e.g. DICT_4X4_50, DICT_5X5_100)")

    def describe(self) -> str:
        return f"{self.rows}x{self.cols}-square {self.kind}"


class BoardDetector:
    """Finds the board's inner corners in a grey image: (object points [N, 3], image points [N, 2]) or ``None``."""

    def __init__(self, board: Board):
        import cv2

        self.board = board
        self.inner = (board.cols - 1, board.rows - 1)
        grid = np.mgrid[1 : board.cols, 1 : board.rows].T.reshape(-1, 2) * board.square
        self.grid = np.concatenate([grid, np.zeros((len(grid), 1))], axis=1).astype(np.float32)
        if board.kind == "charuco":
            dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
            self.charuco = cv2.aruco.CharucoBoard((board.cols, board.rows), board.square, board.marker, dictionary)
            self.detector = cv2.aruco.CharucoDetector(self.charuco)

    def find(self, grey: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        import cv2

        if self.board.kind == "charuco":
            corners, ids, _, _ = self.detector.detectBoard(grey)
            if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
                return None
            objects, points = self.charuco.matchImagePoints(corners, ids)
            return objects.reshape(-1, 3), points.reshape(-1, 2)
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
        found, corners = cv2.findChessboardCorners(grey, self.inner, flags=flags)
        if not found:
            return None
        # the refinement window must stay inside one square: a third of the smallest corner spacing
        spacing = np.linalg.norm(np.diff(corners.reshape(self.inner[1], self.inner[0], 2), axis=1), axis=2).min()
        half = int(np.clip(spacing / 3, 2, 11))
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
        corners = cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), criteria)
        return self.grid, corners.reshape(-1, 2)


@dataclass
class Calibration:
    """Intrinsics and distortion fitted to the views in which the board was found."""

    matrix: np.ndarray
    distortion: np.ndarray
    rms_px: float
    image_size: tuple[int, int]
    used: list[Path]
    skipped: list[Path]

    def toml(self, board: Board) -> str:
        """The ``[camera]`` table the video config reads, and a ``[calibration]`` table saying how it was made."""
        return "\n".join([
            "# from `ifobench datasets calibrate`. A video config reads [camera]: copy the table there, or set",
            '# camera = "<this file, relative to the config>". The intrinsics hold only at image_size.',
            "[camera]",
            f"matrix = {json.dumps(self.matrix.tolist())}",
            f"distortion = {json.dumps(self.distortion.tolist())}",
            "",
            "[calibration]",
            f"rms_reprojection_px = {self.rms_px!r}",
            f"images = {len(self.used)}",
            f"image_size = {json.dumps(list(self.image_size))}  # width, height",
            f'board = "{board.describe()}"',
            f"square = {board.square!r}",
            "",
        ])


def read_grey(path: Path) -> np.ndarray:
    """An image file as 8-bit grey; anything OpenCV cannot decode is a :class:`DatasetError` naming it."""
    import cv2

    if not path.is_file():
        raise DatasetError(path, "image file not found")
    image = cv2.imdecode(np.fromfile(path, np.uint8), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise DatasetError(path, "not a readable image (PNG, JPEG, TIFF, BMP, ...); is it truncated or not an image?")
    return image


def calibrate(images: list[str | Path], board: Board, progress: bool = True) -> Calibration:
    """Find the board in every image and fit the camera to all views where it was found."""
    import cv2

    images = [Path(p) for p in images]
    detector = BoardDetector(board)
    objects, points, used, skipped = [], [], [], []
    size = None
    for path in tqdm(images, desc="images", unit="image", disable=not progress or len(images) < 2):
        grey = read_grey(path)
        if size is None:
            size = (grey.shape[1], grey.shape[0])
        elif (grey.shape[1], grey.shape[0]) != size:
            raise DatasetError(path, f"image size {grey.shape[1]}x{grey.shape[0]} differs from {images[0].name}'s {size[0]}x{size[1]}")
        found = detector.find(grey)
        if found is None:
            skipped.append(path)
        else:
            objects.append(found[0])
            points.append(found[1])
            used.append(path)
    if not used:
        others = f" or in any of the {len(images) - 1} other images" if len(images) > 1 else ""
        raise DatasetError(images[0], f"no {board.describe()} found in this image{others} "
                                      "(--rows/--cols count squares, not inner corners)")
    if len(used) < MIN_VIEWS:
        where = skipped[0] if skipped else images[-1]
        raise DatasetError(where, f"only {len(used)} of {len(images)} images show the {board.describe()}; "
                                  f"calibration needs at least {MIN_VIEWS} views")
    try:
        rms, matrix, distortion, _, _ = cv2.calibrateCamera(objects, points, size, None, None)
    except cv2.error as e:
        raise DatasetError(used[0], f"calibration failed ({e.err}); are the views all alike?") from None
    return Calibration(matrix, distortion.ravel(), float(rms), size, used, skipped)


def write_camera(calibration: Calibration, board: Board, out: str | Path) -> Path:
    """Write ``calibration`` to ``out`` atomically."""
    out = Path(out)
    check_new_file(out)
    write_text_atomic(out, calibration.toml(board))
    return out
