"""The `crawler` command line: one subcommand per job; user errors become one line on stderr and exit code 2."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from crawler.errors import CrawlerError

if TYPE_CHECKING:
    from crawler.experiment import EnvConfig, RunConfig

EXIT_USAGE = 2
EXIT_SIGINT = 130


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (what is wrong and where to look) instead of usage + error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        sys.exit(EXIT_USAGE)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def _add_env_arguments(parser: argparse.ArgumentParser) -> None:
    # Defaults are None so that `train --resume` can tell a flag that was given from one that was not.
    group = parser.add_argument_group("environment")
    group.add_argument("--arm-buckets", type=int, default=None, help="number of arm angle buckets (default 9)")
    group.add_argument("--hand-buckets", type=int, default=None, help="number of hand angle buckets (default 13)")
    group.add_argument("--xml", default=None, help="MJCF model file (default: the packaged crawler)")


def _env_config(args: argparse.Namespace) -> EnvConfig:
    from crawler.experiment import EnvConfig

    defaults = EnvConfig()
    return EnvConfig(
        xml_file=str(Path(args.xml).resolve()) if args.xml else None,
        arm_buckets=args.arm_buckets if args.arm_buckets is not None else defaults.arm_buckets,
        hand_buckets=args.hand_buckets if args.hand_buckets is not None else defaults.hand_buckets,
    )


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the hand-written gait and its reverse, print their speeds."""
    from crawler.gaits import gait_speed, handwritten_gait, reverse_gait

    env = _env_config(args).make()
    start, actions = handwritten_gait(env)
    forward = gait_speed(env, start, actions, cycles=args.cycles)
    backward = gait_speed(env, *reverse_gait(start, actions), cycles=args.cycles)
    env.close()
    print(f"hand-written gait: {len(actions)} moves per cycle from buckets {start}")
    print(f"  forward : {forward * 1000:+.2f} mm per decision")
    print(f"  reversed: {backward * 1000:+.2f} mm per decision")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Decisions per second of env.step and of the bare mj_step loop doing the same physics work."""
    from crawler.bench import measure_throughput

    env = dataclasses.asdict(_env_config(args))
    result = measure_throughput(args.decisions, seed=args.seed, rounds=args.rounds, **env)
    steps = result.physics_steps / result.decisions
    print(f"{result.decisions} decisions, {steps:.1f} physics steps per decision (best of {args.rounds} rounds)")
    print(f"  env.step         : {result.env_decisions_per_second:8.0f} decisions/s")
    print(f"  bare mj_step loop: {result.raw_decisions_per_second:8.0f} decisions/s")
    print(f"  ratio            : {result.ratio:8.3f}  (target ≥ 0.85)")
    if args.agents:
        from crawler.bench import measure_agent_throughput

        print(f"agents alone (act + update, no physics), {args.decisions} decisions on the bucket graph:")
        for agent in ("qlearning", "explore", "rmax"):
            print(
                f"  {agent:<10}: {measure_agent_throughput(agent, args.decisions, args.seed, **env):8.0f} decisions/s"
            )
    if args.recording:
        from crawler.bench import measure_recording_overhead

        for agent in ("qlearning", "rmax"):
            cost = measure_recording_overhead(args.decisions, agent, **env)
            print(f"training {cost.decisions} decisions ({agent}), best of 3 rounds each:")
            print(f"  without recording: {cost.seconds_without:6.2f} s")
            print(f"  with recording   : {cost.seconds_with:6.2f} s")
            print(f"  overhead         : {cost.overhead:6.1%}  (target ≤ 10 %)")
    return 0


# Agent hyperparameter flags: (name, type, help). Only the ones given are passed on; each agent checks ranges.
HYPERPARAMETER_FLAGS: list[tuple[str, type, str]] = [
    ("gamma", float, "discount factor in [0, 1) (qlearning/explore 0.9, rmax 0.99)"),
    ("alpha", float, "learning rate in (0, 1] for the constant schedule (default 0.5)"),
    ("alpha_schedule", str, "learning-rate schedule: constant, inverse_count (1/N) or polynomial (1/N^omega)"),
    ("omega", float, "exponent of the polynomial schedule, in (0.5, 1] (default 0.8)"),
    ("epsilon", float, "qlearning: exploration rate in [0, 1] (start value when decayed; default 0.8)"),
    ("epsilon_schedule", str, "qlearning: constant, linear or exponential decay of epsilon"),
    ("epsilon_final", float, "qlearning: epsilon reached by the decay (default 0.05)"),
    ("epsilon_decay_decisions", float, "qlearning: decisions of the linear decay / exponential time constant"),
    ("k", float, "explore: bonus scale of f(u, n) = u + k/(n+1) (default reward_bound / (4 (1 - gamma)))"),
    ("initial_q", float, "qlearning/explore: initial Q value (optimistic initialisation allowed; default 0)"),
    ("reward_bound", float, "explore/rmax: bound on one decision's reward in metres (default: from the robot)"),
    ("known_visits", int, "rmax: visits after which a pair is known, not optimistic (default 1)"),
    ("bonus_beta", float, "rmax: MBIE-EB bonus beta/sqrt(N) on known pairs (default 0)"),
    ("replan_every", int, "rmax: full replanning at least every N decisions (default 100)"),
]


def _add_train_arguments(parser: argparse.ArgumentParser) -> None:
    from crawler.experiment import RunConfig

    defaults = RunConfig()
    run = parser.add_argument_group("run")
    run.add_argument("--agent", default=None, help=f"learner: qlearning, explore or rmax (default {defaults.agent})")
    run.add_argument(
        "--decisions",
        type=_positive_int,
        default=None,
        help=f"decisions to train for; with --resume, the new total (default {defaults.decisions})",
    )
    run.add_argument(
        "--seed", type=_non_negative_int, default=None, help=f"seed of the agent (default {defaults.seed})"
    )
    run.add_argument(
        "--eval-interval",
        type=_positive_int,
        default=None,
        help=f"evaluate the greedy policy every N decisions (default {defaults.eval_interval})",
    )
    run.add_argument(
        "--eval-decisions",
        type=_positive_int,
        default=None,
        help=f"decisions measured per evaluation, after a warm-up of {defaults.eval_warmup} "
        f"(default {defaults.eval_decisions})",
    )
    hyper = parser.add_argument_group("agent hyperparameters (each agent takes only its own)")
    for name, kind, text in HYPERPARAMETER_FLAGS:
        flag = "--" + name.replace("_", "-")
        hyper.add_argument(flag, dest=f"hp_{name}", metavar=name.upper(), type=kind, default=None, help=text)
    _add_env_arguments(parser)


def _run_config(args: argparse.Namespace) -> RunConfig:
    from crawler.experiment import RunConfig

    defaults = RunConfig()
    env = _env_config(args)
    hyperparameters = {name: getattr(args, f"hp_{name}") for name, _, _ in HYPERPARAMETER_FLAGS}
    config = RunConfig(
        agent=args.agent or defaults.agent,
        decisions=args.decisions or defaults.decisions,
        seed=args.seed if args.seed is not None else defaults.seed,
        eval_interval=args.eval_interval or defaults.eval_interval,
        eval_decisions=args.eval_decisions or defaults.eval_decisions,
        hyperparameters={k: v for k, v in hyperparameters.items() if v is not None},
        env=env,
    )
    config.validate()
    _check_agent(config)
    return config


def _check_agent(config: RunConfig) -> None:
    """Flags that do not apply, out-of-range values, a bad model: all found now, before any slow work."""
    import learners
    from crawler.experiment import make_agent_for

    accepted = set(learners.hyperparameter_names(learners.AGENTS[config.agent]))
    foreign = sorted(set(config.hyperparameters) - accepted)
    if foreign:
        flags = ", ".join("--" + name.replace("_", "-") for name in foreign)
        raise CrawlerError(f"{flags} does not apply to agent {config.agent!r}")
    env = config.env.make()
    try:
        make_agent_for(config.agent, env, config.seed, config.hyperparameters)
    finally:
        env.close()


def cmd_train(args: argparse.Namespace) -> int:
    """Train an agent on the crawler; Ctrl-C stops cleanly and `--resume` continues exactly."""
    from crawler.training import exit_code, print_summary, train_session

    if args.resume is not None:
        given = [flag for flag, value in _run_flags(args).items() if value is not None]
        if given or args.run_dir is not None:
            flags = ", ".join(given + (["--run-dir"] if args.run_dir is not None else []))
            raise CrawlerError(f"{flags} cannot change a run being resumed (only --decisions can)")
        config, folder = None, Path(args.resume)
    else:
        config = _run_config(args)
        folder = Path(args.run_dir) if args.run_dir else _default_run_dir(config)
    with _TrainingProgress(enabled=not args.quiet) as progress:
        result = train_session(
            config,
            folder,
            resume=args.resume is not None,
            decisions=args.decisions,
            record=not args.no_record,
            checkpoint_interval=args.checkpoint_interval,
            optimal_speed_for=None if args.no_regret else _yardstick,
            on_progress=progress.update,
        )
    print_summary(result)
    return exit_code(result)


def _yardstick(config: RunConfig) -> float:
    from crawler.oracle import solve_oracle

    oracle = solve_oracle(config.env)
    origin = "cached" if oracle.from_cache else f"solved in {oracle.solve_seconds:.0f} s, now cached"
    print(f"optimal gait (for regret): {oracle.yardstick * 1000:.2f} mm per decision ({origin})")
    return oracle.yardstick


def _run_flags(args: argparse.Namespace) -> dict[str, object]:
    """Flags that define the run (everything but --decisions), by their command-line names."""
    names = ["agent", "seed", "eval_interval", "eval_decisions", "arm_buckets", "hand_buckets", "xml"]
    flags = {"--" + n.replace("_", "-"): getattr(args, n) for n in names}
    flags.update({"--" + n.replace("_", "-"): getattr(args, f"hp_{n}") for n, _, _ in HYPERPARAMETER_FLAGS})
    return flags


def _default_run_dir(config: RunConfig) -> Path:
    from crawler.run_folder import RunFolder

    return RunFolder.default_path(Path("logs"), config.agent, config.seed)


class _TrainingProgress:
    """A rich progress bar with the live greedy speed; silent when disabled."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._progress: Any = None
        self._task: Any = None

    def __enter__(self) -> _TrainingProgress:
        return self

    def update(self, run: Any, row: Any) -> None:
        if not self.enabled:
            return
        if self._progress is None:  # started by the first evaluation, so errors before it print alone
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._progress = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("greedy speed {task.fields[speed]}"),
                TimeRemainingColumn(),
                transient=True,
            )
            self._progress.__enter__()
        if self._task is None:
            self._task = self._progress.add_task(run.config.agent, total=run.config.decisions, speed="-")
        speed = f"{row.greedy_speed * 1000:+.2f} mm/decision" if row is not None else "-"
        self._progress.update(self._task, completed=run.decision, speed=speed)

    def __exit__(self, *exc: object) -> None:
        if self._progress is not None:
            self._progress.__exit__(*exc)


