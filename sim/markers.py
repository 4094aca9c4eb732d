"""Fiducial marker images (ArUco and AprilTag families, :mod:`domain.markers`) and pasting them into images.

A marker texture is the marker's black square (its own one-module black border included) surrounded by a
white quiet margin, as printed on paper or a plate. Textures are pasted by a homography from the black
square's corners to where those corners must land, so the corners are exact wherever they are pasted.
"""

from __future__ import annotations

import cv2
import numpy as np

from domain.markers import aruco_dictionary, modules


def marker_texture(
    dictionary: str, marker_id: int, module_px: int, margin_px: int, black: int = 25, white: int = 235
) -> tuple[np.ndarray, np.ndarray]:
    """A BGR marker image with a white margin, and its black square's corners (4, 2) in texture pixels.

    Corners are in ArUco order (top-left, top-right, bottom-right, bottom-left) on the square's outer edge,
    which lies half a pixel outside the outermost pixel centres. ``black``/``white`` are the printed
    intensities: ink is never fully black nor paper fully white under a camera."""
    table = aruco_dictionary(dictionary)
    count = table.bytesList.shape[0]
    if not 0 <= marker_id < count:
        raise ValueError(f"marker id {marker_id} is not in {dictionary} (ids 0..{count - 1})")
    if module_px < 1 or margin_px < 0:
        raise ValueError(f"expected module_px >= 1 and margin_px >= 0, got {module_px}, {margin_px}")
    side = modules(dictionary) * module_px
    square = cv2.aruco.generateImageMarker(table, marker_id, side, borderBits=1)
    square = cv2.copyMakeBorder(square, *[margin_px] * 4, cv2.BORDER_CONSTANT, value=255)
    levels = np.linspace(black, white, 256).round().astype(np.uint8)
    texture = cv2.cvtColor(cv2.LUT(square, levels), cv2.COLOR_GRAY2BGR)
    lo, hi = margin_px - 0.5, margin_px + side - 0.5
    return texture, np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])


def paste_texture(dst: np.ndarray, texture: np.ndarray, texture_quad, dst_quad) -> np.ndarray:
    """Warp ``texture`` into ``dst`` in place so that ``texture_quad`` lands on ``dst_quad`` (both (4, 2)).

    Only the bounding box of the pasted texture is touched; pixels the texture does not cover keep their
    value. Returns the homography used (texture pixels to ``dst`` pixels)."""
    H = cv2.getPerspectiveTransform(np.float32(texture_quad), np.float32(dst_quad))
    h, w = texture.shape[:2]
    outline = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    footprint = cv2.perspectiveTransform(outline[None], H)[0]
    x0, y0 = np.maximum(np.floor(footprint.min(axis=0)).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(footprint.max(axis=0)).astype(int) + 1, [dst.shape[1], dst.shape[0]])
    if x1 > x0 and y1 > y0:
        shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        cv2.warpPerspective(texture, shift @ H, (int(x1 - x0), int(y1 - y0)), dst=dst[y0:y1, x0:x1],
                            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
    return H
