"""Transfer tables written out: one CSV row per (run, variant), a Markdown and a rich table with rows friction
and columns mass (the runs side by side in each cell), a heatmap panel per run, and the loud warning when a gait
beats a variant's yardstick.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.table import Table

from crawler.atomic import write_text_atomically
from crawler.studies.transfer import TransferCell, TransferTable

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CSV_COLUMNS = [
    "run",
    "friction_scale",
    "mass_scale",
    "yardstick_m_per_decision",
    "gait_m_per_decision",
    "fraction_of_optimal",
    "above_yardstick",
    "gait_start",
    "gait_moves",
]
ABOVE_MARK = "⚠"  # marks a cell whose gait beat the variant's yardstick


def write_csv(tables: Sequence[TransferTable], path: Path) -> None:
    """transfer.csv: one row per cell of every table, written atomically."""
    handle = io.StringIO(newline="")
    writer = csv.writer(handle)
    writer.writerow(CSV_COLUMNS)
    for table in tables:
        for cell in table.cells:
            writer.writerow(
                [
                    table.label,
                    repr(cell.friction_scale),
                    repr(cell.mass_scale),
                    repr(cell.yardstick),
                    repr(cell.gait_speed),
                    repr(cell.fraction),
                    int(cell.above_yardstick),
                    f"{cell.gait.start[0]} {cell.gait.start[1]}",
                    " ".join(cell.gait.moves),
                ]
            )
    write_text_atomically(path, handle.getvalue())


def percent_text(cell: TransferCell) -> str:
    """A cell as the tables show it: "97 %", or "103 % ⚠" when the gait beat the yardstick."""
    text = f"{round(100 * cell.fraction)} %" if math.isfinite(cell.fraction) else "–"
    return f"{text} {ABOVE_MARK}" if cell.above_yardstick else text


def _grid(tables: Sequence[TransferTable], text: Callable[[TransferTable, TransferCell], str]) -> list[list[str]]:
    """Rows friction, columns mass (the first table's grid), each cell the runs' texts joined by " / "."""
    first = tables[0]
    rows = []
    for friction_scale in first.frictions:
        row = [f"× {friction_scale:g}"]
        for mass_scale in first.masses:
            row.append(" / ".join(text(table, table.cell(friction_scale, mass_scale)) for table in tables))
        rows.append(row)
    return rows


def _headers(tables: Sequence[TransferTable]) -> list[str]:
    return ["friction \\ mass", *(f"× {mass_scale:g}" for mass_scale in tables[0].masses)]


def _yardstick_rows(tables: Sequence[TransferTable]) -> list[list[str]]:
    """The variants' yardsticks in the grid: once when every table comes from the same robot, else per table."""
    unit, scale = tables[0].env_config.shown_unit
    same_robot = all(table.env_config == tables[0].env_config for table in tables)
    return _grid(tables[:1] if same_robot else tables, lambda _, cell: f"{scale * cell.yardstick:.2f} {unit}")


def above_yardstick_lines(tables: Sequence[TransferTable]) -> list[str]:
    """One line per table whose gait beat some variant's yardstick; none when no yardstick failed."""
    lines = []
    for table in tables:
        above = table.above_yardstick
        if not above:
            continue
        unit, scale = table.env_config.shown_unit
        worst = max(above, key=lambda cell: cell.fraction)
        variants = "; ".join(f"friction × {c.friction_scale:g}, mass × {c.mass_scale:g}" for c in above[:4])
        more = f" and {len(above) - 4} more" if len(above) > 4 else ""
        lines.append(
            f"{table.label}: its gait beat the yardstick on {len(above)} of {len(table.cells)} variants ({variants}"
            f"{more}; up to {scale * worst.gait_speed:.3f} against {scale * worst.yardstick:.3f} {unit}): the "
            "oracle missed these gaits, so their percentages are too high. Feed them back with `crawler optimal "
            "--candidate above_yardstick.json --friction-scale F --mass-scale M`."
        )
    return lines


def transfer_markdown(tables: Sequence[TransferTable], seed_tables: Sequence[TransferTable] | None = None) -> str:
    """The tables as Markdown: % of each variant's optimum, the yardsticks, what was run, and any warning
    (from `seed_tables`, every seed's own, when `tables` hold medians over seeds)."""
    headers = _headers(tables)
    rule = "|" + "|".join(["---"] + ["---:"] * (len(headers) - 1)) + "|"

    def table_lines(rows: list[list[str]]) -> list[str]:
        return ["| " + " | ".join(headers) + " |", rule, *("| " + " | ".join(row) + " |" for row in rows)]

    labels = " / ".join(f"`{table.label}`" for table in tables)
    lines = [f"% of each variant's optimum: {labels}", "", *table_lines(_grid(tables, lambda _, c: percent_text(c)))]
    lines += ["", "Each variant's optimum (the oracle's yardstick, per decision):", ""]
    lines += table_lines(_yardstick_rows(tables))
    lines += ["", *(f"- `{table.label}`: {table.description}" for table in tables)]
    lines += [
        "",
        "A variant replaces the robot's friction and mass scales (1 = the model file's values). The gait is the "
        "loop the greedy policy settles into from the middle state, run on each variant over the yardstick's "
        "steady window.",
    ]
    warnings = above_yardstick_lines(seed_tables or tables)
    if warnings:
        lines[-1] += f" {ABOVE_MARK} marks a gait faster than the variant's yardstick."
        lines += ["", *(f"**Warning: {line}**" for line in warnings)]
    return "\n".join(lines) + "\n"


def transfer_rich_table(tables: Sequence[TransferTable]) -> Table:
    labels = " / ".join(table.label for table in tables)
    warned = any(table.above_yardstick for table in tables)
    caption = (
        f"[bold red]{ABOVE_MARK} = faster than the variant's yardstick: the oracle missed it[/]" if warned else None
    )
    table = Table(title=f"% of each variant's optimum: {labels}", caption=caption)
    for index, header in enumerate(_headers(tables)):
        table.add_column(header, justify="left" if index == 0 else "right")
    for row in _grid(tables, lambda _, cell: percent_text(cell)):
        table.add_row(*row)
    return table


def write_above_yardstick(tables: Sequence[TransferTable], path: Path) -> bool:
    """The gaits that beat a variant's yardstick, as JSON for `crawler optimal --candidate`; False and no file
    when there are none."""
    entries: list[dict[str, Any]] = [
        {
            "run": table.label,
            "friction_scale": cell.friction_scale,
            "mass_scale": cell.mass_scale,
            "steady_speed": cell.gait_speed,
            "yardstick": cell.yardstick,
            "gait": cell.gait.to_json(),
        }
        for table in tables
        for cell in table.above_yardstick
    ]
    if not entries:
        return False
    write_text_atomically(path, json.dumps(entries, indent=1))
    return True


def transfer_figure(tables: Sequence[TransferTable]) -> Figure:
    """A heatmap panel per table (rows friction, columns mass, colour % of optimum), warnings in the titles."""
    # Lazy: matplotlib (0.3 s) loads only when a figure is drawn
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    # A bare Figure renders with Agg and leaves pyplot's global state (and the user's backend) alone.
    figure = Figure(figsize=(1.2 + 4.2 * len(tables), 4.6), layout="constrained")
    axes = figure.subplots(1, len(tables), squeeze=False)[0]
    top = max(100.0, *(100 * float(cell.fraction) for t in tables for cell in t.cells if math.isfinite(cell.fraction)))
    image = None
    for axis, table in zip(axes, tables, strict=True):
        # Rows as in the Markdown table: the first friction on top.
        image = axis.imshow(100 * table.fractions(), cmap="viridis", vmin=0, vmax=top, origin="upper", aspect="auto")
        for row, friction_scale in enumerate(table.frictions):
            for column, mass_scale in enumerate(table.masses):
                cell = table.cell(friction_scale, mass_scale)
                light = math.isfinite(cell.fraction) and 100 * cell.fraction > 0.6 * top  # viridis is light on top
                axis.text(
                    column,
                    row,
                    percent_text(cell),
                    ha="center",
                    va="center",
                    fontsize="small",
                    color="black" if light else "white",
                    fontweight="bold" if cell.above_yardstick else None,
                )
                if cell.above_yardstick:  # a red frame: the number in it is measured against a wrong optimum
                    axis.add_patch(
                        Rectangle((column - 0.5, row - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=2.5)
                    )
        axis.set_xticks(range(len(table.masses)), [f"{m:g}" for m in table.masses])
        axis.set_yticks(range(len(table.frictions)), [f"{f:g}" for f in table.frictions])
        axis.set(xlabel="mass scale", ylabel="friction scale")
        above = table.above_yardstick
        title = table.label + (f"\nWARNING: {len(above)} above the yardstick" if above else "")
        axis.set_title(title, fontsize="small", color="darkred" if above else "black")
    if image is not None:
        figure.colorbar(image, ax=list(axes), label="% of the variant's optimum")
    warned = any(table.above_yardstick for table in tables)
    title = "Learned gaits on other robots: % of each variant's optimum (oracle yardstick)"
    if warned:
        title += "\nWARNING: some gaits beat their variant's yardstick: the oracle missed them, those % are too high"
    figure.suptitle(title, fontsize="small", color="darkred" if warned else "black")
    return figure
