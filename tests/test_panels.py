"""Frames side by side and GIFs of them: one layout for the env, evaluation and quickstart."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np

from src.utils.panels import gray_to_rgb, side_by_side, write_gif


def test_side_by_side_keeps_left_to_right_order_and_rgb_repeats_gray():
    current = np.zeros((4, 4), np.uint8)
    goal = np.full((4, 4), 200, np.uint8)
    panel = side_by_side(current, goal)
    assert panel.shape == (4, 8)
    assert (panel[:, :4] == 0).all() and (panel[:, 4:] == 200).all()
    rgb = gray_to_rgb(panel)
    assert rgb.shape == (4, 8, 3) and (rgb == panel[:, :, None]).all()
    assert side_by_side(rgb, rgb).shape == (4, 16, 3)


def test_write_gif_upscales_gray_and_rgb_frames_and_sets_the_frame_rate(tmp_path):
    gray = [np.full((3, 5), 40 * i, np.uint8) for i in range(4)]
    write_gif(gray, tmp_path / "gray.gif", upscale=3, fps=10)
    clip = iio.imread(tmp_path / "gray.gif", index=None)
    assert clip.shape[:3] == (4, 9, 15)
    assert iio.immeta(tmp_path / "gray.gif")["duration"] == 100
    write_gif([gray_to_rgb(frame) for frame in gray], tmp_path / "rgb.gif")
    assert iio.imread(tmp_path / "rgb.gif", index=None).shape == (4, 6, 10, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gray.gif", "rgb.gif"]  # no temp files
