"""Camera calibration: boards rendered through a known, distorting camera give back its intrinsics."""

from __future__ import annotations

import functools
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _checks import assert_refused
from ifobench.cli import main
from ifobench.converters.video import VideoConfig

WIDTH, HEIGHT = 320, 240
CAMERA_MATRIX = np.array([[300.0, 0.0, 162.0], [0.0, 305.0, 118.0], [0.0, 0.0, 1.0]])
DISTORTION = np.array([-0.12, 0.05, 0.001, -0.0015, 0.0])
ROWS, COLS, SQUARE, MARKER = 7, 9, 0.02, 0.015
TEXELS = 40  # per square of the flat board image
# 9 views, corners found to about 0.05 px (checkerboard) and 0.2 px (ChArUco: smaller features at 320x240)
FOCAL_TOL, CENTRE_TOL_PX = 0.005, 1.5
# (tilt about x, tilt about y, turn about z, distance m, shift x, shift y): the board fills the middle and the corners
POSES = [(0, 0, 0, 0.24, 0, 0), (0.5, 0, 0.1, 0.26, 0, 0), (-0.5, 0, -0.1, 0.26, 0, 0), (0, 0.5, 0.2, 0.27, 0, 0),
         (0, -0.5, 0, 0.27, 0, 0), (0.35, 0.35, 0.3, 0.3, 0.05, 0.03), (-0.35, 0.35, -0.3, 0.3, -0.05, 0.03),
         (0.3, -0.4, 0.3, 0.32, 0.04, -0.02), (-0.3, -0.3, -0.4, 0.3, -0.05, -0.03)]


@functools.cache
def rays() -> list[np.ndarray]:
    """The viewing ray (x, y, 1) of four sub-pixel samples of every pixel, through the camera's distortion."""
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
    out = []
    for dx, dy in ((-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)):
        xs, ys = np.meshgrid(np.arange(WIDTH) + dx, np.arange(HEIGHT) + dy)
        pixels = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2).astype(np.float64)
        normalised = cv2.undistortPointsIter(pixels, CAMERA_MATRIX, DISTORTION, None, None, criteria).reshape(-1, 2)
        out.append(np.concatenate([normalised, np.ones((len(normalised), 1))], axis=1))
    return out


