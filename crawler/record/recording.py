"""A rerun recording of a crawler model, written to a .rrd file (and streamed to a live view): training runs
and gait replays.

Geometry comes from the MJCF once (static, via rerun-loader-mjcf); body poses, scalar series and tables are
sent in batches with `send_columns`, never one `log` call per decision.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun_loader_mjcf import MJCFLogger

from crawler.atomic import fresh_file
from crawler.errors import CrawlerError, first_line
from crawler.record.live import LiveView
from crawler.record.tables import log_action_classes, log_tables, table_grids

APPLICATION_ID = "crawler"
# A training recording holds the pose of every decision of the first POSES_IN_FULL, then of the last
# POSE_WINDOW of every POSE_PERIOD decisions (the gait as it was then): a long run's file grows by 10 %
# of the poses, and rewards are kept for every decision.
POSES_IN_FULL, POSE_PERIOD, POSE_WINDOW = 10_000, 10_000, 1_000


def recorded_poses(decisions: np.ndarray) -> np.ndarray:
    """Which of the (1-based) `decisions` a training recording keeps the pose of."""
    return (decisions <= POSES_IN_FULL) | ((decisions - 1) % POSE_PERIOD >= POSE_PERIOD - POSE_WINDOW)


DISTANCE_SERIES = ("greedy_speed", "cumulative_reward")  # the regret stays in the robot's unit (m or px)
PATH_POINTS = 400  # most points of a torso path row: its rows grow with the run, so they are thinned
PATH_ROWS_PER_SECOND = 25  # a replay's torso path gets a row per 1/25 s, not per physics step
# The hand tip counts as touching the floor within 3 mm of it (the tip's capsule end resting on the plane).
CONTACT_MARGIN = 0.003
# A complete .rrd file ends with rerun's footer: this magic and a 4-byte version (rerun 0.41's RRF2 format).
# A file that does not was cut short (a full disk) after rerun's writer thread stopped, which rerun only logs.
RRD_FOOTER_MAGIC = b"RRF2FOOT"
FLUSH_SECONDS = 300  # the most `close` waits for rerun's writer: a full disk makes an unbounded flush wait forever


def thinned(count: int, most: int) -> np.ndarray:
    """Indices of at most `most` of `count` items, evenly spread, the last always kept."""
    if count <= most:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, most).round().astype(np.int64))


class Recording:
    """One rerun recording of a crawler model, written to `path` (a .rrd file) as it goes.

    Args:
        path: the .rrd file to write.
        model: the MuJoCo model whose geometry and poses are recorded (the robot in its scenery).
        recording_id: rerun recording id; resumed segments of one run share it so the viewer merges them.
        blueprint: the default layout for a robot position; stored with the start position, and again on
            `close` with the last recorded one, where the time cursor opens (training).
        timeline: "decision" (a sequence, for training) or "time" (seconds, for replays); the geometry is
            logged at its start, since rerun-loader-mjcf logs capsules at the current time, not as static.
        distance_scale: factor from the robot's distances (m or px) to the recorded ones (mm or px): rewards,
            speeds, distance travelled and Q-values.
        live: also stream to a viewer while writing (`LiveView`); the file gets exactly the same data.
        floor_marks: strokes drawn on the floor (n, 2, 3: their ends), the distance marks and their numbers.
    """

    def __init__(
        self,
        path: Path,
        model: mujoco.MjModel,
        recording_id: str,
        blueprint: Callable[[Sequence[float]], rrb.Blueprint],
        timeline: str = "decision",
        distance_scale: float = 1.0,
        live: LiveView | None = None,
        floor_marks: np.ndarray | None = None,
    ) -> None:
        self.path = path
        self.stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        fresh_file(path)  # rerun opens the path itself: a planted symlink must be replaced, not written through
        try:
            if live is None:
                self.stream.save(path)
            else:
                self.stream.set_sinks(rr.FileSink(str(path)), *_live_sinks(live))
        except Exception as exc:  # rerun raises its own error types for I/O problems
            raise CrawlerError(f"cannot write the recording {path}: {first_line(exc)}") from None
        if live is not None and live.kind == "web":
            rr.serve_web_viewer(web_port=live.web_port, open_browser=False, connect_to=live.grpc_url)
        self.model = model
        self.distance_scale = distance_scale
        self._blueprint = blueprint
        self._torso = model.body("torso").id
        self._hand = model.geom("hand").id
        # Training recordings open at their last decision, so the camera goes where the robot ended up.
        self._focus_follows = timeline == "decision"
        self._timeline = timeline
        self._tables: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]] = []
        self._path: list[np.ndarray] = []  # the torso's recorded positions, for its growing path
        self._scratch = mujoco.MjData(model)
        self._mjcf = MJCFLogger(model)
        self.stream.set_log_time_enabled(False)  # our own timelines say when; wall-clock time is noise here
        if timeline == "decision":
            self.stream.set_time("decision", sequence=0)
        else:
            self.stream.set_time("time", duration=0.0)
        self._mjcf.log_model(recording=self.stream)  # each file opens on its own, so each has the geometry
        self._log_scene(floor_marks)
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        self._focus = data.xpos[self._torso].copy()
        self.stream.send_blueprint(blueprint(self._focus))

    def _log_scene(self, floor_marks: np.ndarray | None) -> None:
        """The floor's marks, and the greedy action's classes."""
        if floor_marks is not None and len(floor_marks):
            rr.log(
                "scene/distance_marks",
                rr.LineStrips3D(floor_marks, colors=[25, 25, 25], radii=0.002),
                static=True,
                recording=self.stream,
            )
        log_action_classes(self.stream)

    # --- poses ---
    def _body_poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World positions (T, nbody, 3) and rerun xyzw quaternions (T, nbody, 4) for joint positions, and the
        hand tip's positions (T, 3)."""
        positions = np.empty((len(qpos), self.model.nbody, 3))
        quaternions = np.empty((len(qpos), self.model.nbody, 4))
        tips = np.empty((len(qpos), 3))
        data, hand = self._scratch, self._hand
        # The hand is a capsule along its geom z axis: its tip's end-cap centre is half its length out.
        half_length = self.model.geom_size[hand, 1]
        for i, row in enumerate(qpos):
            data.qpos[:] = row
            mujoco.mj_kinematics(self.model, data)
            positions[i] = data.xpos
            quaternions[i] = data.xquat[:, [1, 2, 3, 0]]  # MuJoCo wxyz -> rerun xyzw
            tips[i] = data.geom_xpos[hand] + data.geom_xmat[hand, [2, 5, 8]] * half_length
        return positions, quaternions, tips

    def _index(self, times: np.ndarray) -> rr.TimeColumn:
        if self._timeline == "decision":
            return rr.TimeColumn("decision", sequence=np.asarray(times, dtype=np.int64))
        return rr.TimeColumn("time", duration=np.asarray(times, dtype=np.float64))

    def send_poses(self, times: np.ndarray, qpos: np.ndarray, path_rows: np.ndarray | None = None) -> None:
        """Body poses for joint positions `qpos` (T, nq) at `times` (decisions, or seconds for a replay), the
        hand tip where it touches the floor, and the torso's path so far at the rows `path_rows` of this batch
        (default: its last)."""
        positions, quaternions, tips = self._body_poses(qpos)
        index = self._index(times)
        if self._focus_follows:
            self._focus = positions[-1, self._torso]
        for body in range(1, self.model.nbody):  # body 0 is the world
            rr.send_columns(
                self._mjcf.paths.body_path(self.model.body(body).name),
                indexes=[index],
                columns=rr.Transform3D.columns(translation=positions[:, body], quaternion=quaternions[:, body]),
                recording=self.stream,
            )
        touching = tips[:, 2] < self.model.geom_size[self._hand, 0] + CONTACT_MARGIN
        rr.send_columns(
            "scene/hand_contact",
            indexes=[index],
            columns=rr.Points3D.columns(
                positions=tips[touching], colors=np.tile([220, 30, 30], (int(touching.sum()), 1)), radii=0.012
            ).partition(touching.astype(np.int64)),
            recording=self.stream,
        )
        rows = np.array([len(qpos) - 1]) if path_rows is None else np.asarray(path_rows)
        self._send_path(np.asarray(times)[rows], positions[:, self._torso], rows)

    def _send_path(self, times: np.ndarray, torso: np.ndarray, rows: np.ndarray) -> None:
        """The torso's path as a line strip that grows over the timeline: at each of `times`, the whole path up
        to the batch's row in `rows`, thinned to PATH_POINTS."""
        first = len(self._path)
        self._path.extend(torso)
        path = np.asarray(self._path)
        strips = [path[thinned(first + row + 1, PATH_POINTS)] for row in rows]
        rr.send_columns(
            "scene/torso_path",
            indexes=[self._index(times)],
            columns=rr.LineStrips3D.columns(strips=strips, colors=np.tile([40, 40, 160], (len(strips), 1))).partition(
                np.ones(len(strips), dtype=np.int64)
            ),
            recording=self.stream,
        )
        if len(self._path) > 4 * PATH_POINTS:  # bounded memory: the thinned path is all that is drawn
            self._path = list(path[thinned(len(path), 2 * PATH_POINTS)])

    def send_scalars(self, entity: str, times: np.ndarray, values: np.ndarray) -> None:
        rr.send_columns(
            entity, indexes=[self._index(times)], columns=rr.Scalars.columns(scalars=values), recording=self.stream
        )

    # --- training ---
    def log_decisions(self, first_decision: int, rewards: np.ndarray, qpos: np.ndarray) -> None:
        """Rewards of decisions first_decision+1 … first_decision+len(rewards), and the poses `recorded_poses`
        keeps, in one batch each."""
        if len(rewards) == 0:
            return
        decisions = np.arange(first_decision + 1, first_decision + 1 + len(rewards))
        self.send_scalars("metrics/reward", decisions, np.asarray(rewards) * self.distance_scale)
        kept = recorded_poses(decisions)
        if kept.any():
            self.send_poses(decisions[kept], qpos[kept])

    def log_evaluations(self, decisions: Sequence[int], series: dict[str, Sequence[float]]) -> None:
        """Evaluation-point series (greedy speed, exploration, cumulative reward and regret), in one batch;
        the distances among them (`DISTANCE_SERIES`) in the recorded unit."""
        if not decisions:
            return
        for name, values in series.items():
            array = np.asarray(values, dtype=np.float64)
            if name in DISTANCE_SERIES:
                array = array * self.distance_scale
            if np.isfinite(array).any():
                self.send_scalars(f"metrics/{name}", np.asarray(decisions), array)

    def log_tables(
        self,
        decision: int,
        q_values: np.ndarray,
        visits: np.ndarray,
        policy: np.ndarray,
        legal: np.ndarray,
        shape: tuple[int, int],
        weights: np.ndarray | None = None,
    ) -> None:
        """Queue the Q-table (max over the `legal` actions, an int mask like `q_values`), visit counts and greedy
        action as arm x hand grids, and a feature agent's weights."""
        grids = table_grids(q_values, visits, policy, legal, shape, self.distance_scale)
        self._tables.append((decision, *grids, None if weights is None else np.array(weights)))

    def flush_tables(self) -> None:
        """Log the queued table snapshots (every fifth evaluation and the last: a few per run, never per decision)."""
        for decision, max_q, visits, policy, weights in self._tables:
            self.stream.set_time("decision", sequence=decision)
            log_tables(self.stream, max_q, visits, policy, weights)
        self._tables.clear()

    # --- replay ---
    def log_replay(self, times: np.ndarray, qpos: np.ndarray, x_velocity: np.ndarray, mean_speed: np.ndarray) -> None:
        """A replayed gait at physics rate on the `time` timeline (seconds): poses, the torso's growing path (at
        PATH_ROWS_PER_SECOND), torso speed and mean speed (distance per second, in the recorded unit)."""
        step = max(1.0 / PATH_ROWS_PER_SECOND, float(times[-1]) / 1000) if len(times) else 1.0
        path_rows = np.unique(
            np.searchsorted(times, np.arange(0.0, float(times[-1]) + step, step)).clip(0, len(times) - 1)
        )
        self.send_poses(times, qpos, path_rows)
        self.send_scalars("replay/torso_x_velocity", times, x_velocity * self.distance_scale)
        self.send_scalars("replay/mean_speed", times, mean_speed * self.distance_scale)

    def close(self) -> None:
        """Flush everything to the file and close it (complete .rrd with footer); a failed write (a full
        disk) is a `CrawlerError`, and what was flushed before stays readable."""
        try:
            self.flush_tables()
            if self._focus_follows:
                self.stream.send_blueprint(self._blueprint(self._focus))
            self.stream.flush(timeout_sec=FLUSH_SECONDS)
            self.stream.disconnect()
        except RuntimeError as exc:  # rerun reports I/O failures of its file sink this way
            raise CrawlerError(f"cannot write the recording {self.path}: {first_line(exc)}") from None
        if not _ends_with_footer(self.path):
            raise CrawlerError(
                f"the recording {self.path} was cut short (is the disk full?): it lacks rerun's end of file; "
                "what was written before stays readable"
            )


def _ends_with_footer(path: Path) -> bool:
    try:
        with open(path, "rb") as handle:
            handle.seek(max(0, path.stat().st_size - 12))
            return handle.read(12)[:8] == RRD_FOOTER_MAGIC
    except OSError:
        return False


def _live_sinks(live: LiveView) -> list[rr.GrpcSink | rr.GrpcServerSink]:
    if live.kind == "spawn":
        rr.spawn(port=live.grpc_port, connect=False, hide_welcome_screen=True)
        return [rr.GrpcSink(live.grpc_url)]
    return [rr.GrpcServerSink(bind_ip="127.0.0.1", port=live.grpc_port)]
