"""The `dexvil` command line: `dexvil <command> --help` explains each flag.

Heavy modules (MuJoCo, torch) are imported inside the commands, so that
`--gl` can set MUJOCO_GL before MuJoCo reads it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Iterator, Sequence

from dexvil.cli.args import add_flags, build
from dexvil.cli.options import (
    EvalOptions,
    ExpertEvalOptions,
    ExpertFetchOptions,
    ExpertImportOptions,
    ExportOptions,
    InfoOptions,
    PlotOptions,
    RenderOptions,
    ReproduceOptions,
)
from dexvil.cli.train import add_train_parser, config_defaults, named_algorithm, stored_settings
from dexvil.core.choices import GLBackend, names
from dexvil.core.config import CollectConfig
from dexvil.core.errors import ConfigError, DexvilError
from dexvil.core.interrupts import interrupts_kept
from dexvil.core.registry import resolve
from dexvil.core.shifts import parse_factors
from dexvil.core.tasks import TASKS, describe_tasks, load_plugins
from dexvil.execution.workers import EXECUTOR_VARIABLE, EXECUTORS


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        load_plugins()  # their algorithms, policy classes, encoders, tasks and formats become flags and choices
        parser = _parser()
        argv = named_algorithm(argv)
        args = parser.parse_args(argv)
        stored = stored_settings(args)
        if stored:
            parser.algorithm_parsers[args.algorithm].set_defaults(**config_defaults(stored, args.algorithm))
            args = parser.parse_args(argv)
    except DexvilError as error:
        print(f"dexvil: error: {error}", file=sys.stderr)
        return 2
    args.argv, args.entry_point = argv, main
    if not hasattr(args, "handler"):
        parser.print_help()
        return 2
    settings = {"MUJOCO_GL": args.gl, EXECUTOR_VARIABLE: args.executor, "RAY_ADDRESS": args.ray_address}
    try:
        with interrupts_kept(), _environment({key: value for key, value in settings.items() if value}):
            return args.handler(args) or 0
    except KeyboardInterrupt as interrupt:
        print(f"dexvil: {interrupt or 'interrupted.'}", file=sys.stderr)
        return 130
    except DexvilError as error:
        print(f"dexvil: error: {error}", file=sys.stderr)
        return 2


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables for one command (its worker processes inherit them), then restore the caller's."""
    saved = {key: os.environ.get(key) for key in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


# ------------------------------------------------------------------- commands
def _tasks(args: argparse.Namespace) -> int:
    print(describe_tasks())
    return 0


def _experts_list(args: argparse.Namespace) -> int:
    from dexvil.experts import cache_dir, expert_files, expert_path

    print(f"cache: {cache_dir() / 'experts'}")
    for entry in expert_files():
        cached = "cached" if expert_path(entry.task, entry.variant).is_file() else "-"
        print(f"{entry.variant:<12} {entry.task:<9} {cached:<7} {entry.sha256[:16]}…  {entry.url}")
    return 0


def _experts_fetch(args: argparse.Namespace) -> int:
    from dexvil.experts import fetch_expert

    options = build(ExpertFetchOptions, args)
    for task in options.tasks or list(TASKS):
        path = fetch_expert(task, options.variant, source=options.source, force=options.force)
        print(f"{options.variant} {task}: {path}")
    return 0


def _experts_import(args: argparse.Namespace) -> int:
    from dexvil.experts import import_expert

    options = build(ExpertImportOptions, args)
    path = import_expert(options.file, options.task, variant=options.variant, trust=options.trust)
    print(f"imported {options.file} as the {path.parent.name} {options.task} expert: {path}")
    return 0


def _experts_eval(args: argparse.Namespace) -> int:
    from dexvil.jobs.evaluate import describe_report, expert_report

    options = build(ExpertEvalOptions, args)
    report = expert_report(options.task, options.variant, options.episodes, seed=options.seed,
                           workers=options.workers, progress=not args.json, horizon=options.horizon,
                           source=options.source)
    print(json.dumps(report) if args.json else describe_report(report))
    return 0


def _demo(args: argparse.Namespace) -> int:
    from dexvil.experiments.demo import DemoConfig, run_demo

    run_demo(build(DemoConfig, args))
    return 0


def _collect(args: argparse.Namespace) -> int:
    from dexvil.jobs.collect import collect

    config = build(CollectConfig, args)
    print(collect(config).describe(config))
    return 0


def _render(args: argparse.Namespace) -> int:
    from dexvil.jobs.render import rerender

    options = build(RenderOptions, args)
    written = rerender(options.dataset, options.out, options.cameras, options.size, quality=options.quality,
                       workers=options.workers, compression=options.compression)
    print(f"{options.out}: {written} episodes rendered from {', '.join(options.cameras)} at "
          f"{options.size}×{options.size}")
    return 0


def _dataset_info(args: argparse.Namespace) -> int:
    from dexvil.data.inspect import inspect_dataset

    info = inspect_dataset(build(InfoOptions, args).path)
    print(json.dumps(info.as_dict()) if args.json else info.describe())
    return 1 if info.broken and not args.json else 0


def _dataset_export(args: argparse.Namespace) -> int:
    from dexvil.export import export_dataset

    options = build(ExportOptions, args)
    print(export_dataset(options.dataset, options.format, options.out, cameras=options.cameras or None).describe())
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from dexvil.experiments.plots import plot_reproduction
    from dexvil.experiments.reproduce import describe_result, reproduce

    options = build(ReproduceOptions, args)
    if options.experiment == "robustness":
        from dexvil.experiments.robustness import robustness

        for path in robustness(options.out, episodes=options.episodes, factors=parse_factors(options.factors),
                               levels=options.levels, workers=options.workers):
            print(path)
        return 0
    results = reproduce(options.experiment, options.tasks, options.seeds, options.budget, options.out,
                        executor=os.environ.get(EXECUTOR_VARIABLE) or "local", gpus_per_run=options.gpus_per_run,
                        views=options.views, names=options.runs)
    for result in results:
        print(describe_result(result))
    for path in plot_reproduction(options.out):
        print(path)
    return 0


def _eval(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from dexvil.jobs.evaluate import describe_report, evaluate_run, record_video
    from dexvil.networks.policy import StudentPolicy, read_run_config

    options = build(EvalOptions, args)
    config = read_run_config(options.run)
    shift = parse_factors(options.shift)
    report = evaluate_run(options.run, options.episodes, seed=options.seed, workers=options.workers,
                          progress=not args.json, shift=shift, shift_level=options.level)
    if options.video:
        env = replace(config.env, shift=shift, shift_level=options.level)
        seeds = range(options.seed, options.seed + options.video_episodes)
        report["video"] = str(record_video(env, StudentPolicy.load(options.run), seeds, options.video))
    print(json.dumps(report) if args.json else describe_report(report))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from dexvil.data.metrics import DAGGER_ROUNDS, METRICS
    from dexvil.experiments.plots import (
        plot_comparison,
        plot_dagger_curve,
        plot_learning_curve,
        plot_reproduction,
    )

    options = build(PlotOptions, args)
    if len(options.runs) > 1:
        if not options.out:
            raise ConfigError("Comparing several runs needs --out: the PNG path of the comparison.")
        print(plot_comparison(list(options.runs), options.out))
        return 0
    run = options.runs[0]
    if not (run / METRICS).is_file() and run.is_dir():
        for path in plot_reproduction(run):
            print(path)
        return 0
    print(plot_learning_curve(run, options.out))
    if (run / DAGGER_ROUNDS).is_file():
        print(plot_dagger_curve(run))
    return 0


# --------------------------------------------------------------------- parser
GROUPS = {"experts": "fetch, import and evaluate the compact-state experts", "dataset": "inspect and export datasets"}
COMMANDS = (
    # (command, help, its options dataclass, handler, whether it has --json)
    ("tasks", "list the tasks, horizons, success rules and cameras", None, _tasks, False),
    ("experts list", "the manifest of published experts and what is cached", None, _experts_list, False),
    ("experts fetch", "download, verify (sha256) and convert experts to safetensors", ExpertFetchOptions,
     _experts_fetch, False),
    ("experts import", "convert a local mjrl policy pickle (read safely)", ExpertImportOptions, _experts_import, False),
    ("experts eval", "success rate of an expert (no rendering)", ExpertEvalOptions, _experts_eval, True),
    ("collect", "expert demonstrations into an HDF5 dataset (parallel, resumable)", CollectConfig, _collect, False),
    ("render", "re-render a dataset's sim states from other cameras or sizes", RenderOptions, _render, False),
    ("dataset info", "episodes, frames, success, cameras, bytes per frame, broken episodes", InfoOptions,
     _dataset_info, True),
    ("dataset export", "write a dataset in another library's format (LeRobot v3.0, or a registered one)", ExportOptions, _dataset_export,
     False),
    ("train", None, None, None, False),  # one subcommand per algorithm: dexvil.cli.train
    ("eval", "success rate of a trained run on held-out seeds", EvalOptions, _eval, True),
    ("plot", "PNGs of a run (learning curve, DAgger rounds), of several runs (their held-out success side by side) "
     "or of a `dexvil reproduce` folder (figures, Table I, summary.md beside the paper), from their JSON files alone",
     PlotOptions, _plot, False),
    ("reproduce", "the paper's Fig. 4, Fig. 5 or Table I, the few-demo protocol, domain-randomised students or the "
     "robustness table, as a resumable sweep",
     ReproduceOptions, _reproduce, False),
    ("demo", "end to end on a small default: expert, demonstrations, BC, evaluation, video", "dexvil.experiments.demo:DemoConfig",
     _demo, False),
)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dexvil", description="Deep visuomotor policies for the Adroit hand, learned by imitation."
    )
    parser.add_argument("--gl", choices=names(GLBackend),
                        help="OpenGL backend for MuJoCo rendering (default: $MUJOCO_GL, else egl without a display)")
    parser.add_argument("--executor", choices=EXECUTORS,
                        help=f"where rollouts run (collect, render, eval, DAgger): local processes, or one Ray actor "
                        f"per worker (needs dexvil[ray]); default: ${EXECUTOR_VARIABLE}, else local")
    parser.add_argument("--ray-address", help="Ray cluster to join with --executor ray (default: start a local one)")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")
    groups: dict[str, argparse._SubParsersAction] = {}
    for name, text, options, handler, prints_json in COMMANDS:
        if name == "train":
            parser.algorithm_parsers = add_train_parser(commands)
            continue
        group, _, command = name.rpartition(" ")
        if group and group not in groups:
            groups[group] = commands.add_parser(group, help=GROUPS[group]).add_subparsers(
                title=f"{group} commands", metavar="COMMAND")
        command_parser = (groups[group] if group else commands).add_parser(command, help=text)
        if options is not None:
            add_flags(command_parser, resolve(options), require=True)
        if prints_json:
            command_parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
        command_parser.set_defaults(handler=handler)
    return parser
