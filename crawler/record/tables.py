"""A training recording's tables: the Q-values, visits and greedy action of every state as arm x hand images,
and how a snapshot of them is logged."""

from __future__ import annotations

import numpy as np
import rerun as rr

# The greedy action's classes: id, label (with the arrow drawn on the grid, arm raised = up, hand raised = right),
# colour.
ACTION_CLASSES = (
    (0, "arm up ↑", (230, 159, 0)),
    (1, "arm down ↓", (86, 180, 233)),
    (2, "hand up →", (0, 158, 115)),
    (3, "hand down ←", (204, 121, 167)),
)
ACTION_ARROWS = np.array([(0.0, -0.35), (0.0, 0.35), (0.35, 0.0), (-0.35, 0.0)])  # image coordinates, y down
MIN_SHOWN_Q = 1e-2  # the log colour scale's floor (mm or px): Q-values at or below it share its colour


def table_grids(
    q_values: np.ndarray,
    visits: np.ndarray,
    policy: np.ndarray,
    legal: np.ndarray,
    shape: tuple[int, int],
    distance_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three table images of a training recording, as arm x hand grids (raised arm at the top):
    log10 of the max Q-value over the `legal` actions (in the recorded unit, floored at MIN_SHOWN_Q), log10 of
    1 + the state's visits, and the greedy action's id."""
    max_q = np.where(legal.astype(bool), q_values, -np.inf).max(axis=1) * distance_scale
    # A log colour scale: optimistic values of untried pairs are many times the learnt ones.
    shown_q = np.log10(np.clip(max_q, MIN_SHOWN_Q, None))
    shown_visits = np.log10(1 + visits.sum(axis=1))
    return grid_image(shown_q, shape), grid_image(shown_visits, shape), grid_image(policy, shape)


def grid_image(values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Per-state `values` as an arm x hand image with the arm's raised buckets at the top (row 0 = highest arm)."""
    return np.ascontiguousarray(values.reshape(shape)[::-1])


def log_action_classes(stream: rr.RecordingStream) -> None:
    """The greedy action's classes (label and colour per id), once per recording."""
    rr.log(
        "tables/greedy_action",
        rr.AnnotationContext(
            [rr.AnnotationInfo(id=i, label=label, color=colour) for i, label, colour in ACTION_CLASSES]
        ),
        static=True,
        recording=stream,
    )


def log_tables(
    stream: rr.RecordingStream, max_q: np.ndarray, visits: np.ndarray, policy: np.ndarray, weights: np.ndarray | None
) -> None:
    """One snapshot of the tables (`table_grids`' images) and a feature agent's weights, at the stream's time."""
    if weights is not None:
        rr.log("tables/feature_weights", rr.BarChart(weights), recording=stream)
    for entity, grid in (("tables/max_q", max_q), ("tables/visits", visits)):
        low, high = float(grid.min()), float(grid.max())
        tensor = rr.Tensor(
            grid.astype(np.float32),
            dim_names=["arm (raised at the top)", "hand"],
            value_range=(low, max(high, low + 1e-9)),
        )
        rr.log(entity, tensor, recording=stream)
    rr.log("tables/greedy_action", rr.SegmentationImage(policy.astype(np.uint8)), recording=stream)
    rows, columns = np.indices(policy.shape)
    rr.log(
        "tables/greedy_action/arrows",
        rr.Arrows2D(
            origins=np.stack([columns.ravel() + 0.5, rows.ravel() + 0.5], axis=1) - ACTION_ARROWS[policy.ravel()] / 2,
            vectors=ACTION_ARROWS[policy.ravel()],
            colors=[20, 20, 20],
        ),
        recording=stream,
    )
