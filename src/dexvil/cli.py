"""The `dexvil` command line: `dexvil <command> --help` explains each flag.

Heavy modules (MuJoCo, torch) are imported inside the commands, so that
`--gl` can set MUJOCO_GL before MuJoCo reads it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from dexvil.errors import DexvilError
from dexvil.experts.manifest import DEFAULT_VARIANT, VARIANTS
from dexvil.tasks import TASKS


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.gl:
        os.environ["MUJOCO_GL"] = args.gl
    if not hasattr(args, "run"):
        parser.print_help()
        return 2
    try:
        return args.run(args) or 0
    except KeyboardInterrupt as interrupt:
        print(f"dexvil: {interrupt or 'interrupted.'}", file=sys.stderr)
        return 130
    except (DexvilError, ValueError, OSError) as error:
        print(f"dexvil: error: {error}", file=sys.stderr)
        return 2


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
    from dexvil.evaluate import summarize
    from dexvil.experts import load_expert
    from dexvil.rollout import EnvConfig, run_episode, run_episodes
    from dexvil.video import write_video

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"[1/3] fetching and verifying the {args.task} expert")
    expert = load_expert(args.task)
    print(f"[2/3] evaluating it on {args.episodes} episodes (seeds {args.seed}-{args.seed + args.episodes - 1})")
    results = run_episodes(
        EnvConfig(task=args.task, camera=None), expert, range(args.seed, args.seed + args.episodes),
        workers=args.workers, description=f"{args.task} expert",
    )
    summary = summarize(results)
    print(f"[3/3] rendering one episode from {args.camera} at {args.size}×{args.size}")
    env = EnvConfig(task=args.task, camera=args.camera, size=args.size).make()
    frames: list = []
    try:
        episode = run_episode(env, expert, args.seed, on_step=lambda obs, action, info: frames.append(obs["rgb"][-1]))
    finally:
        env.close()
    video = write_video(out / f"{args.task}_expert_{args.camera}.mp4", frames, fps=args.fps)
    report = {"task": args.task, **summary.as_dict(), "video": str(video), "video_episode_success": episode.success}
    (out / "summary.json").write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"{args.task} expert: success {summary.success_rate:.2f} over {summary.episodes} episodes; "
        f"video of seed {args.seed} ({'success' if episode.success else 'failure'}, {len(frames)} frames): {video}"
    )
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


# --------------------------------------------------------------------- parser
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dexvil", description="Deep visuomotor policies for the Adroit hand, learned by imitation."
    )
    parser.add_argument(
        "--gl", choices=("egl", "osmesa", "glfw"),
        help="OpenGL backend for MuJoCo rendering (default: $MUJOCO_GL, else egl without a display)",
    )
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")

    tasks = commands.add_parser("tasks", help="list the tasks, horizons, success rules and cameras")
    tasks.set_defaults(run=_tasks)

    experts = commands.add_parser("experts", help="fetch, import and evaluate the compact-state experts")
    experts_commands = experts.add_subparsers(title="experts commands", metavar="COMMAND")

    listing = experts_commands.add_parser("list", help="the manifest of published experts and what is cached")
    listing.set_defaults(run=_experts_list)

    fetch = experts_commands.add_parser("fetch", help="download, verify (sha256) and convert experts to safetensors")
    fetch.add_argument("--task", action="append", choices=list(TASKS), help="task to fetch (repeatable; default: all)")
    _variant_argument(fetch)
    _source_argument(fetch)
    fetch.add_argument("--force", action="store_true", help="fetch again even if a valid copy is cached")
    fetch.set_defaults(run=_experts_fetch)

    importer = experts_commands.add_parser("import", help="convert a local mjrl policy pickle (read safely)")
    importer.add_argument("file", type=Path, help="the .pickle file")
    importer.add_argument("--task", required=True, choices=list(TASKS), help="the task the policy solves")
    importer.add_argument(
        "--variant", help="name to store it under (default: its manifest variant, or 'custom' with --trust)"
    )
    importer.add_argument("--trust", action="store_true", help="accept a file whose sha256 is not in the manifest")
    importer.set_defaults(run=_experts_import)

    evaluate = experts_commands.add_parser("eval", help="success rate of an expert (no rendering)")
    evaluate.add_argument("--task", required=True, choices=list(TASKS), help="task to evaluate on")
    _variant_argument(evaluate)
    _source_argument(evaluate)
    evaluate.add_argument("--episodes", type=int, default=50, help="number of episodes (default: 50)")
    evaluate.add_argument("--workers", type=int, default=1, help="parallel worker processes (default: 1)")
    evaluate.add_argument("--seed", type=int, default=0, help="seed of the first episode; episode i uses seed+i")
    evaluate.add_argument("--horizon", type=int, help="episode length in steps (default: the task's)")
    evaluate.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    evaluate.set_defaults(run=_experts_eval)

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
    collect.set_defaults(run=_collect)

    render = commands.add_parser("render", help="re-render a dataset's sim states from other cameras or sizes")
    render.add_argument("--dataset", required=True, help="HDF5 dataset to read")
    render.add_argument("--out", required=True, help="HDF5 file to write (an existing one is resumed)")
    _camera_argument(render, "camera to render (repeatable)", required=True)
    _image_arguments(render)
    render.set_defaults(run=_render)

    dataset = commands.add_parser("dataset", help="inspect datasets")
    dataset_commands = dataset.add_subparsers(title="dataset commands", metavar="COMMAND")
    info = dataset_commands.add_parser("info", help="episodes, frames, success, cameras, bytes per frame, broken episodes")
    info.add_argument("path", help="HDF5 dataset")
    info.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    info.set_defaults(run=_dataset_info)

    demo = commands.add_parser("demo", help="end to end on a small default: expert, evaluation, video")
    demo.add_argument("--task", default="door", choices=list(TASKS), help="task (default: door)")
    demo.add_argument("--episodes", type=int, default=10, help="evaluation episodes (default: 10)")
    demo.add_argument("--workers", type=int, default=2, help="parallel worker processes (default: 2)")
    demo.add_argument("--seed", type=int, default=0, help="first evaluation seed; the video shows this one")
    demo.add_argument("--camera", default="vil_camera", help="camera of the video (default: vil_camera)")
    demo.add_argument("--size", type=int, default=128, help="video frame size in pixels (default: 128)")
    demo.add_argument("--fps", type=int, default=50, help="video frames per second (default: 50, half speed)")
    demo.add_argument("--out", default="demo", help="output folder (default: demo/)")
    demo.set_defaults(run=_demo)
    return parser


def _camera_argument(parser: argparse.ArgumentParser, text: str, required: bool = False) -> None:
    parser.add_argument("--camera", action="append", required=required, help=text)


def _image_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--size", type=int, default=128, help="image size in pixels (default: 128, the paper's)")
    parser.add_argument("--quality", default="fast", choices=("fast", "paper"),
                        help="fast: no shadows, reflections or multisampling (default, ~11× faster); paper: MuJoCo's defaults")
    parser.add_argument("--workers", type=int, default=1, help="parallel worker processes, one env each (default: 1)")
    parser.add_argument("--compression", default="gzip", choices=("gzip", "lzf", "none"),
                        help="frame compression in the HDF5 file (default: gzip)")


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
