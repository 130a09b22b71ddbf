"""How the classic robot is drawn: a 2-D `rgb_array` frame (`draw`) and an MJCF of its shape for rerun
recordings (`visual_mjcf`). Drawing only: the robot's geometry and reward are `crawler.envs.classic`'s, which
passes its dimensions in (`ClassicShape`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ClassicShape:
    """What the drawing needs of the classic robot.

    Args:
        body_width: the body's width (px).
        body_height: the body's height (px).
        arm_length: the arm's length (px), hinged at the body's top front corner.
        hand_length: the hand's length (px), hinged at the arm's tip.
        metres_per_pixel: the scale of the MuJoCo drawing (`visual_mjcf`).
    """

    body_width: float
    body_height: float
    arm_length: float
    hand_length: float
    metres_per_pixel: float


def visual_mjcf(shape: ClassicShape) -> str:
    """An MJCF of the classic robot for drawing only (no physics is stepped): joints root_x (slide), root_pitch
    at the body's rear corner, arm and hand (hinges, hand relative to arm), all turning up for positive angles."""
    w, h = shape.body_width * shape.metres_per_pixel, shape.body_height * shape.metres_per_pixel
    arm, hand = shape.arm_length * shape.metres_per_pixel, shape.hand_length * shape.metres_per_pixel
    return f"""<mujoco model="classic crawler">
  <compiler angle="radian"/>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.42 0.58 0.32" rgb2="0.5 0.66 0.4" width="64" height="64"/>
    <material name="grid" texture="grid" texrepeat="200 2" reflectance="0"/>
  </asset>
  <worldbody>
    <light pos="0 -1 2" dir="0 0.5 -1"/>
    <geom name="floor" type="plane" size="50 0.5 0.1" material="grid"/>
    <body name="torso">
      <joint name="root_x" type="slide" axis="1 0 0"/>
      <joint name="root_pitch" type="hinge" axis="0 -1 0"/>
      <geom name="torso" type="box" pos="{w / 2} 0 {h / 2}" size="{w / 2} 0.04 {h / 2}" rgba="0.35 0.35 0.7 1"/>
      <body name="arm" pos="{w} 0 {h}">
        <joint name="arm" type="hinge" axis="0 -1 0"/>
        <geom name="arm" type="capsule" fromto="0 0 0 {arm} 0 0" size="0.01" rgba="0.8 0.35 0.15 1"/>
        <body name="hand" pos="{arm} 0 0">
          <joint name="hand" type="hinge" axis="0 -1 0"/>
          <geom name="hand" type="capsule" fromto="0 0 0 {hand} 0 0" size="0.008" rgba="0.86 0.6 0.15 1"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def draw(shape: ClassicShape, pose: np.ndarray, width: int, height: int) -> np.ndarray:
    """An (height, width, 3) uint8 drawing of the robot at `pose`, the view centred on the body."""
    x_metres, tilt, arm, hand_relative = (float(v) for v in pose)
    x, hand = x_metres / shape.metres_per_pixel, arm + hand_relative
    body_width, body_height = shape.body_width, shape.body_height
    arm_length, hand_length = shape.arm_length, shape.hand_length
    scale = width / 320.0
    corner = np.array([width * 0.3, height * 0.75])  # the body's rear corner on screen; the floor passes here
    rotation = np.array([[math.cos(tilt), -math.sin(tilt)], [math.sin(tilt), math.cos(tilt)]])

    def screen(points: np.ndarray) -> np.ndarray:  # robot frame (px, y up) -> image (column, row)
        turned = points @ rotation.T * scale
        return np.column_stack([corner[0] + turned[:, 0], corner[1] - turned[:, 1]])

    image = np.full((height, width, 3), 235, dtype=np.uint8)
    image[int(corner[1]) :, :] = (120, 160, 90)  # the floor
    stripe = round(-x * scale) % 40  # floor marks that move back as the body moves forward
    for column in range(stripe, width, 40):
        image[int(corner[1]) :, column : column + 2] = (90, 120, 70)
    body = screen(np.array([[0, 0], [body_width, 0], [body_width, body_height], [0, body_height], [0, 0]]))
    elbow = (body_width + arm_length * math.cos(arm), body_height + arm_length * math.sin(arm))
    tip = (elbow[0] + hand_length * math.cos(hand), elbow[1] + hand_length * math.sin(hand))
    limbs = screen(np.array([[body_width, body_height], elbow, tip]))
    for start, end in itertools.pairwise(body):
        _line(image, start, end, 2.0 * scale, (60, 60, 140))
    _line(image, limbs[0], limbs[1], 4.0 * scale, (200, 90, 40))
    _line(image, limbs[1], limbs[2], 3.0 * scale, (220, 150, 40))
    return image


def _line(image: np.ndarray, start: np.ndarray, end: np.ndarray, radius: float, colour: tuple[int, int, int]) -> None:
    """Stamp discs of `radius` along the segment start-end (image columns, rows)."""
    samples = max(2, int(np.hypot(*(end - start))) * 2)
    height, width = image.shape[:2]
    r = max(1, math.ceil(radius))
    offsets = np.array([(dx, dy) for dx in range(-r, r + 1) for dy in range(-r, r + 1) if dx * dx + dy * dy <= r * r])
    centres = np.linspace(start, end, samples).round().astype(int)
    points = (centres[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
    inside = (points[:, 0] >= 0) & (points[:, 0] < width) & (points[:, 1] >= 0) & (points[:, 1] < height)
    image[points[inside, 1], points[inside, 0]] = colour
