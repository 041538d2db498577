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
from pathlib import Path

from dexvil.choices import GLBackend, names
from dexvil.shifts import parse_factors
from dexvil.cli_args import add_flags, build
from dexvil.cli_train import add_train_parser, config_defaults, named_algorithm
from dexvil.command_options import (
    CollectConfig,
    EvalOptions,
    ExpertEvalOptions,
    ExpertFetchOptions,
    ExpertImportOptions,
    ExportOptions,
    PlotOptions,
    RenderOptions,
    ReproduceOptions,
)
from dexvil.errors import ConfigError, DexvilError
from dexvil.interrupts import interrupts_kept
from dexvil.tasks import TASKS
from dexvil.workers import EXECUTOR_VARIABLE, EXECUTORS


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    parser = _parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        argv = named_algorithm(argv)
        args = parser.parse_args(argv)
        if getattr(args, "config", None):
            parser.algorithm_parsers[args.algorithm].set_defaults(**config_defaults(args.config, args.algorithm))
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
    print(f"{'task':<9} {'gymnasium-robotics id':<29} {'horizon':>7} {'success':>9}  cameras")
    for spec in TASKS.values():
        print(
            f"{spec.name:<9} {spec.env_id:<29} {spec.horizon:>7} {'>' + str(spec.success_steps) + ' steps':>9}"
            f"  {', '.join(spec.cameras)}"
        )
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
    from dexvil.evaluate import evaluate_expert

    options = build(ExpertEvalOptions, args)
    summary, results = evaluate_expert(options.task, options.variant, options.episodes, seed=options.seed,
                                       workers=options.workers, progress=not args.json, horizon=options.horizon,
                                       source=options.source)
    report = {"task": options.task, "variant": options.variant, "horizon": options.horizon or TASKS[options.task].horizon,
              "seeds": [options.seed, options.seed + options.episodes - 1], **summary.as_dict(),
              "per_episode": [vars(r) for r in results]}
    if args.json:
        print(json.dumps(report))
    else:
        low, high = summary.success_ci95
        print(f"{options.task} ({options.variant}, horizon {report['horizon']}): success {summary.success_rate:.2f} "
              f"(95% CI {low:.2f}-{high:.2f}) over {summary.episodes} episodes, mean return "
              f"{summary.mean_return:.1f}, {summary.seconds_per_episode:.2f} s/episode")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from dexvil.demo import DemoConfig, run_demo

    run_demo(build(DemoConfig, args))
    return 0


def _collect(args: argparse.Namespace) -> int:
    from dexvil.collect import collect

    config = build(CollectConfig, args)
    report = collect(config)
    rate = "n/a" if report.source_success_rate is None else f"{report.source_success_rate:.2f}"
    rejected = f", {report.rejected} rejected by --only-success" if config.only_success else ""
    print(
        f"{report.path}: {report.episodes}/{config.episodes} episodes finished, {report.kept} kept{rejected}; "
        f"this run recorded {report.recorded_now} episodes, "
        f"{report.frames_now} frames in {report.seconds:.1f} s ({report.frames_per_second:.0f} frames/s), "
        f"expert success {rate}; file {report.path.stat().st_size / 2**20:.1f} MiB"
    )
    return 0


def _render(args: argparse.Namespace) -> int:
    from dexvil.rerender import rerender

    options = build(RenderOptions, args)
    written = rerender(options.dataset, options.out, options.cameras, options.size, quality=options.quality,
                       workers=options.workers, compression=options.compression)
    print(f"{options.out}: {written} episodes rendered from {', '.join(options.cameras)} at "
          f"{options.size}×{options.size}")
    return 0


