"""`crawler transfer` and its study: a gait on friction × mass variants, measured exactly as it runs there,
against each variant's optimum, and loud when a gait beats that optimum."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from crawler.cli import main
from crawler.envs import EnvConfig
from crawler.envs.actions import ARM_UP
from crawler.envs.gaits import Gait, handwritten_gait, policy_gait, steady_speed
from crawler.errors import CrawlerError
from crawler.oracle import solve_oracle
from crawler.runs import RunConfig, load_run, start_session
from crawler.studies.transfer import transfer_table, variant_config
from crawler.studies.transfer_reports import (
    ABOVE_MARK,
    above_yardstick_lines,
    transfer_figure,
    transfer_markdown,
    transfer_rich_table,
)

SMALL_ENV = EnvConfig(arm_buckets=5, hand_buckets=7)
FRICTIONS, MASSES = (0.75, 1.25), (1.5,)


@pytest.fixture(scope="module")
def hand_gait() -> tuple[Gait, dict[tuple[float, float], float]]:
    """The hand-written gait of the small grid, and its speed on each variant measured directly."""
    env = SMALL_ENV.make()
    start, actions = handwritten_gait(env)
    env.close()
    gait = Gait(start, tuple(actions))
    speeds = {}
    for friction_scale in FRICTIONS:
        for mass_scale in MASSES:
            robot = dataclasses.replace(SMALL_ENV, friction_scale=friction_scale, mass_scale=mass_scale).make()
            speeds[friction_scale, mass_scale] = steady_speed(robot, gait)
            robot.close()
    return gait, speeds


def test_the_table_of_the_hand_written_gait_is_its_speed_measured_on_each_variant(hand_gait: tuple) -> None:
    gait, speeds = hand_gait
    yardsticks = {key: 1.1 * speed for key, speed in speeds.items()}
    asked: list[EnvConfig] = []

    def yardstick_of(env: EnvConfig) -> float:
        asked.append(env)
        return yardsticks[env.friction_scale, env.mass_scale]

    table = transfer_table("hand", SMALL_ENV, gait, FRICTIONS, MASSES, yardstick_of=yardstick_of)
    assert asked == [variant_config(SMALL_ENV, f, m) for f in FRICTIONS for m in MASSES]
    assert len(set(speeds.values())) == 2  # the variants differ, so the table could be wrong
    for (friction_scale, mass_scale), speed in speeds.items():
        cell = table.cell(friction_scale, mass_scale)
        assert cell.gait == gait and cell.gait_speed == speed  # deterministic physics: exactly equal
        assert cell.yardstick == yardsticks[friction_scale, mass_scale]
        assert cell.fraction == speed / cell.yardstick and not cell.above_yardstick
    assert table.fractions().shape == (2, 1)
    assert above_yardstick_lines([table]) == [] and ABOVE_MARK not in transfer_markdown([table])
    assert "91 %" in transfer_markdown([table])  # 1 / 1.1


def test_a_policy_is_transferred_as_the_loop_it_settles_into(hand_gait: tuple) -> None:
    gait, speeds = hand_gait
    env = SMALL_ENV.make()
    policy = np.full(env.n_states, ARM_UP)  # from the middle state (2, 3), arm up reaches the gait at (3, 3)
    for (arm, hand), action in zip(gait.buckets(), gait.actions, strict=True):
        policy[env.state_index(arm, hand)] = action
    assert policy_gait(env, policy) == gait
    env.close()
    table = transfer_table("policy", SMALL_ENV, policy, FRICTIONS, MASSES, yardstick_of=lambda _: 0.02)
    assert [cell.gait_speed for cell in table.cells] == [speeds[f, m] for f in FRICTIONS for m in MASSES]


def test_a_yardstick_below_the_gait_is_flagged_in_table_figure_and_warning(hand_gait: tuple) -> None:
    gait, speeds = hand_gait
    low = (FRICTIONS[1], MASSES[0])

    def yardstick_of(env: EnvConfig) -> float:
        speed = speeds[env.friction_scale, env.mass_scale]
        return 0.5 * speed if (env.friction_scale, env.mass_scale) == low else speed  # the exact speed: no flag

    table = transfer_table("hand", SMALL_ENV, gait, FRICTIONS, MASSES, yardstick_of=yardstick_of)
    assert [cell.above_yardstick for cell in table.cells] == [False, True]
    markdown = transfer_markdown([table])
    assert f"| × 1.25 | 200 % {ABOVE_MARK} |" in markdown and "| × 0.75 | 100 % |" in markdown
    [line] = above_yardstick_lines([table])
    assert "1 of 2 variants" in line and "friction × 1.25, mass × 1.5" in line and f"**Warning: {line}**" in markdown
    figure = transfer_figure([table])
    assert "WARNING" in figure._suptitle.get_text() and "WARNING" in figure.axes[0].get_title()
    assert transfer_rich_table([table]).caption is not None


@pytest.mark.parametrize(
    ("frictions", "masses", "needle"),
    [((), (1.0,), "at least one friction"), ((1.0,), (0.0,), "positive"), ((1.0, 1.0), (1.0,), "distinct")],
)
def test_bad_grids_are_refused(hand_gait: tuple, frictions: tuple, masses: tuple, needle: str) -> None:
    with pytest.raises(CrawlerError, match=needle):
        transfer_table("hand", SMALL_ENV, hand_gait[0], frictions, masses, yardstick_of=lambda _: 0.01)


def test_the_classic_robot_has_no_variants(hand_gait: tuple) -> None:
    classic = EnvConfig(robot="classic", arm_buckets=5, hand_buckets=7)
    with pytest.raises(CrawlerError, match="classic robot"):
        transfer_table("hand", classic, hand_gait[0], (1.0,), (1.0,), yardstick_of=lambda _: 0.01)


@pytest.mark.slow
def test_transfer_command_compares_two_runs_against_the_oracle_on_each_variant(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    # Two small runs (nominal, randomised) and two variants: two oracle solves of the 5 × 7 grid (~20 s each).
    runs = {}
    for name, randomise in (("nominal", {}), ("random", {"randomise_friction": (0.5, 1.5)})):
        config = RunConfig(agent="rmax", decisions=300, seed=1, eval_interval=100, env_config=SMALL_ENV, **randomise)
        runs[name] = start_session(config, tmp_path / name, record=False).folder.path
    output = tmp_path / "out"
    code = main(
        ["transfer", *map(str, runs.values()), "--friction", "0.75,1", "--mass", "1", "--output-dir", str(output)]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    with open(output / "transfer.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [(row["run"], row["friction_scale"]) for row in rows] == [
        ("nominal", "0.75"), ("nominal", "1.0"), ("random", "0.75"), ("random", "1.0")
    ]  # fmt: skip
    for name, path in runs.items():
        run = load_run(path)
        policy = run.greedy_policy()
        run.close()
        for row in (row for row in rows if row["run"] == name):
            variant = variant_config(SMALL_ENV, float(row["friction_scale"]), 1.0)
            robot = variant.make()
            speed = steady_speed(robot, policy_gait(robot, policy))
            robot.close()
            yardstick = solve_oracle(variant).yardstick  # cached by the command
            assert float(row["gait_m_per_decision"]) == speed and float(row["yardstick_m_per_decision"]) == yardstick
            assert float(row["fraction_of_optimal"]) == speed / yardstick
            assert int(row["above_yardstick"]) == (speed > yardstick + 1e-9)
    markdown = (output / "transfer.md").read_text()
    assert "| friction \\ mass | × 1 |" in markdown and "`nominal` / `random`" in markdown
    assert "randomised (friction × U[0.5, 1.5]" in markdown
    assert (output / "transfer.png").read_bytes()[:4] == b"\x89PNG"
    assert "% of each variant's optimum" in out
    above = sum(int(row["above_yardstick"]) for row in rows)
    assert err.count("warning: ") == len({row["run"] for row in rows if row["above_yardstick"] == "1"})
    assert (output / "above_yardstick.json").exists() == (above > 0)
    # replay takes the same variants: the gait on friction × 0.75 is not the gait on the run's own robot.
    speeds = []
    for variant in ([], ["--friction-scale", "0.75"]):
        recording = tmp_path / f"replay{len(variant)}.rrd"
        assert main(["replay", str(runs["nominal"]), "--decisions", "30", "--output", str(recording), *variant]) == 0
        speeds.append(next(line for line in capsys.readouterr().out.splitlines() if line.startswith("replayed")))
    assert speeds[0] != speeds[1]


@pytest.mark.slow
def test_transfer_of_a_study_shows_each_configuration_as_the_median_over_its_seeds(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    study = tmp_path / "study"
    args = ["compare", "--agents", "qlearning", "--seeds", "3", "--decisions", "300", "--jobs", "1"]
    assert main([*args, "--arm-buckets", "5", "--hand-buckets", "7", "--output-dir", str(study)]) == 0
    output = tmp_path / "out"
    code = main(["transfer", str(study), "--friction", "0.75,1", "--mass", "1", "--output-dir", str(output)])
    assert code == 0, capsys.readouterr().err
    with open(output / "transfer.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert sorted({row["run"] for row in rows}) == ["study seed 0", "study seed 1", "study seed 2"]
    markdown = (output / "transfer.md").read_text()
    assert "`study, median of 3 seeds`: the median over 3 seeds (0–2) of qlearning" in markdown
    for friction in ("0.75", "1.0"):
        fractions = sorted(float(row["fraction_of_optimal"]) for row in rows if row["friction_scale"] == friction)
        shown = f"| × {float(friction):g} | {round(100 * fractions[1])} % |"  # the middle one of three seeds
        assert shown in markdown, markdown