def cmd_replay(args: argparse.Namespace) -> int:
    """Replay a run's learned greedy gait and record it at physics rate for the rerun viewer."""
    import subprocess

    from crawler.executables import installed_command
    from crawler.replay import replay
    from crawler.run_folder import RunFolder

    if args.spawn and args.web:
        raise CrawlerError("choose one of --spawn and --web")
    if args.spawn and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise CrawlerError("--spawn needs a display; use --web, or open the file on a machine with one")
    folder = RunFolder.open(Path(args.run_dir))
    output = Path(args.output) if args.output else None
    result = replay(folder, args.decisions, output, Path(args.video) if args.video else None)
    print(
        f"replayed {result.decisions} greedy decisions ({result.frames} frames): "
        f"{result.speed * 1000:+.2f} mm per decision, {result.speed_per_second * 1000:+.2f} mm/s"
    )
    print(f"  recording: {result.recording}")
    if result.video:
        print(f"  video: {result.video}")
    viewer = installed_command("rerun")
    if args.spawn:
        subprocess.Popen([viewer, str(result.recording)], start_new_session=True)
    elif args.web:
        print("  serving the web viewer on localhost (Ctrl-C to stop)")
        with contextlib.suppress(KeyboardInterrupt):
            subprocess.run([viewer, "--web-viewer", "--bind", "127.0.0.1", str(result.recording)], check=False)
    else:
        print(f"  open it with: {viewer} {result.recording}   (or: {viewer} --web-viewer {result.recording})")
    return 0


