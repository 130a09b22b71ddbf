"""The crawler's four actions, shared by every crawler robot: one bucket up or down for the arm or the hand."""

from __future__ import annotations

import numpy as np

ARM_UP, ARM_DOWN, HAND_UP, HAND_DOWN = 0, 1, 2, 3
N_ACTIONS = 4
ACTION_NAMES = ("arm up", "arm down", "hand up", "hand down")
# Bucket change (arm, hand) made by each action.
ACTION_MOVES = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.int64)
# Opposite of each action: arm up <-> arm down, hand up <-> hand down.
INVERSE_ACTION = (ARM_DOWN, ARM_UP, HAND_DOWN, HAND_UP)
