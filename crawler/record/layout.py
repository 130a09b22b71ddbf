"""The layouts a recording opens in (rerun blueprints): a training run's robot, curves and tables, and a
replay's robot and speed."""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

# The 3-D view's background, the sky of the video frames (crawler.envs.scene).
BACKGROUND_RGB = [170, 196, 228]
VISITS_TITLE = "visits, log10(1 + n) (arm ↑ × hand →)"
MAX_Q_TITLE = "max Q over legal actions, log10 of {unit} (arm ↑ × hand →)"


def _robot_view(focus: Sequence[float]) -> rrb.Spatial3DView:
    # The floor is long and the robot small: a fitted view would show a speck, so look at `focus` from 0.8 m.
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
        ),
    )


def _heatmap(name: str, origin: str) -> rrb.TensorView:
    return rrb.TensorView(name=name, origin=origin, scalar_mapping=rrb.TensorScalarMapping(colormap="viridis"))


def training_blueprint(
    focus: Sequence[float], feature_weights: bool = False, unit: str = "m", shown_unit: str = "mm"
) -> rrb.Blueprint:
    """3-D view of the robot (looking at `focus`) beside the learning curves, with the tables underneath and,
    for a feature agent (`feature_weights`), a bar chart of its weights; distances are in `shown_unit` (mm
    or px), the regret in the robot's `unit`."""
    tables: list[rrb.View] = [
        _heatmap(MAX_Q_TITLE.format(unit=shown_unit), "/tables/max_q"),
        _heatmap(VISITS_TITLE, "/tables/visits"),
        rrb.Spatial2DView(name="greedy action (arm ↑ × hand →; hover for the key)", origin="/tables/greedy_action"),
    ]
    if feature_weights:
        tables.append(rrb.BarChartView(name="feature weights w", origin="/tables/feature_weights"))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                _robot_view(focus),
                rrb.Vertical(
                    rrb.TimeSeriesView(name=f"reward ({shown_unit} per decision)", origin="/metrics/reward"),
                    rrb.TimeSeriesView(
                        name=f"greedy speed ({shown_unit} per decision)", origin="/metrics/greedy_speed"
                    ),
                    rrb.TimeSeriesView(name=f"distance travelled ({shown_unit})", origin="/metrics/cumulative_reward"),
                    rrb.TimeSeriesView(name=f"cumulative regret ({unit})", origin="/metrics/cumulative_regret"),
                    rrb.TimeSeriesView(
                        name="exploration (fraction of non-greedy moves)", origin="/metrics/exploration"
                    ),
                ),
            ),
            rrb.Horizontal(*tables),
            row_shares=[3, 2],
        ),
        # Open at the end of training (the learnt gait, whole curves); scrub back to watch it learn.
        rrb.TimePanel(timeline="decision", play_state="following", state="collapsed"),
        collapse_panels=True,
    )


def replay_blueprint(focus: Sequence[float], unit: str = "m") -> rrb.Blueprint:
    """3-D view of the robot beside its speed; the classic robot (`unit` px) has ticks, not seconds."""
    speed = "speed (mm/s)" if unit == "m" else f"speed ({unit} per tick)"
    return rrb.Blueprint(
        rrb.Horizontal(
            _robot_view(focus),
            rrb.TimeSeriesView(name=speed, origin="/replay"),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="time", play_state="playing"),
        collapse_panels=True,
    )