def _dataset_info(args: argparse.Namespace) -> int:
    from dexvil.data.inspect import inspect_dataset

    info = inspect_dataset(Path(args.path))
    if args.json:
        print(json.dumps(info.as_dict()))
        return 0
    rate = "n/a" if info.source_success_rate is None else f"{info.source_success_rate:.2f}"
    print(f"{info.path} ({info.file_bytes / 2**20:.1f} MiB)")
    print(f"  task {info.task}, cameras {', '.join(info.cameras)}, {info.size}×{info.size} px, quality {info.quality}")
    print(f"  episodes {info.episodes} (train {info.train_episodes}, valid {info.valid_episodes}), "
          f"rejected {info.rejected_episodes}, frames {info.frames} per camera, source success {rate}")
    for camera, stored in info.bytes_per_frame.items():
        print(f"  {camera}: {stored:.0f} bytes per frame on disk ({info.raw_bytes_per_frame} raw, "
              f"{info.raw_bytes_per_frame / stored if stored else 0:.1f}× smaller)")
    for name, problem in info.broken.items():
        print(f"  broken: {name}: {problem}")
    return 1 if info.broken else 0


def _dataset_export(args: argparse.Namespace) -> int:
    from dexvil.export.lerobot import export_lerobot

    options = build(ExportOptions, args)
    report = export_lerobot(options.dataset, options.out, cameras=options.cameras or None)
    print(f"{report.path}: LeRobot v3.0 dataset, {report.episodes} episodes, {report.frames} frames at {report.fps} fps, "
          f"videos of {', '.join(report.cameras)}, in {report.seconds:.1f} s")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from dexvil.plots import plot_reproduction
    from dexvil.reproduce import reproduce

    options = build(ReproduceOptions, args)
    if options.experiment == "robustness":
        from dexvil.robustness import robustness

        for path in robustness(options.out, episodes=options.episodes, factors=parse_factors(options.factors),
                               levels=options.levels, workers=options.workers):
            print(path)
        return 0
    results = reproduce(options.experiment, options.tasks, options.seeds, options.budget, options.out,
                        executor=os.environ.get(EXECUTOR_VARIABLE) or "local", gpus_per_run=options.gpus_per_run,
                        views=options.views)
    for result in results:
        print(f"{result['task']:<9} {result['name']:<22} seed {result['seed']}: success {result['success_rate']:.2f} "
              f"({result['wall_seconds']:.0f} s)")
    for path in plot_reproduction(options.out):
        print(path)
    return 0


def _eval(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from dexvil.evaluate import evaluate_run, record_video
    from dexvil.policy import StudentPolicy, read_run_config

    options = build(EvalOptions, args)
    config = read_run_config(options.run)
    shift = parse_factors(options.shift)
    report = evaluate_run(options.run, options.episodes, seed=options.seed, workers=options.workers,
                          progress=not args.json, shift=shift, shift_level=options.level)
    if options.video:
        env = replace(config.env, shift=shift, shift_level=options.level)
        seeds = range(options.seed, options.seed + options.video_episodes)
        report["video"] = str(record_video(env, StudentPolicy.load(options.run), seeds, options.video))
    if args.json:
        print(json.dumps(report))
    else:
        low, high = report["success_ci95"]
        shifted = f" under {'+'.join(shift)} ({options.level})" if shift else ""
        print(f"{options.run} on {config.env.task}{shifted}: success {report['success_rate']:.2f} (95% CI {low:.2f}-"
              f"{high:.2f}) over {report['episodes']} held-out episodes, mean return {report['mean_return']:.1f}, "
              f"{report['seconds_per_episode']:.2f} s/episode" + (f"; video: {report['video']}" if options.video else ""))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from dexvil.metrics import DAGGER_ROUNDS, METRICS
    from dexvil.plots import plot_comparison, plot_dagger_curve, plot_learning_curve, plot_reproduction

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
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dexvil", description="Deep visuomotor policies for the Adroit hand, learned by imitation."
    )
    parser.add_argument(
        "--gl", choices=names(GLBackend),
        help="OpenGL backend for MuJoCo rendering (default: $MUJOCO_GL, else egl without a display)",
    )
    parser.add_argument(
        "--executor", choices=EXECUTORS,
        help=f"where rollouts run (collect, render, eval, DAgger): local processes, or one Ray actor per worker "
        f"(needs dexvil[ray]); default: ${EXECUTOR_VARIABLE}, else local",
    )
    parser.add_argument("--ray-address", help="Ray cluster to join with --executor ray (default: start a local one)")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")

    tasks = commands.add_parser("tasks", help="list the tasks, horizons, success rules and cameras")
    tasks.set_defaults(handler=_tasks)
    _add_expert_commands(commands)
    _add_data_commands(commands)
    parser.algorithm_parsers = add_train_parser(commands)
    _add_run_commands(commands)
    return parser


