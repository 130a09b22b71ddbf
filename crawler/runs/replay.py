"""Replaying a run: its learned greedy gait, recorded at physics rate for the rerun viewer (and optionally as
a video).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from crawler.atomic import fresh_file
from crawler.envs import CrawlerRobot, EnvConfig, scene
from crawler.envs.actions import N_ACTIONS
from crawler.envs.gaits import measure_gait, whole_cycle_window
from crawler.errors import CrawlerError, first_line
from crawler.limits import check_allocation
from crawler.record import Recording, replay_blueprint
from crawler.runs.folder import RunFolder

if TYPE_CHECKING:
    from imageio.core.format import Format

VIDEO_FPS = 50  # video frames per simulated second (the recording itself has every physics step)
# Memory per replayed decision: ~90 physics steps, each a pose, two speeds and their rerun encoding (measured
# ~27 kB; rounded up).
REPLAY_BYTES_PER_DECISION = 32_000


@dataclass(frozen=True)
class ReplayResult:
    """What a replay did: decisions and physics frames recorded, the gait's speed over its whole loops after
    the warm-up, the files written."""

    decisions: int  # recorded: the warm-up from the middle state onto the loop, then whole loops
    frames: int
    speed: float  # metres (classic: pixels) per decision, over the whole loops
    speed_per_second: float  # metres per second (classic: pixels per tick, the same as per decision)
    recording: Path
    video: Path | None
    env_config: EnvConfig  # the robot replayed (its units: metres and seconds, or pixels and ticks)


def replay(
    folder: RunFolder,
    decisions: int,
    output: Path | None = None,
    video: Path | None = None,
    width: int = 480,
    height: int = 360,
    robot_changes: dict[str, Any] | None = None,
) -> ReplayResult:
    """Replay the checkpoint's greedy policy (`replay_policy`) into `output` (default RUN_DIR/replay.rrd)."""
    output = output or folder.path / "replay.rrd"
    _check_replay(decisions, output, video)
    run = folder.load_run()
    policy = run.greedy_policy()
    run.close()
    recording_id = f"replay-{folder.path.name}"
    changes = robot_changes
    return replay_policy(policy, run.config.env_config, recording_id, output, decisions, video, width, height, changes)


def replay_policy(
    policy: np.ndarray,
    env_config: EnvConfig,
    recording_id: str,
    output: Path,
    decisions: int,
    video: Path | None = None,
    width: int = 480,
    height: int = 360,
    robot_changes: dict[str, Any] | None = None,
) -> ReplayResult:
    """Run a greedy `policy` (an action per state) of `env_config`'s robot from the settled middle state onto its
    loop, then for whole loops covering at least `decisions` decisions, and record it; `robot_changes` (EnvConfig
    fields, e.g. friction_scale) replay it on a variant of the robot.

    A replay keeps every physics step in memory until it writes them (about `REPLAY_BYTES_PER_DECISION`), so
    its length is bounded by the memory budget; the output folder is checked before any simulating.
    """
    _check_replay(decisions, output, video)
    changed = dataclasses.replace(env_config, **(robot_changes or {}))
    env = changed.make(render_mode="rgb_array" if video else None, width=width, height=height)
    try:
        if policy.shape != (env.n_states,) or not np.isin(policy, np.arange(N_ACTIONS)).all():
            raise CrawlerError(
                f"the policy ({policy.size} states) is not one of this robot's ({env.n_states} states, an action "
                f"0–{N_ACTIONS - 1} each)"
            )
        warmup, measured = whole_cycle_window(env, policy, decisions)  # onto the loop, then whole loops
        check_allocation(
            f"a replay of {warmup + measured:,} decisions", (warmup + measured) * REPLAY_BYTES_PER_DECISION
        )
        return _replay(env, policy, decisions, output, video, recording_id, env_config.unit)
    finally:
        env.close()


def _check_replay(decisions: int, output: Path, video: Path | None) -> None:
    check_allocation(f"a replay of {decisions:,} decisions", decisions * REPLAY_BYTES_PER_DECISION)
    for path in (output, video):
        if path is not None and not path.parent.is_dir():
            raise CrawlerError(f"cannot write {path}: its folder {path.parent} does not exist")


