"""All rerun calls of the project: training recordings and gait replays.

Geometry comes from the MJCF once (static, via rerun-loader-mjcf); body poses, scalar series and tables are
sent in batches with `send_columns`, never one `log` call per decision.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun_loader_mjcf import MJCFLogger

from crawler.errors import CrawlerError

APPLICATION_ID = "crawler"
SCALARS = ("reward", "greedy_speed", "exploration", "cumulative_reward", "cumulative_regret")


def training_blueprint() -> rrb.Blueprint:
    """3-D view of the robot beside the learning curves, with the tables underneath."""
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial3DView(name="crawler", origin="/", contents=["/visual_geometries/**", "/bodies/**"]),
                rrb.Vertical(
                    rrb.TimeSeriesView(name="reward (m per decision)", origin="/metrics/reward"),
                    rrb.TimeSeriesView(name="greedy speed (m per decision)", origin="/metrics/greedy_speed"),
                    rrb.TimeSeriesView(name="exploration", origin="/metrics/exploration"),
                    rrb.TimeSeriesView(name="cumulative regret (m)", origin="/metrics/cumulative_regret"),
                ),
            ),
            rrb.Horizontal(
                rrb.TensorView(name="max Q (arm x hand)", origin="/tables/max_q"),
                rrb.TensorView(name="visits (arm x hand)", origin="/tables/visits"),
                rrb.TensorView(name="greedy action (arm x hand)", origin="/tables/greedy_action"),
            ),
            row_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def replay_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="crawler", origin="/", contents=["/visual_geometries/**", "/bodies/**"]),
            rrb.TimeSeriesView(name="speed", origin="/replay"),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class Recording:
    """One rerun recording of a crawler model, written to `path` (a .rrd file) as it goes.

    Args:
        path: the .rrd file to write.
        model: the MuJoCo model whose geometry and poses are recorded.
        recording_id: rerun recording id; resumed segments of one run share it so the viewer merges them.
        blueprint: the default layout stored in the file.
        timeline: "decision" (a sequence, for training) or "time" (seconds, for replays); the geometry is
            logged at its start, since rerun-loader-mjcf logs capsules at the current time, not as static.
    """

    def __init__(
        self,
        path: Path,
        model: mujoco.MjModel,
        recording_id: str,
        blueprint: rrb.Blueprint,
        timeline: str = "decision",
    ) -> None:
        self.path = path
        self.stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        try:
            self.stream.save(path, default_blueprint=blueprint)
        except Exception as exc:  # rerun raises its own error types for I/O problems
            raise CrawlerError(f"cannot write the recording {path}: {exc}") from None
        self.model = model
        self._scratch = mujoco.MjData(model)
        self._mjcf = MJCFLogger(model)
        self.stream.set_log_time_enabled(False)  # our own timelines say when; wall-clock time is noise here
        if timeline == "decision":
            self.stream.set_time("decision", sequence=0)
        else:
            self.stream.set_time("time", duration=0.0)
        self._mjcf.log_model(recording=self.stream)  # each file opens on its own, so each has the geometry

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
        """Rewards and poses of decisions first_decision+1 … first_decision+len(rewards), in one batch."""
        if len(rewards) == 0:
            return
        index = rr.TimeColumn("decision", sequence=np.arange(first_decision + 1, first_decision + 1 + len(rewards)))
        self.send_scalars("metrics/reward", index, rewards)
        self.send_poses(index, qpos)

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
        self, decision: int, q_values: np.ndarray, visits: np.ndarray, policy: np.ndarray, shape: tuple[int, int]
    ) -> None:
        """Q-table (max over actions), visit counts and greedy action as arm x hand grids."""
        self.stream.set_time("decision", sequence=decision)
        rr.log(
            "tables/max_q",
            rr.Tensor(q_values.max(axis=1).reshape(shape), dim_names=["arm", "hand"]),
            recording=self.stream,
        )
        rr.log(
            "tables/visits",
            rr.Tensor(visits.sum(axis=1).reshape(shape), dim_names=["arm", "hand"]),
            recording=self.stream,
        )
        rr.log(
            "tables/greedy_action", rr.Tensor(policy.reshape(shape), dim_names=["arm", "hand"]), recording=self.stream
        )

    # --- replay ---
    def log_replay(self, times: np.ndarray, qpos: np.ndarray, x_velocity: np.ndarray, mean_speed: np.ndarray) -> None:
        """A replayed gait at physics rate on the `time` timeline (seconds): poses, torso speed, mean speed (m/s)."""
        index = rr.TimeColumn("time", duration=times)
        self.send_poses(index, qpos)
        self.send_scalars("replay/torso_x_velocity", index, x_velocity)
        self.send_scalars("replay/mean_speed", index, mean_speed)

    def close(self) -> None:
        """Flush everything to the file and close it (complete .rrd with footer)."""
        self.stream.flush()
        self.stream.disconnect()
