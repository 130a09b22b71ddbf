"""All rerun calls of the project: training recordings and gait replays.

Geometry comes from the MJCF once (static, via rerun-loader-mjcf); body poses, scalar series and tables are
sent in batches with `send_columns`, never one `log` call per decision.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

import mujoco
import numpy as np

# rerun's own log lines (one per failed write) would flood stderr; its errors reach us as exceptions, which
# become one line. A user who wants them sets RUST_LOG.
os.environ.setdefault("RUST_LOG", "off")

import rerun as rr
import rerun.blueprint as rrb
from rerun_loader_mjcf import MJCFLogger

from crawler.errors import CrawlerError

APPLICATION_ID = "crawler"
# A training recording holds the pose of every decision of the first POSES_IN_FULL, then of the last
# POSE_WINDOW of every POSE_PERIOD decisions (the gait as it was then): a long run's file grows by 10 %
# of the poses, and rewards are kept for every decision.
POSES_IN_FULL, POSE_PERIOD, POSE_WINDOW = 10_000, 10_000, 1_000


def recorded_poses(decisions: np.ndarray) -> np.ndarray:
    """Which of the (1-based) `decisions` a training recording keeps the pose of."""
    return (decisions <= POSES_IN_FULL) | ((decisions - 1) % POSE_PERIOD >= POSE_PERIOD - POSE_WINDOW)


def _robot_view(focus: Sequence[float]) -> rrb.Spatial3DView:
    # The floor is long and the robot small: a fitted view would show a speck, so look at `focus` from 1.3 m.
    x, _, z = focus
    return rrb.Spatial3DView(
        name="crawler",
        origin="/",
        contents=["/visual_geometries/**", "/bodies/**"],
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, position=[x, -1.3, z + 0.45], look_target=[x, 0.0, z], eye_up=[0, 0, 1]
        ),
    )


def _heatmap(name: str, origin: str) -> rrb.TensorView:
    return rrb.TensorView(name=name, origin=origin, scalar_mapping=rrb.TensorScalarMapping(colormap="viridis"))


def training_blueprint(focus: Sequence[float], feature_weights: bool = False, unit: str = "m") -> rrb.Blueprint:
    """3-D view of the robot (looking at `focus`) beside the learning curves, with the tables underneath and,
    for a feature agent (`feature_weights`), a bar chart of its weights; distances are in `unit` (m or px)."""
    tables = [
        _heatmap("max Q (arm x hand)", "/tables/max_q"),
        _heatmap("visits (arm x hand)", "/tables/visits"),
        _heatmap("greedy action: 0 arm up, 1 arm down, 2 hand up, 3 hand down", "/tables/greedy_action"),
    ]
    if feature_weights:
        tables.append(rrb.BarChartView(name="feature weights w", origin="/tables/feature_weights"))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                _robot_view(focus),
                rrb.Vertical(
                    rrb.TimeSeriesView(name=f"reward ({unit} per decision)", origin="/metrics/reward"),
                    rrb.TimeSeriesView(name=f"greedy speed ({unit} per decision)", origin="/metrics/greedy_speed"),
                    rrb.TimeSeriesView(name="exploration", origin="/metrics/exploration"),
                    rrb.TimeSeriesView(name=f"cumulative regret ({unit})", origin="/metrics/cumulative_regret"),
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
    speed = "speed (m/s)" if unit == "m" else f"speed ({unit} per tick)"
    return rrb.Blueprint(
        rrb.Horizontal(
            _robot_view(focus),
            rrb.TimeSeriesView(name=speed, origin="/replay"),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="time", play_state="playing"),
        collapse_panels=True,
    )


class Recording:
    """One rerun recording of a crawler model, written to `path` (a .rrd file) as it goes.

    Args:
        path: the .rrd file to write.
        model: the MuJoCo model whose geometry and poses are recorded.
        recording_id: rerun recording id; resumed segments of one run share it so the viewer merges them.
        blueprint: the default layout for a robot position; stored with the start position, and again on
            `close` with the last recorded one, where the time cursor opens (training).
        timeline: "decision" (a sequence, for training) or "time" (seconds, for replays); the geometry is
            logged at its start, since rerun-loader-mjcf logs capsules at the current time, not as static.
    """

    def __init__(
        self,
        path: Path,
        model: mujoco.MjModel,
        recording_id: str,
        blueprint: Callable[[Sequence[float]], rrb.Blueprint],
        timeline: str = "decision",
    ) -> None:
        self.path = path
        self.stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        try:
            self.stream.save(path)
        except Exception as exc:  # rerun raises its own error types for I/O problems
            raise CrawlerError(f"cannot write the recording {path}: {exc}") from None
        self.model = model
        self._blueprint = blueprint
        self._torso = model.body("torso").id
        # Training recordings open at their last decision, so the camera goes where the robot ended up.
        self._focus_follows = timeline == "decision"
        self._tables: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]] = []
        self._scratch = mujoco.MjData(model)
        self._mjcf = MJCFLogger(model)
        self.stream.set_log_time_enabled(False)  # our own timelines say when; wall-clock time is noise here
        if timeline == "decision":
            self.stream.set_time("decision", sequence=0)
        else:
            self.stream.set_time("time", duration=0.0)
        self._mjcf.log_model(recording=self.stream)  # each file opens on its own, so each has the geometry
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        self._focus = data.xpos[self._torso].copy()
        self.stream.send_blueprint(blueprint(self._focus))

    # --- poses ---
    def _body_poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (T, nbody, 3) and rerun xyzw quaternions (T, nbody, 4) for joint positions."""
        positions = np.empty((len(qpos), self.model.nbody, 3))
        quaternions = np.empty((len(qpos), self.model.nbody, 4))
        data = self._scratch
        for i, row in enumerate(qpos):
            data.qpos[:] = row
            mujoco.mj_kinematics(self.model, data)
            positions[i] = data.xpos
            quaternions[i] = data.xquat[:, [1, 2, 3, 0]]  # MuJoCo wxyz -> rerun xyzw
        return positions, quaternions

    def send_poses(self, index: rr.TimeColumn, qpos: np.ndarray) -> None:
        """Body poses for joint positions `qpos` (T, nq) at the times in `index`."""
        positions, quaternions = self._body_poses(qpos)
        if self._focus_follows:
            self._focus = positions[-1, self._torso]
        for body in range(1, self.model.nbody):  # body 0 is the world
            rr.send_columns(
                self._mjcf.paths.body_path(self.model.body(body).name),
                indexes=[index],
                columns=rr.Transform3D.columns(translation=positions[:, body], quaternion=quaternions[:, body]),
                recording=self.stream,
            )

    def send_scalars(self, entity: str, index: rr.TimeColumn, values: np.ndarray) -> None:
        rr.send_columns(entity, indexes=[index], columns=rr.Scalars.columns(scalars=values), recording=self.stream)

    # --- training ---
    def log_decisions(self, first_decision: int, rewards: np.ndarray, qpos: np.ndarray) -> None:
        """Rewards of decisions first_decision+1 … first_decision+len(rewards), and the poses `recorded_poses`
        keeps, in one batch each."""
        if len(rewards) == 0:
            return
        decisions = np.arange(first_decision + 1, first_decision + 1 + len(rewards))
        self.send_scalars("metrics/reward", rr.TimeColumn("decision", sequence=decisions), rewards)
        kept = recorded_poses(decisions)
        if kept.any():
            self.send_poses(rr.TimeColumn("decision", sequence=decisions[kept]), qpos[kept])

    def log_evaluations(self, decisions: Sequence[int], series: dict[str, Sequence[float]]) -> None:
        """Evaluation-point series (greedy speed, exploration, cumulative reward and regret), in one batch."""
        if not decisions:
            return
        index = rr.TimeColumn("decision", sequence=np.asarray(decisions))
        for name, values in series.items():
            array = np.asarray(values, dtype=np.float64)
            if np.isfinite(array).any():
                self.send_scalars(f"metrics/{name}", index, array)

    def log_tables(
        self,
        decision: int,
        q_values: np.ndarray,
        visits: np.ndarray,
        policy: np.ndarray,
        shape: tuple[int, int],
        weights: np.ndarray | None = None,
    ) -> None:
        """Queue the Q-table (max over actions), visit counts and greedy action as arm x hand grids, and a
        feature agent's weights."""
        grids = (q_values.max(axis=1).reshape(shape), visits.sum(axis=1).reshape(shape), policy.reshape(shape))
        self._tables.append((decision, *grids, None if weights is None else np.array(weights)))

    def flush_tables(self) -> None:
        """Log the queued table snapshots (every fifth evaluation and the last: a few per run, never per decision)."""
        for decision, max_q, visits, policy, weights in self._tables:
            self.stream.set_time("decision", sequence=decision)
            if weights is not None:
                rr.log("tables/feature_weights", rr.BarChart(weights), recording=self.stream)
            for entity, grid, value_range in (
                ("tables/max_q", max_q, (float(max_q.min()), float(max_q.max()))),
                ("tables/visits", visits, (0.0, float(visits.max()))),
                ("tables/greedy_action", policy, (0.0, 3.0)),
            ):
                low, high = value_range
                tensor = rr.Tensor(
                    grid.astype(np.float32), dim_names=["arm", "hand"], value_range=(low, max(high, low + 1e-9))
                )
                rr.log(entity, tensor, recording=self.stream)
        self._tables.clear()

    # --- replay ---
    def log_replay(self, times: np.ndarray, qpos: np.ndarray, x_velocity: np.ndarray, mean_speed: np.ndarray) -> None:
        """A replayed gait at physics rate on the `time` timeline (seconds): poses, torso speed, mean speed (m/s)."""
        index = rr.TimeColumn("time", duration=times)
        self.send_poses(index, qpos)
        self.send_scalars("replay/torso_x_velocity", index, x_velocity)
        self.send_scalars("replay/mean_speed", index, mean_speed)

    def close(self) -> None:
        """Flush everything to the file and close it (complete .rrd with footer); a failed write (a full
        disk) is a `CrawlerError`, and what was flushed before stays readable."""
        try:
            self.flush_tables()
            if self._focus_follows:
                self.stream.send_blueprint(self._blueprint(self._focus))
            self.stream.flush()
            self.stream.disconnect()
        except RuntimeError as exc:  # rerun reports I/O failures of its file sink this way
            raise CrawlerError(f"cannot write the recording {self.path}: {str(exc).splitlines()[0]}") from None
