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
from dexvil.shifts import LEVELS, parse_factors
from dexvil.cli_args import add_flags, build, worker_count
from dexvil.cli_train import add_train_parser, config_defaults, named_algorithm
from dexvil.command_options import CollectConfig, EvalOptions, ExpertEvalOptions, RenderOptions
from dexvil.errors import ConfigError, DexvilError
from dexvil.experts.manifest import DEFAULT_VARIANT, expert_variants
from dexvil.interrupts import interrupts_kept
from dexvil.tasks import TASKS
from dexvil.workers import EXECUTOR_VARIABLE, EXECUTORS, available_cores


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

    for task in args.task or list(TASKS):
        path = fetch_expert(task, args.variant, source=args.source, force=args.force)
        print(f"{args.variant} {task}: {path}")
    return 0


def _experts_import(args: argparse.Namespace) -> int:
    from dexvil.experts import import_expert

    path = import_expert(args.file, args.task, variant=args.variant, trust=args.trust)
    print(f"imported {args.file} as the {path.parent.name} {args.task} expert: {path}")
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

    report = export_lerobot(Path(args.dataset), Path(args.out), cameras=tuple(args.camera) if args.camera else None)
    print(f"{report.path}: LeRobot v3.0 dataset, {report.episodes} episodes, {report.frames} frames at {report.fps} fps, "
          f"videos of {', '.join(report.cameras)}, in {report.seconds:.1f} s")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from dexvil.plots import plot_reproduction
    from dexvil.reproduce import reproduce

    if args.experiment == "robustness":
        from dexvil.robustness import robustness

        for path in robustness(Path(args.out), episodes=args.episodes, factors=parse_factors(args.factors),
                               levels=tuple(args.levels), workers=args.workers):
            print(path)
        return 0

    results = reproduce(args.experiment, tuple(args.tasks), args.seeds, args.budget, Path(args.out),
                        executor=os.environ.get(EXECUTOR_VARIABLE) or "local", gpus_per_run=args.gpus_per_run,
                        views=tuple(args.views))
    for result in results:
        print(f"{result['task']:<9} {result['name']:<22} seed {result['seed']}: success {result['success_rate']:.2f} "
              f"({result['wall_seconds']:.0f} s)")
    for path in plot_reproduction(Path(args.out)):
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

    if len(args.run) > 1:
        if not args.out:
            raise ConfigError("Comparing several runs needs --out: the PNG path of the comparison.")
        print(plot_comparison([Path(run) for run in args.run], Path(args.out)))
        return 0
    run = Path(args.run[0])
    if not (run / METRICS).is_file() and run.is_dir():
        for path in plot_reproduction(run):
            print(path)
        return 0
    print(plot_learning_curve(run, Path(args.out) if args.out else None))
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
    fetch.add_argument("--task", action="append", choices=list(TASKS), help="task to fetch (repeatable; default: all)")
    _variant_argument(fetch)
    _source_argument(fetch)
    fetch.add_argument("--force", action="store_true", help="fetch again even if a valid copy is cached")
    fetch.set_defaults(handler=_experts_fetch)

    importer = experts_commands.add_parser("import", help="convert a local mjrl policy pickle (read safely)")
    importer.add_argument("file", type=Path, help="the .pickle file")
    importer.add_argument("--task", required=True, choices=list(TASKS), help="the task the policy solves")
    importer.add_argument(
        "--variant", help="name to store it under (default: its manifest variant, or 'custom' with --trust)"
    )
    importer.add_argument("--trust", action="store_true", help="accept a file whose sha256 is not in the manifest")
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
    export.add_argument("dataset", help="HDF5 dataset")
    export.add_argument("--format", required=True, choices=("lerobot",),
                        help="lerobot: a LeRobotDataset folder (parquet rows, one MP4 per camera, meta/)")
    export.add_argument("--out", required=True, help="folder to create (an existing one is refused)")
    _camera_argument(export, "camera to export (repeatable; default: all cameras of the dataset)")
    export.set_defaults(handler=_dataset_export)


