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

from dexvil.errors import DexvilError
from dexvil.experts.manifest import DEFAULT_VARIANT, VARIANTS
from dexvil.tasks import TASKS
from dexvil.workers import EXECUTOR_VARIABLE, EXECUTORS, available_cores


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    parser = _parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    if not hasattr(args, "handler"):
        parser.print_help()
        return 2
    settings = {"MUJOCO_GL": args.gl, EXECUTOR_VARIABLE: args.executor, "RAY_ADDRESS": args.ray_address}
    try:
        with _environment({key: value for key, value in settings.items() if value}):
            return args.handler(args) or 0
    except KeyboardInterrupt as interrupt:
        print(f"dexvil: {interrupt or 'interrupted.'}", file=sys.stderr)
        return 130
    except (DexvilError, ValueError, OSError) as error:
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
    from dexvil.experts import MANIFEST, cache_dir, expert_path

    print(f"cache: {cache_dir() / 'experts'}")
    for entry in MANIFEST:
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
    from dexvil.evaluate import summarize
    from dexvil.experts import load_expert
    from dexvil.rollout import EnvConfig, run_episodes

    expert = load_expert(args.task, args.variant, source=args.source)
    config = EnvConfig(task=args.task, camera=None, horizon=args.horizon)
    seeds = range(args.seed, args.seed + args.episodes)
    results = run_episodes(
        config, expert, seeds, workers=args.workers, progress=not args.json, description=f"{args.task} expert"
    )
    summary = summarize(results)
    report = {
        "task": args.task,
        "variant": args.variant,
        "horizon": args.horizon or TASKS[args.task].horizon,
        "seeds": [args.seed, args.seed + args.episodes - 1],
        **summary.as_dict(),
        "per_episode": [vars(r) for r in results],
    }
    if args.json:
        print(json.dumps(report))
    else:
        low, high = summary.success_ci95
        print(
            f"{args.task} ({args.variant}, horizon {report['horizon']}): success {summary.success_rate:.2f} "
            f"(95% CI {low:.2f}-{high:.2f}) over {summary.episodes} episodes, mean return "
            f"{summary.mean_return:.1f}, {summary.seconds_per_episode:.2f} s/episode"
        )
    return 0


def _demo(args: argparse.Namespace) -> int:
    import shutil
    import time

    from dexvil.algos.bc import TrainConfig, train_bc
    from dexvil.collect import CollectConfig, collect
    from dexvil.evaluate import record_video
    from dexvil.experts import load_expert
    from dexvil.plots import plot_learning_curve
    from dexvil.policy import StudentPolicy, read_run_config

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    print(f"[1/5] fetching and verifying the {args.task} expert")
    load_expert(args.task)
    dataset = out / f"{args.task}_{args.size}px.hdf5"
    print(f"[2/5] collecting {args.demos} expert demonstrations at {args.size}×{args.size} into {dataset}")
    collected = collect(CollectConfig(task=args.task, episodes=args.demos, out=dataset, size=args.size,
                                      workers=args.workers))
    run = out / "bc_run"
    shutil.rmtree(run, ignore_errors=True)
    print(f"[3/5] behaviour cloning (the paper's network, 3 frames, touch + proprio), {args.epochs} epochs, "
          f"then the student on {args.eval_episodes} held-out episodes (seeds 10000+)")
    trained = train_bc(dataset=dataset, out=run, config=TrainConfig(
        epochs=args.epochs, max_minutes=args.minutes, seed=args.seed, eval_episodes=args.eval_episodes,
        eval_workers=args.workers))
    print("[4/5] writing the video and the learning curve")
    config = read_run_config(run)
    student = StudentPolicy.load(run)
    video = record_video(config.env, student, range(10000, 10000 + 3), out / f"{args.task}_student.mp4")
    curve = plot_learning_curve(run, out / "learning_curve.png")
    low, high = trained.success_ci95
    minutes = (time.perf_counter() - start) / 60
    paragraph = (
        f"dexvil demo: a visuomotor policy for {args.task} learned by behaviour cloning from "
        f"{collected.kept} expert demonstrations ({args.size}×{args.size} vil_camera frames, 3-frame stacks, "
        f"proprioception and binary touch). After {trained.epochs} epochs ({trained.train_seconds / 60:.1f} min of "
        f"training on {'the GPU' if config.train.get('device') == 'cuda' else 'this machine'}), the student succeeds on "
        f"{trained.success_rate:.0%} of {trained.eval_episodes} held-out episodes (95% CI {low:.0%}-{high:.0%}); the "
        f"expert it imitates succeeds on {collected.source_success_rate or 1.0:.0%} of its demonstrations. "
        f"The whole demo took {minutes:.1f} min. Video: {video}; learning curve: {curve}; run: {run}."
    )
    (out / "summary.md").write_text(paragraph + "\n")
    (out / "summary.json").write_text(json.dumps({
        "task": args.task, "demos": collected.kept, "size": args.size, "epochs": trained.epochs,
        "train_seconds": trained.train_seconds, "success_rate": trained.success_rate,
        "success_ci95": trained.success_ci95, "episodes": trained.eval_episodes, "minutes": minutes}, indent=2) + "\n")
    print(f"[5/5] summary (also in {out / 'summary.md'}):")
    print(paragraph)
    return 0