def cmd_optimal(args: argparse.Namespace) -> int:
    """Compute the discretised crawler's optimal gait, check it in the simulator, and report how Markov it is."""
    import json

    from crawler.oracle import solve_oracle

    result = solve_oracle(
        _env_config(args), walk_decisions=args.walk_decisions, seed=args.seed, use_cache=not args.no_cache
    )
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
        return 0
    mm = 1000.0
    print(f"optimal speed (model, Karp's max-mean cycle): {result.optimal_model_speed * mm:.3f} mm per decision")
    print(f"  cross-check, relative value iteration gain : {result.rvi_gain * mm:.3f} mm per decision")
    print(f"optimal cycle, {len(result.cycle_actions)} moves from buckets {result.cycle_start}:")
    print(f"  {', '.join(result.cycle_moves)}")
    print(
        f"  executed in the simulator: {result.executed_speed * mm:.3f} mm per decision "
        f"({result.executed_speed / result.optimal_model_speed:.1%} of its model speed)"
    )
    print("runners-up (model -> executed, mm per decision):")
    for rank, runner in enumerate(result.runners_up, start=2):
        print(
            f"  #{rank}: {runner['model_speed'] * mm:.3f} -> {runner['executed_speed'] * mm:.3f}, "
            f"{len(runner['actions'])} moves"
        )
    print(f"yardstick (best executed): {result.yardstick * mm:.3f} mm per decision")
    print("gait chosen by γ-discounted optimisation (mm per decision):")
    print("  γ       model    executed   of yardstick")
    for gamma, row in result.discounted.items():
        print(
            f"  {gamma:<6}  {row['model_speed'] * mm:6.3f}   {row['executed_speed'] * mm:6.3f}     "
            f"{row['fraction_of_yardstick']:6.1%}"
        )
    markov = result.markov
    print("Markov check over the model walk:")
    print(
        f"  reward spread of a (state, action): median {markov['spread_median_mm']:.3f} mm "
        f"({markov['spread_median_fraction']:.1%} of the yardstick), 90th percentile "
        f"{markov['spread_p90_mm']:.3f} mm ({markov['spread_p90_fraction']:.1%}); "
        f"on the optimal cycle's pairs: median {markov['cycle_spread_median_mm']:.3f} mm"
    )
    print(
        f"  next-state purity: min {markov['purity_min']:.3f}, mean {markov['purity_mean']:.3f} "
        f"({markov['legal_pairs']} legal pairs, each visited ≥ {markov['visits_min']} times)"
    )
    origin = "read from cache" if result.from_cache else f"solved in {result.solve_seconds:.1f} s and cached"
    print(f"({origin}; walk of {result.walk_decisions} decisions, seed {result.seed})")
    return 0


