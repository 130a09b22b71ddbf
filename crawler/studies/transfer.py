"""How a learned gait transfers to other robots, the study behind `crawler transfer`: a greedy policy's gait (or
any `Gait`) run on a grid of friction × mass variants of its robot, each measured against its own optimum (the
oracle's yardstick of that variant). `transfer_reports` writes the tables out.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from crawler.envs import EnvConfig
from crawler.envs.gaits import Gait, beats_yardstick, policy_gait, steady_speed
from crawler.errors import CrawlerError
from crawler.oracle import yardstick

# The default grid: 20 variants, each an oracle solve (15-30 s on the default grid, cached) the first time.
DEFAULT_FRICTIONS = (0.5, 0.75, 1.0, 1.25, 1.5)
DEFAULT_MASSES = (0.5, 1.0, 1.5, 2.0)
MAX_VARIANTS = 400  # each variant costs an oracle solve; more is no table anyone reads

YardstickOf = Callable[[EnvConfig], float]
CellCallback = Callable[["TransferCell", int, int], None]


@dataclass(frozen=True)
class TransferCell:
    """One variant: its scales, its optimum and what the transferred gait does there.

    Attributes:
        friction_scale: the variant's friction scale (absolute: 1 = the model file's coefficients).
        mass_scale: the variant's mass scale (absolute: 1 = the model file's masses and inertias).
        yardstick: the variant's optimal speed (m/decision, the oracle's steady-window speed).
        gait: the gait run there (a policy's loop from the middle state, in canonical rotation).
        gait_speed: its speed over the same steady window (m/decision).
    """

    friction_scale: float
    mass_scale: float
    yardstick: float
    gait: Gait
    gait_speed: float

    @property
    def fraction(self) -> float:
        """Speed as a fraction of the variant's optimum (NaN if the optimum does not move forward)."""
        return self.gait_speed / self.yardstick if self.yardstick > 0 else float("nan")

    @property
    def above_yardstick(self) -> bool:
        """The gait beats the variant's yardstick: the oracle missed it, so the fraction is too high."""
        return beats_yardstick(self.gait_speed, self.yardstick)


@dataclass
class TransferTable:
    """What one policy or gait does on every variant.

    Attributes:
        label: what was transferred (a run folder's name, "hand-written gait").
        description: how it was made (agent, decisions, seed, randomisation), for the tables' notes.
        env_config: the robot it came from; each variant is it with both scales replaced.
        frictions: the friction scales of the grid's rows.
        masses: the mass scales of the grid's columns.
        cells: one per variant, row by row (friction-major).
    """

    label: str
    description: str
    env_config: EnvConfig
    frictions: tuple[float, ...]
    masses: tuple[float, ...]
    cells: list[TransferCell]

    def cell(self, friction_scale: float, mass_scale: float) -> TransferCell:
        row, column = self.frictions.index(friction_scale), self.masses.index(mass_scale)
        return self.cells[row * len(self.masses) + column]

    def fractions(self) -> np.ndarray:
        """(len(frictions), len(masses)) fractions of each variant's optimum."""
        return np.array([cell.fraction for cell in self.cells]).reshape(len(self.frictions), len(self.masses))

    @property
    def above_yardstick(self) -> list[TransferCell]:
        return [cell for cell in self.cells if cell.above_yardstick]


def check_scales(name: str, values: Sequence[float]) -> tuple[float, ...]:
    """`values` as a tuple of distinct positive finite numbers, or a `CrawlerError` naming `name`."""
    scales = tuple(values)
    if not scales:
        raise CrawlerError(f"give at least one {name} scale")
    for value in scales:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
            raise CrawlerError(f"{name} scales must be positive numbers, got {value!r}")
    if len(set(scales)) != len(scales):
        raise CrawlerError(f"{name} scales must be distinct, got {', '.join(f'{v:g}' for v in scales)}")
    return tuple(float(value) for value in scales)


def variant_config(env_config: EnvConfig, friction_scale: float, mass_scale: float) -> EnvConfig:
    """`env_config` with its friction and mass scales replaced by these (absolute, not multiplied)."""
    return dataclasses.replace(env_config, friction_scale=friction_scale, mass_scale=mass_scale)


def check_grid(
    env_config: EnvConfig, frictions: Sequence[float], masses: Sequence[float]
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The grid's scales, checked, for a robot that has friction and mass; else a `CrawlerError`."""
    if env_config.check_robot() != "physics":
        raise CrawlerError(f"transfer varies friction and mass: the {env_config.robot} robot has neither")
    frictions, masses = check_scales("friction", frictions), check_scales("mass", masses)
    if len(frictions) * len(masses) > MAX_VARIANTS:
        raise CrawlerError(
            f"{len(frictions)} × {len(masses)} variants is more than {MAX_VARIANTS}; each needs an oracle solve"
        )
    return frictions, masses


def transfer_table(
    label: str,
    env_config: EnvConfig,
    walker: np.ndarray | Gait,
    frictions: Sequence[float] = DEFAULT_FRICTIONS,
    masses: Sequence[float] = DEFAULT_MASSES,
    *,
    description: str = "",
    yardstick_of: YardstickOf = yardstick,
    on_cell: CellCallback | None = None,
) -> TransferTable:
    """Run `walker` on every friction × mass variant of `env_config` and measure it against that variant's optimum.

    Args:
        label: what is transferred, for the tables.
        env_config: the robot `walker` belongs to; each variant is it with both scales replaced.
        walker: a greedy policy (one action per state), whose loop from the middle state is derived on each
            variant, or a `Gait` run as it is.
        frictions: the grid's friction scales (rows).
        masses: the grid's mass scales (columns).
        description: how `walker` was made, for the tables' notes.
        yardstick_of: a variant's optimal speed (m/decision); the oracle's by default.
        on_cell: called with each cell as it is measured, its number (from 1) and the number of variants.
    """
    frictions, masses = check_grid(env_config, frictions, masses)
    if isinstance(walker, Gait) and not walker.fits(env_config.arm_buckets, env_config.hand_buckets):
        raise CrawlerError(
            f"{label}: the gait is no cycle on the {env_config.arm_buckets} × {env_config.hand_buckets} grid"
        )
    if not isinstance(walker, Gait) and np.shape(walker) != (env_config.arm_buckets * env_config.hand_buckets,):
        raise CrawlerError(f"{label}: a policy needs one action per state of the grid, got shape {np.shape(walker)}")
    cells = []
    for friction_scale in frictions:
        for mass_scale in masses:
            variant = variant_config(env_config, friction_scale, mass_scale)
            yardstick = float(yardstick_of(variant))
            env = variant.make()
            try:
                gait = walker if isinstance(walker, Gait) else policy_gait(env, walker)
                speed = steady_speed(env, gait)
            finally:
                env.close()
            cells.append(TransferCell(friction_scale, mass_scale, yardstick, gait, speed))
            if on_cell is not None:
                on_cell(cells[-1], len(cells), len(frictions) * len(masses))
    return TransferTable(label, description, env_config, frictions, masses, cells)


def median_table(label: str, description: str, tables: Sequence[TransferTable]) -> TransferTable:
    """Many seeds' tables as one: on each variant, the seed whose gait speed is the median (the lower of the
    two middle ones for an even count), so every cell is a gait that ran. A cell is above its yardstick only if
    that seed's is; the seeds' own tables say which of them were."""
    if not tables:
        raise CrawlerError(f"{label}: no seeds to take the median of")
    first = tables[0]
    cells = []
    for index in range(len(first.cells)):
        ranked = sorted((table.cells[index] for table in tables), key=lambda cell: cell.gait_speed)
        cells.append(ranked[(len(ranked) - 1) // 2])
    return TransferTable(label, description, first.env_config, first.frictions, first.masses, cells)
