"""A comparison or sweep written out: the per-configuration summary as a rich table and as Markdown, and a
two-panel learning-curve figure (PNG). The per-cell rows are the study's table (`table`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rich.table import Table

from crawler.atomic import write_atomically, write_text_atomically
from crawler.studies.compare import Comparison

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _rows(comparison: Comparison) -> Iterator[list[str]]:
    above = [r.label for r in comparison.above_yardstick]
    for s in comparison.summaries:
        low, high = s.reached_ci
        capped = "≥" if s.stable_capped else ""
        stable = f"{capped}{s.stable_median:,.0f} [{s.stable_ci[0]:,.0f}, {s.stable_ci[1]:,.0f}]"
        warning = f" ⚠ {above.count(s.label)} above yardstick" if s.label in above else ""
        yield [
            s.label,
            f"{s.reached}/{s.seeds} [{low:.2f}, {high:.2f}]",
            stable,
            _percent(s.final_fraction_median) + warning,
            f"{s.regret_median:.2f} [{s.regret_ci[0]:.2f}, {s.regret_ci[1]:.2f}]",
            f"{s.decisions_per_second_median:,.0f}",
        ]


def _headers(comparison: Comparison) -> list[str]:
    percent = f"{100 * comparison.threshold:.0f} %"
    by_agent = all(s.label == s.agent for s in comparison.summaries)
    return [
        "agent" if by_agent else "configuration",
        f"reached {percent} [Wilson 95 % CI]",
        f"median decisions to stable {percent} [95 % CI]",
        "final % of optimal (median)",
        f"regret {comparison.env_config.unit} (median) [95 % CI]",
        "decisions/s",
    ]


def summary_table(comparison: Comparison) -> Table:
    """The per-agent summary as a rich table (the few-seeds warning is the caller's one line, not a caption)."""
    table = Table(title=f"yardstick {yardstick_text(comparison, 2)}")
    for i, header in enumerate(_headers(comparison)):
        table.add_column(header, justify="left" if i == 0 else "right")
    for row in _rows(comparison):
        table.add_row(*row)
    return table


def summary_markdown(comparison: Comparison) -> str:
    """The summary as a Markdown table with a note on how to read it (for the README's Results)."""
    headers = _headers(comparison)
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(["---"] + ["---:"] * (len(headers) - 1)) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in _rows(comparison)]
    seeds = ", ".join(sorted({str(s.seeds) for s in comparison.summaries}))
    per = "agent" if all(s.label == s.agent for s in comparison.summaries) else "configuration"
    budgets = ", ".join(f"{s.label} {s.budget:,}" for s in comparison.summaries)
    lines += [
        "",
        f'{seeds} seeds per {per}; budgets (decisions): {budgets}. "Stable" = the greedy policy stays at or '
        f"above {100 * comparison.threshold:.0f} % of the yardstick ({yardstick_text(comparison, 2)}) at "
        "every later evaluation. Seeds that never get there count as the budget, so the medians are "
        "conservative (≥ marks a capped median). Intervals: percentile bootstrap of the median, Wilson for "
        "the fraction reached. Regret = decisions · yardstick − distance travelled.",
    ]
    lines += ["", f"Hyperparameters as run: {settings_text(comparison, 10_000).replace(chr(10), '; ')}."]
    warning = few_seeds_warning(comparison)
    if warning:
        lines += ["", f"**Warning: {warning}.**"]
    lines += ["", above_yardstick_line(comparison)]
    return "\n".join(lines) + "\n"


def above_yardstick_line(comparison: Comparison) -> str:
    """Whether any run's final gait beat the yardstick, measured over the yardstick's own window."""
    above = comparison.above_yardstick
    if not above:
        return (
            f"No run ended above the yardstick: every final greedy gait, run over the yardstick's steady window, "
            f"is at most {yardstick_text(comparison, 3)}."
        )
    best = max(above, key=lambda r: r.final_gait_speed)
    runs = ", ".join(f"{r.label} seed {r.seed}" for r in above)
    unit, scale = comparison.env_config.shown_unit
    return (
        f"**{len(above)} run(s) ended above the yardstick** ({runs}; best {scale * best.final_gait_speed:.3f} "
        f"against {scale * best.yardstick:.3f} {unit}/decision): the oracle missed their gaits, so the "
        "percentages above are too high. Feed them back with `crawler optimal --candidate above_yardstick.json`."
    )


def write_above_yardstick(comparison: Comparison, path: Path | str) -> bool:
    """Write the gaits of the runs above the yardstick as JSON (for `crawler optimal --candidate`); False
    and no file when there are none."""
    above = comparison.above_yardstick
    if not above:
        return False
    entries = [
        {
            "agent": r.agent,
            "label": r.label,
            "seed": r.seed,
            "yardstick": r.yardstick,
            "steady_speed": r.final_gait_speed,
            "gait": r.final_gait,
        }
        for r in above
    ]
    write_text_atomically(Path(path), json.dumps(entries, indent=1))
    return True


FEW_SEEDS = 5  # below this many seeds an interval over seeds says little: figures and tables warn


def few_seeds_warning(comparison: Comparison) -> str | None:
    """A warning when some agent has fewer than FEW_SEEDS seeds, else None."""
    few = [f"{s.label} (n={s.seeds})" for s in comparison.summaries if s.seeds < FEW_SEEDS]
    if not few:
        return None
    return f"fewer than {FEW_SEEDS} seeds for {', '.join(few)}: the intervals and bands mean little"