def _agent_settings(items: list[str], agents: list[str]) -> dict[str, dict[str, object]]:
    """Parse repeated `--set AGENT.NAME=VALUE` into {agent: {name: value}} (numbers where they parse)."""
    settings: dict[str, dict[str, object]] = {agent: {} for agent in agents}
    for item in items:
        target, equals, text = item.partition("=")
        agent, dot, name = target.partition(".")
        if not (equals and dot and name):
            raise CrawlerError(f"--set takes AGENT.NAME=VALUE (e.g. qlearning.epsilon=0.5), got {item!r}")
        if agent not in settings:
            raise CrawlerError(f"--set names agent {agent!r}, which is not among --agents {','.join(agents)}")
        value: object = text
        for kind in (int, float):
            try:
                value = kind(text)
                break
            except ValueError:
                continue
        settings[agent][name] = value
    return settings


def cmd_compare(args: argparse.Namespace) -> int:
    """Compare agents over many seeds: decisions to a stable 90 % gait, success rate, final speed, regret."""
    import time

    from rich.console import Console

    from crawler.compare import compare, validate_comparison
    from crawler.oracle import solve_oracle
    from crawler.run_folder import RunFolder

    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    settings = _agent_settings(args.set or [], agents)
    env = _env_config(args)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    validate_comparison(agents, seeds, args.decisions, settings, args.eval_interval, args.threshold, args.jobs, env=env)
    output = Path(args.output_dir) if args.output_dir else Path("logs") / f"compare-{time.strftime('%Y%m%d-%H%M%S')}"
    RunFolder.create(output)
    oracle = solve_oracle(env)
    console = Console(stderr=True)
    console.print(f"yardstick (optimal gait, executed): {oracle.yardstick * 1000:.3f} mm per decision")
    total = len(agents) * args.seeds
    done = 0

    def on_result(result: Any) -> None:
        nonlocal done
        done += 1
        stable = result.decisions_to_stable if result.decisions_to_stable is not None else "never"
        console.print(
            f"[{done}/{total}] {result.agent} seed {result.seed}: stable at 90 % from {stable}, "
            f"final {result.final_fraction:.0%} of optimal"
        )

    comparison = compare(
        agents,
        seeds,
        args.decisions,
        oracle.yardstick,
        env=env,
        hyperparameters=settings,
        eval_interval=args.eval_interval,
        threshold=args.threshold,
        jobs=args.jobs,
        on_result=on_result,
    )
    comparison.write_csv(output / "results.csv")
    comparison.plot(output / "curves.png")
    (output / "summary.md").write_text(comparison.to_markdown())
    Console().print(comparison.table())
    print(f"per-seed results: {output / 'results.csv'}")
    print(f"learning curves : {output / 'curves.png'}")
    print(f"summary table   : {output / 'summary.md'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="crawler", description="A MuJoCo crawler robot that learns to crawl.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True

    demo = commands.add_parser("demo", help="run the hand-written gait and its reverse", description=cmd_demo.__doc__)
    demo.add_argument("--cycles", type=_positive_int, default=5, help="gait cycles to measure (default 5)")
    _add_env_arguments(demo)
    demo.set_defaults(handler=cmd_demo)

    bench = commands.add_parser(
        "bench", help="throughput of env.step vs the bare physics loop", description=cmd_bench.__doc__
    )
    bench.add_argument("--decisions", type=_positive_int, default=2000, help="decisions per round (default 2000)")
    bench.add_argument("--rounds", type=_positive_int, default=3, help="timed rounds, best kept (default 3)")
    bench.add_argument("--seed", type=_non_negative_int, default=0, help="seed of the random actions (default 0)")
    bench.add_argument("--agents", action="store_true", help="also measure each agent alone (act + update)")
    bench.add_argument(
        "--recording", action="store_true", help="also measure what the rerun recording adds to training time"
    )
    _add_env_arguments(bench)
    bench.set_defaults(handler=cmd_bench)

    train = commands.add_parser(
        "train", help="train an agent (Ctrl-C saves; --resume continues)", description=cmd_train.__doc__
    )
    _add_train_arguments(train)
    files = train.add_argument_group("files")
    files.add_argument(
        "--run-dir",
        default=None,
        help="run folder (default logs/<agent>-seed<seed>-<time>/); must not exist or be empty",
    )
    files.add_argument(
        "--resume",
        metavar="RUN_DIR",
        default=None,
        help="continue the run in RUN_DIR from its checkpoint, exactly where it stopped",
    )
    files.add_argument("--no-record", action="store_true", help="do not write a rerun recording")
    files.add_argument(
        "--checkpoint-interval",
        type=_positive_int,
        default=1000,
        help="write the checkpoint every N decisions (default 1000; always at the end)",
    )
    files.add_argument("--quiet", action="store_true", help="no progress bar")
    files.add_argument(
        "--no-regret",
        action="store_true",
        help="do not solve the optimal gait (the yardstick regret is measured against)",
    )
    train.set_defaults(handler=cmd_train)

    replay = commands.add_parser(
        "replay", help="replay a learned gait into a rerun recording", description=cmd_replay.__doc__
    )
    replay.add_argument("run_dir", metavar="RUN_DIR", help="a run folder written by crawler train")
    replay.add_argument("--decisions", type=_positive_int, default=56, help="greedy decisions to replay (default 56)")
    replay.add_argument("--output", default=None, help="recording file (default RUN_DIR/replay.rrd)")
    replay.add_argument("--spawn", action="store_true", help="open the native rerun viewer (needs a display)")
    replay.add_argument("--web", action="store_true", help="serve rerun's web viewer on localhost")
    replay.add_argument("--video", metavar="FILE", default=None, help="also write an .mp4 (or .gif) of the gait")
    replay.set_defaults(handler=cmd_replay)

    optimal = commands.add_parser(
        "optimal", help="the optimal gait (the yardstick), its real speed, γ table", description=cmd_optimal.__doc__
    )
    optimal.add_argument(
        "--walk-decisions",
        type=_positive_int,
        default=6000,
        help="length of the exploratory walk that measures the model (default 6000)",
    )
    optimal.add_argument("--seed", type=_non_negative_int, default=0, help="seed of the walk (default 0)")
    optimal.add_argument("--no-cache", action="store_true", help="solve again even if a cached result exists")
    optimal.add_argument("--json", action="store_true", help="print the whole result as JSON")
    _add_env_arguments(optimal)
    optimal.set_defaults(handler=cmd_optimal)

    compare = commands.add_parser(
        "compare", help="agents x seeds with confidence intervals, CSV and PNG", description=cmd_compare.__doc__
    )
    compare.add_argument(
        "--agents", default="rmax,explore,qlearning", help="comma-separated agents (default rmax,explore,qlearning)"
    )
    compare.add_argument("--seeds", type=_positive_int, default=20, help="seeds per agent (default 20)")
    compare.add_argument(
        "--first-seed", type=_non_negative_int, default=0, help="seeds are first-seed, first-seed+1, … (default 0)"
    )
    compare.add_argument(
        "--decisions", type=_positive_int, default=10000, help="decisions per run: the budget (default 10000)"
    )
    compare.add_argument(
        "--eval-interval",
        type=_positive_int,
        default=100,
        help="evaluate the greedy policy every N decisions (default 100)",
    )
    compare.add_argument(
        "--threshold", type=float, default=0.9, help="fraction of the optimal speed that counts as learnt (default 0.9)"
    )
    compare.add_argument(
        "--jobs", type=_positive_int, default=os.cpu_count() or 1, help="worker processes (default: one per CPU)"
    )
    compare.add_argument(
        "--set",
        action="append",
        metavar="AGENT.NAME=VALUE",
        help="an agent hyperparameter, e.g. --set qlearning.epsilon=0.5 (repeatable)",
    )
    compare.add_argument(
        "--output-dir",
        default=None,
        help="folder for results.csv, curves.png, summary.md (default logs/compare-<time>/)",
    )
    _add_env_arguments(compare)
    compare.set_defaults(handler=cmd_compare)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.handler
    from learners import LearnerConfigError

    try:
        return handler(args)
    except (CrawlerError, LearnerConfigError) as exc:
        sys.stderr.write(f"crawler {args.command}: error: {exc}\n")
        return EXIT_USAGE
    except BrokenPipeError:  # output piped into `head` and the like: not an error of ours
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:  # outside a training loop (which saves and exits by itself): nothing to keep
        sys.stderr.write(f"crawler {args.command}: interrupted\n")
        return EXIT_SIGINT


if __name__ == "__main__":
    sys.exit(main())