def _add_run_commands(commands: argparse._SubParsersAction) -> None:
    evaluate_run = commands.add_parser("eval", help="success rate of a trained run on held-out seeds")
    add_flags(evaluate_run, EvalOptions, require=True)
    _json_argument(evaluate_run)
    evaluate_run.set_defaults(handler=_eval)

    plot = commands.add_parser("plot", help="PNGs of a run (learning curve, DAgger rounds), of several runs (their "
                               "held-out success side by side) or of a `dexvil reproduce` folder (figures, Table I, "
                               "summary.md beside the paper), from their JSON files alone")
    plot.add_argument("run", nargs="+", help="run folder(s), or a `dexvil reproduce --out` folder")
    plot.add_argument("--out", help="PNG path of a run's curve (default: RUN/learning_curve.png), or of the "
                                    "comparison of several runs (required then)")
    plot.set_defaults(handler=_plot)

    from dexvil.experiments import BUDGETS, EXPERIMENTS, TABLE1_CAMERAS

    repro = commands.add_parser("reproduce", help="the paper's Fig. 4, Fig. 5 or Table I, or the few-demo protocol, "
                                "as a resumable sweep")
    repro.add_argument("experiment", choices=(*EXPERIMENTS, "robustness"),
                       help="fig4: visual RL vs BC vs DAgger; fig5: touch vs no touch (DAgger); table1: pen, the six "
                       "views (+ view_3/view_5 with the table hidden) × touch, pen's DAgger with its student and rollouts "
                       "on each view (vil_camera's cells are fig5's runs); few-demo: 10 demonstrations per task "
                       "(3D Diffusion Policy's protocol), BC of the visuomotor, diffusion and act policy classes at "
                       "84², each scored by its 5 best validation evaluations and by its final checkpoint on the test "
                       "episodes; robustness: the final students of fig4 and fig5 in --out under every visual shift "
                       "(run those first)")
    repro.add_argument("--tasks", nargs="+", default=["door", "pen"], choices=list(TASKS),
                       help="tasks of fig4/fig5 (default: door pen; table1 is pen)")
    repro.add_argument("--seeds", type=int, default=3, help="seeds per run (default: 3, the paper's)")
    repro.add_argument("--views", nargs="+", default=list(TABLE1_CAMERAS), metavar="VIEW",
                       help="table1: the views to run, of " + ", ".join(TABLE1_CAMERAS) + " (default: all; "
                       "the table shows every view run so far in --out)")
    repro.add_argument("--budget", default="cpu", choices=list(BUDGETS),
                       help="smoke: seconds (CI); cpu: about an hour per figure and task on 2 cores (default); "
                       "cpu-long: the paper's setting at 64², hours per task on 2 cores; "
                       "paper: the authors' settings (GPU)")
    repro.add_argument("--out", required=True, help="results folder; a rerun skips finished runs")
    repro.add_argument("--episodes", type=int, default=100,
                       help="robustness: test episodes per student and shift (default: 100)")
    repro.add_argument("--factors", default="all", help="robustness: the shift factors, comma-separated, or all")
    repro.add_argument("--levels", nargs="+", default=list(LEVELS), choices=LEVELS,
                       help="robustness: the shift levels (default: easy hard)")
    _workers_argument(repro, "robustness: parallel evaluation workers")
    repro.add_argument("--gpus-per-run", type=float, default=0.0,
                       help="with --executor ray: GPUs each run declares (e.g. 0.25 packs 4 runs per GPU)")
    repro.set_defaults(handler=_reproduce)

    from dexvil.demo import DemoConfig

    demo = commands.add_parser("demo", help="end to end on a small default: expert, demonstrations, BC, evaluation, video")
    add_flags(demo, DemoConfig)
    demo.set_defaults(handler=_demo)


def _camera_argument(parser: argparse.ArgumentParser, text: str) -> None:
    parser.add_argument("--camera", action="append", help=text)


def _json_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def _workers_argument(parser: argparse.ArgumentParser, text: str) -> None:
    parser.add_argument("--workers", type=worker_count, default="auto",
                        help=f"{text}: a number, or auto for this machine's cores (default: auto, {available_cores()} here)")


def _variant_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--variant", default=DEFAULT_VARIANT, choices=expert_variants(),
        help="hand_dapg: DAPG's policies (default); hand_vil: the same weights from hand_vil; "
        "hand_vil_cp: hand_vil's other checkpoints",
    )


def _source_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--source",
        help="base URL or folder laid out like shared/experts/ to fetch from "
        "(default: $DEXVIL_EXPERTS_URL, else the public URLs)",
    )
