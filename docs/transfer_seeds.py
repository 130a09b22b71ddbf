"""Nominal against randomised training, over seeds: how each one's final gait transfers to friction × mass
variants, as the median over seeds of the percentage of each variant's optimum.

Both trainings run through the sweep engine (`crawler.studies.run_sweep`), into resumable tables under
`--output-dir`. Each cell's final gait is the loop its greedy policy settles into from the middle state: the same
loop on every variant, since the bucket moves do not depend on the physics. That gait goes to
`crawler.studies.transfer.transfer_table` with each variant's own oracle yardstick.

    .venv/bin/python docs/transfer_seeds.py --agent qlearning --decisions 10000 --seeds 10 --first-seed 3000
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from crawler.envs import EnvConfig
from crawler.envs.gaits import Gait
from crawler.oracle import solve_oracle
from crawler.runs import RunConfig
from crawler.studies import Backend, ResultsTable, SweepSpec, run_sweep
from crawler.studies.transfer import DEFAULT_FRICTIONS, DEFAULT_MASSES, oracle_yardstick, transfer_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="qlearning")
    parser.add_argument("--decisions", type=int, default=10000)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=3000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--randomise-friction", type=float, nargs=2, default=(0.5, 1.5))
    parser.add_argument("--randomise-mass", type=float, nargs=2, default=(0.5, 2.0))
    parser.add_argument("--output-dir", type=Path, default=Path("logs/transfer-seeds"))
    args = parser.parse_args()
    env = EnvConfig()
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    randomised = {"randomise_friction": tuple(args.randomise_friction), "randomise_mass": tuple(args.randomise_mass)}
    fractions = {}
    for name, training in (("nominal", {}), ("randomised", randomised)):
        folder = args.output_dir / args.agent / name
        folder.mkdir(parents=True, exist_ok=True)
        spec = SweepSpec({"agent": [args.agent]}, seeds, args.decisions, env=env, training=training)
        swept = run_sweep(spec, ResultsTable(folder / "results.csv"), Backend("local", args.jobs), oracle_yardstick)
        tables = [
            transfer_table(f"{name} seed {r.seed}", env, Gait.from_json(r.final_gait), yardstick_of=oracle_yardstick)
            for r in swept.results
        ]
        fractions[name] = np.array([table.fractions() for table in tables])  # (seeds, frictions, masses)
        above = sum(len(table.above_yardstick) for table in tables)
        print(f"{name}: {len(tables)} seeds; {above} (seed, variant) gait(s) above the variant's yardstick")
    yardstick = solve_oracle(env).yardstick
    print(
        f"\n{args.agent}, {args.decisions:,} decisions, seeds {seeds[0]}–{seeds[-1]}; "
        f"nominal yardstick {yardstick * 1000:.2f} mm"
    )
    print(
        f"median % of each variant's optimum over seeds: nominal / randomised (friction × U{args.randomise_friction}, "
        f"mass × U{args.randomise_mass}, per {RunConfig().randomise_block}-decision block)\n"
    )
    print("| friction \\ mass | " + " | ".join(f"× {m:g}" for m in DEFAULT_MASSES) + " |")
    print("|---|" + "---:|" * len(DEFAULT_MASSES))
    nominal, random = (np.median(fractions[name], axis=0) for name in ("nominal", "randomised"))
    for row, friction in enumerate(DEFAULT_FRICTIONS):
        cells = [f"{100 * nominal[row, c]:.0f} % / {100 * random[row, c]:.0f} %" for c in range(len(DEFAULT_MASSES))]
        print(f"| × {friction:g} | " + " | ".join(cells) + " |")
    for name in ("nominal", "randomised"):
        per_seed_worst = fractions[name].min(axis=(1, 2))
        per_seed_mean = fractions[name].mean(axis=(1, 2))
        print(
            f"\n{name}: per seed, the mean over variants {100 * np.median(per_seed_mean):.0f} % (median over seeds, "
            f"range {100 * per_seed_mean.min():.0f}–{100 * per_seed_mean.max():.0f} %); the worst variant "
            f"{100 * np.median(per_seed_worst):.0f} % (median; range {100 * per_seed_worst.min():.0f}–"
            f"{100 * per_seed_worst.max():.0f} %)"
        )


if __name__ == "__main__":
    main()