def _replay(
    env: CrawlerRobot,
    policy: np.ndarray,
    decisions: int,
    output: Path,
    video: Path | None,
    recording_id: str,
    unit: str,
) -> ReplayResult:
    writer = _video_writer(video, VIDEO_FPS) if video else None
    video_frames = [0]
    frame_interval = 1.0 / VIDEO_FPS
    times: list[float] = []
    poses: list[np.ndarray] = []
    torso_x: list[float] = []
    x_velocity: list[float] = []
    next_frame_time = 0.0

    def on_frame(_: object) -> None:
        nonlocal next_frame_time
        now = env.sim_time()
        times.append(now)
        poses.append(env.pose())
        torso_x.append(env.body_x())
        x_velocity.append(env.body_x_velocity())
        if writer is not None and now >= next_frame_time - 1e-9:
            writer.append_data(env.render())
            video_frames[0] += 1
            next_frame_time += frame_interval

    start: list[float] = []

    def begin() -> None:  # the robot stands settled: its pose is the first frame
        nonlocal next_frame_time
        next_frame_time = env.sim_time()
        start.extend([env.body_x(), env.sim_time()])
        on_frame(None)
        env.frame_callback = on_frame

    try:
        measured = measure_gait(env, policy, decisions, on_reset=begin)
    except (OSError, RuntimeError) as exc:  # the video encoder died: a full disk, a closed pipe
        raise CrawlerError(f"cannot write the video {video}: {first_line(exc, limit=200)}") from None
    finally:
        env.frame_callback = None
        if writer is not None:
            _close_video(writer, video)  # type: ignore[arg-type]
    if video is not None:
        _check_video(video, video_frames[0])
    x_start, t_start = start
    t = np.asarray(times) - t_start
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_speed = np.where(t > 0, (np.asarray(torso_x) - x_start) / t, 0.0)
    blueprint = partial(replay_blueprint, unit=unit)
    scale = EnvConfig.of(env).shown_unit[1]
    recording = Recording(
        output,
        env.visual_model(),
        recording_id,
        blueprint,
        timeline="time",
        distance_scale=scale,
        floor_marks=scene.floor_marks(),
    )
    recording.log_replay(t, np.asarray(poses), np.asarray(x_velocity), mean_speed)
    recording.close()
    # The classic robot has no time (a move is a tick): its speed per tick is its speed per decision.
    distance = float(np.sum(measured.rewards))
    per_second = distance / measured.seconds if measured.seconds > 0 else measured.speed
    decisions_run = len(measured.states)
    return ReplayResult(decisions_run, len(times), measured.speed, per_second, output, video, EnvConfig.of(env))


def _close_video(writer: Format.Writer, path: Path) -> None:
    try:
        writer.close()
    except (OSError, RuntimeError, ValueError) as exc:
        raise CrawlerError(f"cannot write the video {path}: {first_line(exc, limit=200)}") from None


def _check_video(path: Path, frames: int) -> None:
    """Read the video back: a full disk can leave a file that looks written but holds fewer frames."""
    import imageio.v2 as imageio  # an optional dependency (the video extra): imported only for a video

    try:
        with imageio.get_reader(str(path)) as reader:
            found = reader.count_frames() if path.suffix.lower() == ".mp4" else len(reader)
    except (OSError, RuntimeError, ValueError, IndexError):
        raise CrawlerError(f"the video {path} is unreadable after writing; is the disk full?") from None
    if found != frames:
        raise CrawlerError(f"the video {path} holds {found} of its {frames} frames; is the disk full?")


def _video_writer(path: Path, fps: int) -> Format.Writer:
    try:
        import imageio.v2 as imageio  # an optional dependency (the video extra): imported only for a video
    except ImportError:
        raise CrawlerError("--video needs imageio with ffmpeg: from the checkout, pip install '.[video]'") from None
    if path.suffix.lower() not in (".mp4", ".gif"):
        raise CrawlerError(f"--video must name an .mp4 or .gif file, got {path}")
    fresh_file(path)  # ffmpeg opens the path itself: a planted symlink is replaced, not written through
    try:
        return imageio.get_writer(str(path), fps=fps, macro_block_size=1, ffmpeg_log_level="quiet")
    except (OSError, ValueError, RuntimeError) as exc:
        raise CrawlerError(f"cannot write the video {path}: {exc}") from None