def settings_text(comparison: Comparison, width: int = 150) -> str:
    """Each agent's hyperparameters as run, one agent per line (wrapped to `width`)."""
    import textwrap

    lines = []
    for agent, settings in comparison.hyperparameters.items():
        shown = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in settings.items())
        lines.extend(textwrap.wrap(f"{agent}: {shown or 'no hyperparameters'}", width))
    return "\n".join(lines)


def plot_curves(comparison: Comparison, path: Path | str, log_x: bool = False) -> None:
    """PNG: fraction of optimal speed (left) and cumulative regret (right) vs decisions: every seed as a thin
    line, the median over seeds, and the band between the 25th and 75th percentiles (linearly interpolated
    between seeds, so it keeps its width where the seeds split). `log_x` puts decisions on a log axis."""
    import matplotlib
    from matplotlib.figure import Figure

    # A bare Figure renders with Agg and leaves pyplot's global state (and the user's backend) alone.
    figure = Figure(figsize=(12, 5.5), layout="constrained")
    speed_axis, regret_axis = figure.subplots(1, 2)
    colours = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, summary in enumerate(comparison.summaries):
        colour = colours[index % len(colours)]
        results = [r for r in comparison.results if r.label == summary.label and len(r.curve_decisions)]
        if not results:
            continue
        # Seeds of one agent share budget and interval; truncate to the shortest to be safe.
        length = min(len(r.curve_decisions) for r in results)
        x = results[0].curve_decisions[:length]
        fractions = np.array([r.curve_speeds[:length] / r.yardstick for r in results])
        regrets = np.array([r.curve_regret[:length] for r in results])
        for axis, data in ((speed_axis, fractions), (regret_axis, regrets)):
            for seed_curve in data:
                axis.plot(x, seed_curve, color=colour, alpha=0.25, linewidth=0.6)
            low, median, high = np.percentile(data, [25, 50, 75], axis=0)
            axis.plot(x, median, color=colour, linewidth=2, label=f"{summary.label} median (n={len(results)})")
            axis.fill_between(x, low, high, color=colour, alpha=0.18, linewidth=0)
    speed_axis.axhline(
        comparison.threshold,
        color="grey",
        linestyle="--",
        linewidth=1,
        label=f"{100 * comparison.threshold:.0f} % threshold",
    )
    speed_axis.set(xlabel="decisions", ylabel="greedy speed / optimal", title="Fraction of optimal speed")
    regret_axis.set(
        xlabel="decisions", ylabel=f"cumulative regret ({comparison.env_config.unit})", title="Cumulative regret"
    )
    for axis in (speed_axis, regret_axis):
        if log_x:
            axis.set_xscale("log")
        axis.grid(alpha=0.3, which="both" if log_x else "major")
        axis.legend(loc="best", fontsize="small")
    seeds = sorted({r.seed for r in comparison.results})
    budgets = ", ".join(f"{s.label} {s.budget:,}" for s in comparison.summaries)
    seed_text = f"seeds {seeds[0]}–{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else f"seeds {seeds}"
    # One robot for every run: name it and its grid, so a figure of a finer grid says so.
    env_config = comparison.env_config
    one_robot = bool(np.isfinite(comparison.yardstick))
    robot_text = (
        f"{env_config.robot} robot, {env_config.arm_buckets} × {env_config.hand_buckets} buckets; " if one_robot else ""
    )
    title = (
        f"{robot_text}{seed_text}; budget (decisions) {budgets}; yardstick {yardstick_text(comparison, 2)}\n"
        "thin lines: seeds; thick: median; band: 25th-75th percentile over seeds\n"
        f"{settings_text(comparison)}"
    )
    warning = few_seeds_warning(comparison)
    if warning:
        title += f"\nWARNING: {warning}"
    if comparison.above_yardstick:
        warning = f"{len(comparison.above_yardstick)} run(s) ended above the yardstick: the percentages are too high"
        title += f"\nWARNING: {warning}"
    figure.suptitle(title, fontsize="small", color="darkred" if warning else "black")
    save_figure(figure, Path(path))


def save_figure(figure: Figure, path: Path) -> None:
    """Write a report's figure atomically (`crawler.atomic`): a full disk is one `CrawlerError` and leaves the
    previous file, and a symlink planted at `path` is replaced, not written through."""
    write_atomically(path, lambda handle: figure.savefig(handle, format=path.suffix.lstrip(".") or "png", dpi=110))


def yardstick_text(comparison: Comparison, digits: int) -> str:
    """The yardstick with its unit, or the range of them when the configurations run on different robots."""
    unit, scale = comparison.env_config.shown_unit
    low, high = comparison.yardsticks[0], comparison.yardsticks[-1]
    if low == high:
        return f"{scale * low:.{digits}f} {unit}/decision"
    return f"each robot's own, {scale * low:.{digits}f}–{scale * high:.{digits}f} {unit}/decision"


def _percent(fraction: float) -> str:
    # round() gives an int, so a slightly negative speed prints as "0 %", not "-0 %".
    return f"{round(100 * fraction)} %" if math.isfinite(fraction) else "–"