def _collect(args: argparse.Namespace) -> int:
    from dexvil.collect import CollectConfig, collect

    config = CollectConfig(
        task=args.task, episodes=args.episodes, out=Path(args.out), cameras=tuple(args.camera or ["vil_camera"]),
        size=args.size, quality=args.quality, workers=args.workers, seed=args.seed, action_noise=args.action_noise,
        only_success=args.only_success, variant=args.variant, compression=args.compression,
    )
    report = collect(config)
    rate = "n/a" if report.source_success_rate is None else f"{report.source_success_rate:.2f}"
    rejected = f", {report.rejected} rejected by --only-success" if args.only_success else ""
    print(
        f"{report.path}: {report.episodes}/{args.episodes} episodes finished, {report.kept} kept{rejected}; "
        f"this run recorded {report.recorded_now} episodes, "
        f"{report.frames_now} frames in {report.seconds:.1f} s ({report.frames_per_second:.0f} frames/s), "
        f"expert success {rate}; file {report.path.stat().st_size / 2**20:.1f} MiB"
    )
    return 0


def _render(args: argparse.Namespace) -> int:
    from dexvil.rerender import rerender

    written = rerender(
        Path(args.dataset), Path(args.out), tuple(args.camera), args.size, quality=args.quality,
        workers=args.workers, compression=args.compression,
    )
    print(f"{args.out}: {written} episodes rendered from {', '.join(args.camera)} at {args.size}×{args.size}")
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


def _train(args: argparse.Namespace) -> int:
    from dexvil.algos.bc import PolicyOptions, TrainConfig, train_bc
    from dexvil.algos.beta import BetaSchedule
    from dexvil.algos.dagger import DaggerConfig, run_dagger

    options = PolicyOptions(camera=args.camera, frames=args.frames, fusion=args.fusion, touch=not args.no_touch,
                            proprio=not args.no_proprio, loss=args.loss, encoder=args.encoder,
                            keypoints=args.keypoints)
    config = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, device=args.device,
                         precision=args.precision, augment=args.augment, sampler=args.sampler,
                         window=args.window, eval_every=args.eval_every,
                         eval_episodes=args.eval_episodes, eval_workers=args.workers, eval_seed=args.eval_seed,
                         seed=args.seed, max_minutes=args.max_minutes, compile=args.compile,
                         tensorboard=args.log == "tensorboard")
    if args.algo == "dagger":
        if not args.task:
            raise ValueError("--algo dagger needs --task (the expert labels the student's states).")
        dagger = DaggerConfig(
            task=args.task, rounds=args.rounds, episodes_per_round=args.episodes_per_round,
            epochs_per_round=args.epochs_per_round, first_epochs=args.first_epochs,
            schedule=BetaSchedule(beta0=args.beta0, decay=args.beta_decay, kind=args.beta_schedule),
            size=args.size, camera=args.camera or "vil_camera", workers=args.workers, seed=args.seed,
            eval_episodes=args.eval_episodes or 50, eval_seed=args.eval_seed)
        history = run_dagger(config=dagger, out=Path(args.out), options=options, train=config,
                             init_dataset=Path(args.init_dataset) if args.init_dataset else None,
                             init_checkpoint=Path(args.init_checkpoint) if args.init_checkpoint else None)
        last = history[-1]
        print(f"{args.out}: {len(history)} DAgger rounds, {last['trajectories']} trajectories, "
              f"student success {last['success_rate']:.2f} after the last round")
        return 0
    if args.algo == "visual-rl":
        return _train_visual_rl(args, options)
    if args.ddp > 1 and "WORLD_SIZE" not in os.environ:
        from dexvil.distributed import launch

        if args.algo != "bc":
            raise ValueError("--ddp trains BC runs; DAgger and visual RL run in one training process.")
        if args.batch_size % args.ddp:
            raise ValueError(f"--batch-size {args.batch_size} must be a multiple of the {args.ddp} DDP processes.")
        return launch(main, _without_option(args.argv, "--ddp"), args.ddp)
    if not args.dataset:
        raise ValueError("--algo bc needs --dataset (collect one with `dexvil collect`).")
    result = train_bc(dataset=Path(args.dataset), out=Path(args.out), options=options, config=config,
                      resume=args.resume)
    success = "" if result.success_rate is None else f", held-out success {result.success_rate:.2f}"
    print(f"{result.run}: {result.epochs} epochs, {result.steps} steps in {result.train_seconds:.0f} s of training, "
          f"train loss {result.train_loss:.3f}{success}")
    return 0


