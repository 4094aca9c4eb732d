"""ROS 2 image messages (``sensor_msgs/Image``, ``sensor_msgs/CompressedImage``) as the BGR frames the tracker
works on, the way ``cv_bridge`` converts them.

Raw encodings (``sensor_msgs/image_encodings.hpp``): ``bgr8``, ``rgb8``, ``bgra8``, ``rgba8``, ``mono8``,
``mono16`` (the top 8 bits), ``8UC1``/``8UC3`` (taken as mono8/bgr8) and the 8-bit Bayer mosaics
``bayer_rggb8``, ``bayer_bggr8``, ``bayer_gbrg8``, ``bayer_grbg8`` (demosaiced as cv_bridge does). Rows may be
padded (``step``). Compressed formats: JPEG and PNG (``jpeg``, ``png``, or image_transport's
``"rgb8; jpeg compressed bgr8"``); ``compressedDepth`` and video codecs are refused.
"""

from __future__ import annotations

import cv2
import numpy as np

from wire.codecs import RawImage

# encoding -> (channels, bytes per channel, cv2 conversion to BGR or None)
RAW_ENCODINGS: dict[str, tuple[int, int, int | None]] = {
    "bgr8": (3, 1, None),
    "8UC3": (3, 1, None),
    "rgb8": (3, 1, cv2.COLOR_RGB2BGR),
    "bgra8": (4, 1, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, 1, cv2.COLOR_RGBA2BGR),
    "mono8": (1, 1, cv2.COLOR_GRAY2BGR),
    "8UC1": (1, 1, cv2.COLOR_GRAY2BGR),
    "mono16": (1, 2, cv2.COLOR_GRAY2BGR),
    # OpenCV names a Bayer pattern by its second row's first two pixels: ROS rggb is OpenCV's BG.
    "bayer_rggb8": (1, 1, cv2.COLOR_BayerBG2BGR),
    "bayer_bggr8": (1, 1, cv2.COLOR_BayerRG2BGR),
    "bayer_gbrg8": (1, 1, cv2.COLOR_BayerGR2BGR),
    "bayer_grbg8": (1, 1, cv2.COLOR_BayerGB2BGR),
}
COMPRESSED_FORMATS = ("jpeg", "jpg", "png")


class UnsupportedEncoding(ValueError):
    """An image encoding or compressed format the tracker cannot turn into a BGR frame."""


def raw_to_bgr(image: RawImage) -> np.ndarray | None:
    """The BGR uint8 frame of a raw Image; None when its sizes and data disagree (a malformed message)."""
    if image.encoding not in RAW_ENCODINGS:
        raise UnsupportedEncoding(f"Image encoding {image.encoding!r}")
    channels, depth, conversion = RAW_ENCODINGS[image.encoding]
    h, w, step = image.height, image.width, image.step
    row = w * channels * depth
    if h <= 0 or w <= 0 or step < row or image.data.size < step * h:
        return None
    pixels = image.data[:step * h].reshape(h, step)[:, :row]
    if depth == 2:
        pixels = (pixels.copy().view(">u2" if image.is_bigendian else "<u2") >> 8).astype(np.uint8)
    pixels = pixels.reshape(h, w, channels) if channels > 1 else pixels.reshape(h, w)
    return np.ascontiguousarray(pixels) if conversion is None else cv2.cvtColor(pixels, conversion)


def check_format(fmt: str) -> None:
    """Raise unless a CompressedImage ``format`` is one the decoder reads (an empty one is tried as well)."""
    text = fmt.lower()
    if "compresseddepth" in text or (text.strip() and not any(f in text for f in COMPRESSED_FORMATS)):
        raise UnsupportedEncoding(f"CompressedImage format {fmt!r}")


def compressed_to_bgr(data: bytes, fmt: str) -> np.ndarray | None:
    """The BGR frame of a CompressedImage's bytes; None when they cannot be decoded."""
    check_format(fmt)
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)


def supported() -> str:
    """The encodings and formats accepted, for error messages."""
    return f"Image {', '.join(RAW_ENCODINGS)}; CompressedImage {', '.join(COMPRESSED_FORMATS)}"
