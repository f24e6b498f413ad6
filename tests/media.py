"""Decoding what the tests render (tests/test_render.py, test_video.py, test_reproduce_videos.py)."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio


def decode_video(path: Path) -> tuple[int, tuple[int, int], float | None]:
    """Every frame of a video decoded: (frames, (width, height), fps)."""
    reader = imageio.get_reader(path)
    try:
        n, shape = 0, None
        for frame in reader:
            n, shape = n + 1, frame.shape
        fps = reader.get_meta_data().get("fps")
    finally:
        reader.close()
    return n, (shape[1], shape[0]), fps