def _without_option(argv: list[str], option: str) -> list[str]:
    """`argv` without `option VALUE` / `option=VALUE`."""
    kept, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == option:
            skip = True
        elif not arg.startswith(option + "="):
            kept.append(arg)
    return kept


def _train_visual_rl(args: argparse.Namespace, options) -> int:
    from dexvil.algos.visual_rl import RLConfig, train_visual_rl

    if not args.task:
        raise ValueError("--algo visual-rl needs --task.")
    config = RLConfig(timesteps=args.timesteps, envs=args.envs, n_steps=args.n_steps, batch_size=args.batch_size,
                      n_epochs=args.ppo_epochs, lr=args.lr, device=args.device, eval_every=args.eval_every,
                      eval_episodes=args.eval_episodes, eval_workers=args.workers, eval_seed=args.eval_seed,
                      seed=args.seed, max_minutes=args.max_minutes, tensorboard=args.log == "tensorboard")
    result = train_visual_rl(task=args.task, out=Path(args.out), size=args.size, options=options, config=config,
                             resume=args.resume)
    success = "" if result.success_rate is None else f", held-out success {result.success_rate:.2f}"
    print(f"{result.run}: {result.epochs} PPO iterations in {result.train_seconds:.0f} s{success}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from dexvil.plots import plot_reproduction
    from dexvil.reproduce import reproduce

    results = reproduce(args.experiment, tuple(args.tasks), args.seeds, args.budget, Path(args.out),
                        executor=os.environ.get(EXECUTOR_VARIABLE) or "local", gpus_per_run=args.gpus_per_run)
    for result in results:
        print(f"{result['task']:<9} {result['name']:<22} seed {result['seed']}: success {result['success_rate']:.2f} "
              f"({result['wall_seconds']:.0f} s)")
    for path in plot_reproduction(Path(args.out)):
        print(path)
    return 0


def _eval(args: argparse.Namespace) -> int:
    from dexvil.evaluate import evaluate_run, record_video
    from dexvil.policy import StudentPolicy, read_run_config

    config = read_run_config(Path(args.run))
    report = evaluate_run(Path(args.run), args.episodes, seed=args.seed, workers=args.workers, progress=not args.json)
    if args.video:
        report["video"] = str(record_video(config.env, StudentPolicy.load(Path(args.run)),
                                           range(args.seed, args.seed + args.video_episodes), Path(args.video)))
    if args.json:
        print(json.dumps(report))
    else:
        low, high = report["success_ci95"]
        print(f"{args.run} on {config.env.task}: success {report['success_rate']:.2f} (95% CI {low:.2f}-{high:.2f}) "
              f"over {report['episodes']} held-out episodes, mean return {report['mean_return']:.1f}, "
              f"{report['seconds_per_episode']:.2f} s/episode" + (f"; video: {report['video']}" if args.video else ""))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from dexvil.metrics import DAGGER_ROUNDS, METRICS
    from dexvil.plots import plot_dagger_curve, plot_learning_curve, plot_reproduction

    run = Path(args.run)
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
        "--gl", choices=("egl", "osmesa", "glfw"),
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
    evaluate.add_argument("--task", required=True, choices=list(TASKS), help="task to evaluate on")
    _variant_argument(evaluate)
    _source_argument(evaluate)
    evaluate.add_argument("--episodes", type=int, default=50, help="number of episodes (default: 50)")
    _workers_argument(evaluate, "parallel worker processes")
    evaluate.add_argument("--seed", type=int, default=0, help="seed of the first episode; episode i uses seed+i")
    evaluate.add_argument("--horizon", type=int, help="episode length in steps (default: the task's)")
    evaluate.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    evaluate.set_defaults(handler=_experts_eval)

    collect = commands.add_parser("collect", help="expert demonstrations into an HDF5 dataset (parallel, resumable)")
    collect.add_argument("--task", required=True, choices=list(TASKS), help="task to collect")
    collect.add_argument("--episodes", type=int, required=True, help="episodes to roll out; episode i uses seed+i")
    collect.add_argument("--out", required=True, help="HDF5 file to write (an existing one is resumed)")
    _camera_argument(collect, "camera to record (repeatable; default: vil_camera)")
    _image_arguments(collect)
    collect.add_argument("--seed", type=int, default=0, help="seed of episode 0 (default: 0)")
    collect.add_argument("--action-noise", type=float, default=0.0,
                         help="std of Gaussian noise added to executed actions, in [-1, 1] units (labels stay clean)")
    collect.add_argument("--only-success", action="store_true", help="keep only episodes the expert solved")
    _variant_argument(collect)
    collect.set_defaults(handler=_collect)

    render = commands.add_parser("render", help="re-render a dataset's sim states from other cameras or sizes")
    render.add_argument("--dataset", required=True, help="HDF5 dataset to read")
    render.add_argument("--out", required=True, help="HDF5 file to write (an existing one is resumed)")
    _camera_argument(render, "camera to render (repeatable)", required=True)
    _image_arguments(render)
    render.set_defaults(handler=_render)

    dataset = commands.add_parser("dataset", help="inspect datasets")
    dataset_commands = dataset.add_subparsers(title="dataset commands", metavar="COMMAND")
    info = dataset_commands.add_parser("info", help="episodes, frames, success, cameras, bytes per frame, broken episodes")
    info.add_argument("path", help="HDF5 dataset")
    info.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    info.set_defaults(handler=_dataset_info)
    export = dataset_commands.add_parser("export", help="write a dataset in another library's format (LeRobot v3.0)")
    export.add_argument("dataset", help="HDF5 dataset")
    export.add_argument("--format", required=True, choices=("lerobot",),
                        help="lerobot: a LeRobotDataset folder (parquet rows, one MP4 per camera, meta/)")
    export.add_argument("--out", required=True, help="folder to create (an existing one is refused)")
    _camera_argument(export, "camera to export (repeatable; default: all cameras of the dataset)")
    export.set_defaults(handler=_dataset_export)

    train = commands.add_parser("train", help="train a visuomotor policy: behaviour cloning, DAgger or visual RL")
    train.add_argument("--algo", default="bc", choices=("bc", "dagger", "visual-rl"),
                       help="bc: on --dataset; dagger: rounds of β-mixture rollouts labelled by the expert; "
                       "visual-rl: PPO on the task's shaped reward (needs dexvil[rl])")
    train.add_argument("--dataset", help="HDF5 dataset of demonstrations (bc)")
    train.add_argument("--out", required=True, help="run folder: config.json, metrics.jsonl, checkpoint/")
    train.add_argument("--resume", action="store_true",
                       help="bc, visual-rl: continue the run in --out from its last checkpoint (dagger always resumes)")
    train.add_argument("--epochs", type=int, default=20, help="bc: passes over the training split (default: 20)")
    train.add_argument("--batch-size", type=int, default=128, help="samples per gradient step (default: 128)")
    train.add_argument("--lr", type=float, default=3e-4, help="Adam learning rate (default: 3e-4)")
    train.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"), help="default: cuda if present")
    train.add_argument("--precision", default="auto", choices=("auto", "fp32", "bf16"),
                       help="auto: bf16 autocast on CUDA, fp32 on CPU (bf16 is slow on CPUs without AMX)")
    train.add_argument("--augment", default="none", choices=("none", "shift"),
                       help="shift: random ±4 px image shifts (DrQ); default none, as in the paper")
    train.add_argument("--sampler", default="windows", choices=("windows", "iid"),
                       help="windows: batches of runs of --window consecutive steps, each distinct frame encoded once "
                       "(default, ~3× faster with late fusion); iid: independent samples")
    train.add_argument("--window", type=int, default=16,
                       help="steps per run of the windows sampler, at most the shortest episode (default: 16)")
    train.add_argument("--eval-every", type=int, default=0, help="roll the student out every E epochs (0: at the end)")
    train.add_argument("--eval-episodes", type=int, default=0, help="held-out episodes per evaluation (0: none)")
    train.add_argument("--eval-seed", type=int, default=10000, help="first evaluation seed (default: 10000)")
    _workers_argument(train, "worker processes for evaluation and DAgger rollouts")
    train.add_argument("--seed", type=int, default=0, help="seed of initialisation and batch order")
    train.add_argument("--max-minutes", type=float, help="stop after the epoch that crosses this training time")
    train.add_argument("--camera", help="dataset camera to learn from (default: its first)")
    train.add_argument("--frames", type=int, default=3, help="frames in the stack (default: 3)")
    train.add_argument("--fusion", default="late", choices=("late", "early"),
                       help="late: shared CNN per frame (default); early: frames stacked as channels")
    train.add_argument("--no-touch", action="store_true", help="do not feed the 21 touch sensors")
    train.add_argument("--no-proprio", action="store_true", help="do not feed proprioception")
    train.add_argument("--loss", default="nll", choices=("nll", "mse"),
                       help="nll: Gaussian NLL with learned log-std (the authors'); mse")
    train.add_argument("--encoder", default="flatten", choices=("flatten", "spatial-softmax"),
                       help="flatten: the paper's CNN (default); spatial-softmax: learned keypoints' (x, y) per frame")
    train.add_argument("--keypoints", type=int, default=32, help="spatial-softmax keypoints per frame (default: 32)")
    train.add_argument("--compile", action="store_true", help="torch.compile the network")
    train.add_argument("--log", choices=("jsonl", "tensorboard"), default="jsonl",
                       help="jsonl: metrics.jsonl only (default); tensorboard: also its scalars and each evaluation's "
                            "video in RUN/tensorboard/ (pip install 'dexvil[tensorboard]')")
    train.add_argument("--ddp", type=int, default=1,
                       help="bc: train with G data-parallel processes on this machine (torch DDP: one GPU each, or "
                       "gloo on CPU); --batch-size is the global batch. Under torchrun, leave this out")
    train.add_argument("--task", choices=list(TASKS), help="dagger, visual-rl: the task (bc reads it from --dataset)")
    train.add_argument("--size", type=int, default=128,
                       help="dagger, visual-rl: camera frame size of new rollouts (default: 128)")
    dagger = train.add_argument_group("DAgger (--algo dagger)")
    dagger.add_argument("--rounds", type=int, default=10, help="rounds, round 0 included (default: 10)")
    dagger.add_argument("--episodes-per-round", type=int, default=50, help="new trajectories per round (default: 50)")
    dagger.add_argument("--epochs-per-round", type=int, default=10, help="training epochs per round (default: 10)")
    dagger.add_argument("--first-epochs", type=int, help="epochs of round 0 (default: --epochs-per-round)")
    dagger.add_argument("--beta0", type=float, default=1.0, help="β of round 0: P(expert acts) per step (default: 1)")
    dagger.add_argument("--beta-decay", type=float, default=0.2, help="β ← decay·β each round (default: 0.2)")
    dagger.add_argument("--beta-schedule", default="exponential", choices=("exponential", "linear"),
                        help="exponential: β0·decay^k (default); linear: β0 − decay·k; 0 below 0.01")
    dagger.add_argument("--init-dataset", help="use this dataset as round 0 instead of collecting expert data")
    dagger.add_argument("--init-checkpoint", help="a BC run trained on --init-dataset: round 0's student")
    rl = train.add_argument_group("visual RL (--algo visual-rl; --batch-size, --lr, --eval-every count PPO iterations)")
    rl.add_argument("--timesteps", type=int, default=200_000, help="env steps in all (default: 200000)")
    rl.add_argument("--envs", type=int, default=2, help="parallel environments (default: 2)")
    rl.add_argument("--n-steps", type=int, default=512, help="env steps per environment and iteration (default: 512)")
    rl.add_argument("--ppo-epochs", type=int, default=5, help="passes over each rollout (default: 5)")
    train.set_defaults(handler=_train)

    evaluate_run = commands.add_parser("eval", help="success rate of a trained run on held-out seeds")
    evaluate_run.add_argument("run", help="run folder from `dexvil train`")
    evaluate_run.add_argument("--episodes", type=int, default=100, help="held-out episodes (default: 100)")
    _workers_argument(evaluate_run, "parallel worker processes")
    evaluate_run.add_argument("--seed", type=int, default=10000, help="first seed (default: 10000, unseen in collection)")
    evaluate_run.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    evaluate_run.add_argument("--video", help="write an MP4/GIF: the student's camera beside a third-person view")
    evaluate_run.add_argument("--video-episodes", type=int, default=3, help="episodes in the video (default: 3)")
    evaluate_run.set_defaults(handler=_eval)

    plot = commands.add_parser("plot", help="PNGs of a run (learning curve, DAgger rounds) or of a `dexvil reproduce` "
                               "folder (figures, Table I), from its JSON files alone")
    plot.add_argument("run", help="run folder, or a `dexvil reproduce --out` folder")
    plot.add_argument("--out", help="PNG path of a run's curve (default: RUN/learning_curve.png)")
    plot.set_defaults(handler=_plot)

    from dexvil.experiments import BUDGETS, EXPERIMENTS

    repro = commands.add_parser("reproduce", help="the paper's Fig. 4, Fig. 5 or Table I as a resumable sweep")
    repro.add_argument("experiment", choices=EXPERIMENTS,
                       help="fig4: visual RL vs BC vs DAgger; fig5: touch vs no touch (DAgger); table1: pen, the six "
                       "views (+ view_3/view_5 with the table hidden) × touch, BC on one set of rollouts re-rendered "
                       "per view")
    repro.add_argument("--tasks", nargs="+", default=["door", "pen"], choices=list(TASKS),
                       help="tasks of fig4/fig5 (default: door pen; table1 is pen)")
    repro.add_argument("--seeds", type=int, default=3, help="seeds per run (default: 3, the paper's)")
    repro.add_argument("--budget", default="cpu", choices=list(BUDGETS),
                       help="smoke: seconds (CI); cpu: about an hour per figure and task on 2 cores (default); "
                       "cpu-long: the paper's setting at 64² (relocate 128²), hours per task on 2 cores; "
                       "paper: the authors' settings (GPU)")
    repro.add_argument("--out", required=True, help="results folder; a rerun skips finished runs")
    repro.add_argument("--gpus-per-run", type=float, default=0.0,
                       help="with --executor ray: GPUs each run declares (e.g. 0.25 packs 4 runs per GPU)")
    repro.set_defaults(handler=_reproduce)

    demo = commands.add_parser("demo", help="end to end on a small default: expert, demonstrations, BC, evaluation, video")
    demo.add_argument("--task", default="door", choices=list(TASKS), help="task (default: door)")
    demo.add_argument("--demos", type=int, default=100, help="expert demonstrations to collect (default: 100)")
    demo.add_argument("--size", type=int, default=64, help="camera frame size in pixels (default: 64)")
    demo.add_argument("--epochs", type=int, default=3, help="training epochs (default: 3, ~35 s each on 2 cores)")
    demo.add_argument("--minutes", type=float, help="stop training after the epoch that crosses this many minutes")
    demo.add_argument("--eval-episodes", type=int, default=50, help="held-out evaluation episodes (default: 50)")
    _workers_argument(demo, "parallel worker processes")
    demo.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    demo.add_argument("--out", default="demo", help="output folder (default: demo/)")
    demo.set_defaults(handler=_demo)
    return parser


def _camera_argument(parser: argparse.ArgumentParser, text: str, required: bool = False) -> None:
    parser.add_argument("--camera", action="append", required=required, help=text)


def _image_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--size", type=int, default=128, help="image size in pixels (default: 128, the paper's)")
    parser.add_argument("--quality", default="fast", choices=("fast", "paper"),
                        help="fast: no shadows, reflections or multisampling (default, ~11× faster); paper: MuJoCo's defaults")
    _workers_argument(parser, "parallel worker processes, one env each")
    parser.add_argument("--compression", default="gzip", choices=("gzip", "lzf", "none"),
                        help="frame compression in the HDF5 file (default: gzip)")


def _workers_argument(parser: argparse.ArgumentParser, text: str) -> None:
    parser.add_argument("--workers", type=_worker_count, default="auto",
                        help=f"{text}: a number, or auto for this machine's cores (default: auto, {available_cores()} here)")


def _worker_count(value: str) -> int:
    if value == "auto":
        return available_cores()
    try:
        count = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of workers or auto, got {value!r}") from None
    if count < 1:
        raise argparse.ArgumentTypeError(f"workers must be at least 1, got {count}")
    return count


def _variant_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--variant", default=DEFAULT_VARIANT, choices=VARIANTS,
        help="hand_dapg: DAPG's policies (default); hand_vil: the same weights from hand_vil; "
        "hand_vil_cp: hand_vil's other checkpoints",
    )


def _source_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--source",
        help="base URL or folder laid out like shared/experts/ to fetch from "
        "(default: $DEXVIL_EXPERTS_URL, else the public URLs)",
    )