def _add_expert_commands(commands: argparse._SubParsersAction) -> None:
    experts = commands.add_parser("experts", help="fetch, import and evaluate the compact-state experts")
    experts_commands = experts.add_subparsers(title="experts commands", metavar="COMMAND")

    listing = experts_commands.add_parser("list", help="the manifest of published experts and what is cached")
    listing.set_defaults(handler=_experts_list)

    fetch = experts_commands.add_parser("fetch", help="download, verify (sha256) and convert experts to safetensors")
    add_flags(fetch, ExpertFetchOptions, require=True)
    fetch.set_defaults(handler=_experts_fetch)

    importer = experts_commands.add_parser("import", help="convert a local mjrl policy pickle (read safely)")
    add_flags(importer, ExpertImportOptions, require=True)
    importer.set_defaults(handler=_experts_import)

    evaluate = experts_commands.add_parser("eval", help="success rate of an expert (no rendering)")
    add_flags(evaluate, ExpertEvalOptions, require=True)
    _json_argument(evaluate)
    evaluate.set_defaults(handler=_experts_eval)


def _add_data_commands(commands: argparse._SubParsersAction) -> None:
    collect = commands.add_parser("collect", help="expert demonstrations into an HDF5 dataset (parallel, resumable)")
    add_flags(collect, CollectConfig, require=True)
    collect.set_defaults(handler=_collect)

    render = commands.add_parser("render", help="re-render a dataset's sim states from other cameras or sizes")
    add_flags(render, RenderOptions, require=True)
    render.set_defaults(handler=_render)

    dataset = commands.add_parser("dataset", help="inspect datasets")
    dataset_commands = dataset.add_subparsers(title="dataset commands", metavar="COMMAND")
    info = dataset_commands.add_parser("info", help="episodes, frames, success, cameras, bytes per frame, broken episodes")
    info.add_argument("path", help="HDF5 dataset")
    _json_argument(info)
    info.set_defaults(handler=_dataset_info)
    export = dataset_commands.add_parser("export", help="write a dataset in another library's format (LeRobot v3.0)")
    add_flags(export, ExportOptions, require=True)
    export.set_defaults(handler=_dataset_export)


def _add_run_commands(commands: argparse._SubParsersAction) -> None:
    evaluate_run = commands.add_parser("eval", help="success rate of a trained run on held-out seeds")
    add_flags(evaluate_run, EvalOptions, require=True)
    _json_argument(evaluate_run)
    evaluate_run.set_defaults(handler=_eval)

    plot = commands.add_parser("plot", help="PNGs of a run (learning curve, DAgger rounds), of several runs (their "
                               "held-out success side by side) or of a `dexvil reproduce` folder (figures, Table I, "
                               "summary.md beside the paper), from their JSON files alone")
    add_flags(plot, PlotOptions, require=True)
    plot.set_defaults(handler=_plot)

    repro = commands.add_parser("reproduce", help="the paper's Fig. 4, Fig. 5 or Table I, or the few-demo protocol, "
                                "as a resumable sweep")
    add_flags(repro, ReproduceOptions, require=True)
    repro.set_defaults(handler=_reproduce)

    from dexvil.demo import DemoConfig

    demo = commands.add_parser("demo", help="end to end on a small default: expert, demonstrations, BC, evaluation, video")
    add_flags(demo, DemoConfig)
    demo.set_defaults(handler=_demo)


def _json_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