def board_image(kind: str) -> np.ndarray:
    """The flat board, one white square of margin around it, ``TEXELS`` per square; its origin is its top-left."""
    if kind == "charuco":
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
        board = cv2.aruco.CharucoBoard((COLS, ROWS), SQUARE, MARKER, dictionary)
        image = board.generateImage((COLS * TEXELS, ROWS * TEXELS), marginSize=0, borderBits=1)
    else:
        image = ((np.indices((ROWS * TEXELS, COLS * TEXELS)) // TEXELS).sum(0) % 2).astype(np.uint8) * 255
        image = 255 - image
    return np.pad(image, TEXELS, constant_values=255)


def render(texture: np.ndarray, pose: tuple[float, ...], seed: int) -> np.ndarray:
    """The board seen at ``pose``: each pixel's rays meet the board plane, averaged over four samples, plus noise."""
    rotation = Rotation.from_euler("xyz", pose[:3]).as_matrix()
    centre = np.array([COLS * SQUARE / 2, ROWS * SQUARE / 2, 0.0])
    translation = np.array([pose[4], pose[5], pose[3]]) - rotation @ centre
    origin = -rotation.T @ translation  # the camera centre in board coordinates
    image = np.zeros((HEIGHT, WIDTH), np.float32)
    for ray in rays():
        direction = ray @ rotation
        hit = origin + (-origin[2] / direction[:, 2])[:, None] * direction
        u, v = (hit[:, :2] / (SQUARE / TEXELS) + TEXELS - 0.5).T.reshape(2, HEIGHT, WIDTH).astype(np.float32)
        image += cv2.remap(texture.astype(np.float32), u, v, cv2.INTER_LINEAR, borderValue=128) / 4
    noise = np.random.default_rng(seed).normal(0.0, 2.0, image.shape)
    return np.clip(0.7 * image + 40 + noise, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module", params=["checkerboard", "charuco"])
def views(request, tmp_path_factory) -> tuple[str, list[Path]]:
    """The board at every pose, and a last image with no board in it."""
    folder = tmp_path_factory.mktemp(request.param)
    texture = board_image(request.param)
    paths = []
    for i, pose in enumerate(POSES):
        paths.append(folder / f"view-{i}.png")
        cv2.imwrite(str(paths[-1]), render(texture, pose, seed=i))
    paths.append(folder / "wall.png")
    cv2.imwrite(str(paths[-1]), np.full((HEIGHT, WIDTH), 120, np.uint8))
    return request.param, paths


def board_args(kind: str) -> list[str]:
    extra = ["--marker", str(MARKER)] if kind == "charuco" else []
    return ["--board", kind, "--rows", str(ROWS), "--cols", str(COLS), "--square", str(SQUARE), *extra]


def test_recovers_known_camera(views, tmp_path, capsys):
    kind, images = views
    out = tmp_path / "camera.toml"
    assert main(["datasets", "calibrate", *map(str, images), *board_args(kind), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"skipped   {images[-1]}: no 7x9-square {kind} found" in printed
    written = tomllib.loads(out.read_text())
    matrix = np.array(written["camera"]["matrix"])
    error = np.abs(matrix - CAMERA_MATRIX)
    print(f"{kind}: fx {matrix[0, 0]:.2f} (true {CAMERA_MATRIX[0, 0]}), fy {matrix[1, 1]:.2f} ({CAMERA_MATRIX[1, 1]}), "
          f"cx {matrix[0, 2]:.2f} ({CAMERA_MATRIX[0, 2]}), cy {matrix[1, 2]:.2f} ({CAMERA_MATRIX[1, 2]}); "
          f"RMS {written['calibration']['rms_reprojection_px']:.3f} px")
    assert error[0, 0] < FOCAL_TOL * CAMERA_MATRIX[0, 0] and error[1, 1] < FOCAL_TOL * CAMERA_MATRIX[1, 1]
    assert error[0, 2] < CENTRE_TOL_PX and error[1, 2] < CENTRE_TOL_PX
    assert written["calibration"]["images"] == len(POSES) and written["calibration"]["image_size"] == [WIDTH, HEIGHT]
    assert written["calibration"]["rms_reprojection_px"] < 0.5
    assert len(written["camera"]["distortion"]) == 5
    # the video converter's config loader takes the file as it is
    config = tmp_path / "video.toml"
    config.write_text('fps = 20\ntask = "t"\ncamera = "camera.toml"\n[[state]]\nmarker = 3\nfield = "position"\nlength = 0.05\n')
    loaded = VideoConfig.load(config)
    assert np.array_equal(loaded.camera_matrix, matrix)
    assert loaded.distortion == tuple(written["camera"]["distortion"])


def test_bad_input_is_refused(views, tmp_path, capsys):
    kind, images = views
    out = tmp_path / "out" / "camera.toml"
    out.parent.mkdir()
    argv = lambda *files: ["datasets", "calibrate", *map(str, files), *board_args(kind), "--out", str(out)]  # noqa: E731
    text = tmp_path / "notes.png"
    text.write_text("not an image\n")
    assert_refused(argv(images[0], text), out, capsys, str(text), "not a readable image")
    assert_refused(argv(images[-1], images[-1]), out, capsys, str(images[-1]), f"no 7x9-square {kind} found")
    assert_refused(argv(images[0], images[1], images[-1]), out, capsys, str(images[-1]), "only 2 of 3 images",
                   "at least 3 views")
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((HEIGHT // 2, WIDTH // 2), np.uint8))
    assert_refused(argv(images[0], small), out, capsys, str(small), "image size 160x120 differs")
    if kind == "charuco":
        no_marker = [a for a in argv(*images) if a not in ("--marker", str(MARKER))]
        assert_refused(no_marker, out, capsys, "--board charuco needs --marker")
    assert list(out.parent.iterdir()) == []
