"""app.video on its own: a cut image file is named as cut, at every length, never a traceback."""

import cv2
import numpy as np
import pytest

from armpose_gpu.app.video import image_incomplete


@pytest.mark.parametrize("ext", [".bmp", ".png", ".jpg"])
def test_every_prefix_of_an_image_is_complete_only_when_whole(ext):
    img = np.random.default_rng(0).integers(0, 255, (12, 10, 3), dtype=np.uint8)
    data = cv2.imencode(ext, img)[1].tobytes()
    assert image_incomplete(data) is None
    for n in range(len(data)):
        image_incomplete(data[:n])  # a reason, or None (left to the decoder): never an exception
    # past the headers, every cut is named
    start = {".bmp": 30, ".png": 8, ".jpg": 4}[ext]
    assert all(image_incomplete(data[:n]) for n in range(start, len(data) - (2 if ext == ".jpg" else 0)))
