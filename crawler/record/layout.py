"""The layouts a recording opens in (rerun blueprints): a training run's robot, curves and tables, and a
replay's robot and speed."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import rerun as rr
import rerun.blueprint as rrb

# The 3-D view's background, the sky of the video frames (crawler.envs.scene).
BACKGROUND_RGB = [170, 196, 228]
VISITS_TITLE = "visits per state (grey: none)"
MAX_Q_TITLE = "max Q over legal actions, {unit} (grey: never visited)"
GREEDY_TITLE = "greedy action"
# The whole timeline: the viewer's default, past 2,000 decisions, is the cursor's time +- 1,000.
WHOLE_TIMELINE = rr.TimeRange(start=rr.TimeRangeBoundary.infinite(), end=rr.TimeRangeBoundary.infinite())


class BlueprintMaker(Protocol):
    """A recording's layout for a robot position (`training_blueprint`, `replay_blueprint`), following the
    `tracked` entity."""

    def __call__(self, focus: Sequence[float], *, tracked: str | None = ...) -> rrb.Blueprint: ...


def _robot_view(focus: Sequence[float], tracked: str | None) -> rrb.Spatial3DView:
    # The floor is long and the robot small: a fitted view would show a speck, so look at `focus` from 0.8 m,
    # and, given the `tracked` entity (the torso's geometry), keep looking at it as it crawls.
    x, _, z = focus
    return rrb.Spatial3DView(
        name="crawler",
        origin="/",
        contents=["/visual_geometries/**", "/bodies/**", "/scene/**"],
        background=BACKGROUND_RGB,
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=[x + 0.1, -0.75, z + 0.35],
            look_target=[x + 0.1, 0.0, z],
            eye_up=[0, 0, 1],
            tracking_entity=tracked,
        ),
    )


def nice_ceiling(value: float) -> float:
    """The least of 1, 2 and 5 times a power of ten that is at least `value` (> 0)."""
    power = 10.0 ** math.floor(math.log10(value))
    return next(step * power for step in (1, 2, 5, 10) if step * power >= value * (1 - 1e-12))


def _curve(name: str, origin: str, top: float | None = None) -> rrb.TimeSeriesView:
    axis = None if top is None else rrb.ScalarAxis(range=(0.0, top))
    return rrb.TimeSeriesView(name=name, origin=origin, axis_x=rrb.TimeAxis(view_range=WHOLE_TIMELINE), axis_y=axis)


def training_series(unit: str = "m", shown_unit: str = "mm") -> dict[str, str]:
    """A training recording's series, entity -> title: a panel's title, and the name its line carries."""
    return {
        "/metrics/reward": f"reward ({shown_unit} per decision)",
        "/metrics/greedy_speed": f"greedy speed ({shown_unit} per decision)",
        "/metrics/cumulative_reward": f"distance travelled ({shown_unit})",
        "/metrics/cumulative_regret": f"cumulative regret ({unit})",
        "/metrics/exploration": "exploration (fraction of non-greedy moves)",
    }


def training_blueprint(
    focus: Sequence[float],
    feature_weights: bool = False,
    unit: str = "m",
    shown_unit: str = "mm",
    regret_top: float | None = None,
    tracked: str | None = None,
) -> rrb.Blueprint:
    """3-D view of the robot (looking at `focus`, then following the `tracked` entity) beside the learning curves
    over the whole run, with the tables underneath and, for a feature agent (`feature_weights`), a bar chart of
    its weights; distances are in `shown_unit` (mm or px), the regret in the robot's `unit`, on an axis from 0
    to `regret_top` when given."""
    tables: list[rrb.View] = [
        rrb.Spatial2DView(name=MAX_Q_TITLE.format(unit=shown_unit), origin="/tables/max_q"),
        rrb.Spatial2DView(name=VISITS_TITLE, origin="/tables/visits"),
        rrb.Spatial2DView(name=GREEDY_TITLE, origin="/tables/greedy_action"),
    ]
    if feature_weights:
        tables.append(rrb.BarChartView(name="feature weights w", origin="/tables/feature_weights"))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                _robot_view(focus, tracked),
                rrb.Vertical(
                    *(
                        _curve(title, entity, regret_top if entity.endswith("regret") else None)
                        for entity, title in training_series(unit, shown_unit).items()
                    )
                ),
            ),
            rrb.Horizontal(*tables),
            row_shares=[3, 2],
        ),
        # Open at the end of training (the learnt gait, whole curves); scrub back to watch it learn.
        rrb.TimePanel(timeline="decision", play_state="following", state="collapsed"),
        collapse_panels=True,
    )


def replay_blueprint(focus: Sequence[float], unit: str = "m", tracked: str | None = None) -> rrb.Blueprint:
    """3-D view of the robot (following the `tracked` entity) beside its speed; the classic robot (`unit` px) has
    ticks, not seconds."""
    speed = "speed (mm/s)" if unit == "m" else f"speed ({unit} per tick)"
    return rrb.Blueprint(
        rrb.Horizontal(
            _robot_view(focus, tracked),
            rrb.TimeSeriesView(name=speed, origin="/replay"),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="time", play_state="playing"),
        collapse_panels=True,
    )
