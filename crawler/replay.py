"""`crawler replay`: run a trained agent's greedy gait and record it at physics rate (and optionally as video)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crawler.env import CrawlerEnv
from crawler.errors import CrawlerError
from crawler.experiment import TrainingRun
from crawler.record import Recording, replay_blueprint
from crawler.run_folder import RunFolder

VIDEO_FPS = 50  # video frames per simulated second (the recording itself has every physics step)


@dataclass(frozen=True)
class ReplayResult:
    decisions: int
    frames: int
    speed: float  # metres per decision
    speed_per_second: float  # metres per second
    recording: Path
    video: Path | None


def replay(
    folder: RunFolder,
    decisions: int,
    output: Path | None = None,
    video: Path | None = None,
    width: int = 480,
    height: int = 360,
) -> ReplayResult:
    """Run the checkpoint's greedy policy for `decisions` from the settled middle state and record it."""
    run = TrainingRun.from_checkpoint(folder.checkpoint_file, folder.read_config())
    policy = run.agent.greedy_policy(run.env.action_masks)
    run.close()
    output = output or folder.path / "replay.rrd"
    env = run.config.env.make(render_mode="rgb_array" if video else None, width=width, height=height)
    try:
        return _replay(env, policy, decisions, output, video, f"replay-{folder.path.name}")
    finally:
        env.close()


def _replay(
    env: CrawlerEnv, policy: np.ndarray, decisions: int, output: Path, video: Path | None, recording_id: str
) -> ReplayResult:
    writer = _video_writer(video, VIDEO_FPS) if video else None
    next_frame_time = [float(env.physics.data.time)]
    times: list[float] = []
    qpos: list[np.ndarray] = []
    torso_x: list[float] = []
    x_velocity: list[float] = []

    def on_frame(data: Any) -> None:
        times.append(float(data.time))
        qpos.append(data.qpos.copy())
        torso_x.append(env.physics.torso_x())
        x_velocity.append(env.physics.torso_x_velocity())
        if writer is not None and data.time >= next_frame_time[0] - 1e-9:
            writer.append_data(env.render())
            next_frame_time[0] += 1.0 / VIDEO_FPS

    state, info = env.reset()
    next_frame_time[0] = float(env.physics.data.time)
    x_start, t_start = info["x_position"], float(env.physics.data.time)
    on_frame(env.physics.data)
    env.frame_callback = on_frame
    try:
        for _ in range(decisions):
            state, _, _, _, info = env.step(int(policy[state]))
    finally:
        env.frame_callback = None
        if writer is not None:
            writer.close()
    distance = info["x_position"] - x_start
    seconds = float(env.physics.data.time) - t_start
    t = np.asarray(times) - t_start
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_speed = np.where(t > 0, (np.asarray(torso_x) - x_start) / t, 0.0)
    recording = Recording(output, env.physics.model, recording_id, replay_blueprint, timeline="time")
    recording.log_replay(t, np.asarray(qpos), np.asarray(x_velocity), mean_speed)
    recording.close()
    return ReplayResult(decisions, len(times), distance / decisions, distance / seconds, output, video)


def _video_writer(path: Path, fps: int) -> Any:
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise CrawlerError("--video needs imageio with ffmpeg: from the checkout, pip install '.[video]'") from None
    if path.suffix.lower() not in (".mp4", ".gif"):
        raise CrawlerError(f"--video must name an .mp4 or .gif file, got {path}")
    try:
        return imageio.get_writer(str(path), fps=fps, macro_block_size=1)
    except (OSError, ValueError, RuntimeError) as exc:
        raise CrawlerError(f"cannot write the video {path}: {exc}") from None
