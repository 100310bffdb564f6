"""Render ArUco markers at known 3-D poses through a known camera into real video files (test inputs)."""

from __future__ import annotations

from pathlib import Path

import av
import cv2
import numpy as np

WIDTH, HEIGHT = 160, 120
CAMERA_MATRIX = np.array([[170.0, 0.0, 80.0], [0.0, 170.0, 60.0], [0.0, 0.0, 1.0]])
DISTORTION = np.array([-0.08, 0.02, 0.001, -0.001, 0.0])
DICTIONARY = cv2.aruco.DICT_4X4_50


def corners_3d(length: float) -> np.ndarray:
    """Marker corners in the marker frame, in OpenCV's order (top-left, top-right, bottom-right, bottom-left)."""
    h = length / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)


def render(poses: dict[int, tuple[np.ndarray, np.ndarray, float]], seed: int = 0) -> np.ndarray:
    """One RGB frame showing marker ``id`` at (rvec, tvec, side length) in the camera frame."""
    rng = np.random.default_rng(seed)
    image = np.full((HEIGHT, WIDTH, 3), 110, np.uint8) + rng.integers(0, 8, (HEIGHT, WIDTH, 1), dtype=np.uint8)
    dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARY)
    side, pad = 60, 8
    for marker_id, (rvec, tvec, length) in poses.items():
        tile = np.full((side + 2 * pad, side + 2 * pad), 255, np.uint8)
        tile[pad : pad + side, pad : pad + side] = cv2.aruco.generateImageMarker(dictionary, marker_id, side)
        # the black square's corners land exactly on their distorted projections; the white margin follows
        projected, _ = cv2.projectPoints(corners_3d(length), rvec, tvec, CAMERA_MATRIX, DISTORTION)
        a, b = pad - 0.5, pad + side - 0.5  # pixel centres are integers, so the square's edges are half a pixel out
        src = np.array([[a, a], [b, a], [b, b], [a, b]], np.float32)
        homography = cv2.getPerspectiveTransform(src, projected.reshape(4, 2).astype(np.float32))
        warped = cv2.warpPerspective(tile, homography, (WIDTH, HEIGHT), flags=cv2.INTER_LINEAR)
        mask = cv2.warpPerspective(np.ones_like(tile), homography, (WIDTH, HEIGHT), flags=cv2.INTER_NEAREST)
        image[mask > 0] = warped[mask > 0, None]
    return image


def write_video(path: Path, frames: list[np.ndarray], fps: int, codec: str = "libx264") -> Path:
    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height, stream.pix_fmt = WIDTH, HEIGHT, "yuv420p"
        if codec == "libx264":
            stream.options = {"crf": "12", "preset": "ultrafast"}
        for frame in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path
