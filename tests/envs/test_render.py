"""The NumPy circle renderer."""

import numpy as np

from marl_gn.envs.render import draw_circles


def test_circle_colour_border_and_background():
    frame = draw_circles(
        np.array([[0.0, 0.0], [0.9, 0.9]]),
        np.array([0.3, 0.05]),
        np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
        size=100,
    )
    assert tuple(frame[50, 50]) == (200, 0, 0)  # centre of the red circle
    assert tuple(frame[0, 99 - 50]) == (255, 255, 255)  # background
    assert (frame == 0).all(-1).any()  # black borders
    assert tuple(frame[5, 95]) == (0, 0, 200)  # blue circle at the top right (y up)
