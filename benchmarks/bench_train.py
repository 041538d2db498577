"""Training and acting speed of the student, against today's baseline path and this machine's limit.

    python benchmarks/bench_train.py [--quick] [--steps 6] [--data bench_data] [--json out.json]

Data: 10 door expert episodes at 64² and 128² (collected once into --data, then
reused), read with `DemoDataset` as training reads them. Every row is measured
in this run, so ratios are comparable; the machine is shared, absolute figures move.

- **headline**: the paper's network at batch 128 with 2 threads, baseline vs dexvil's
  default, each row in a fresh process (the memory setting cannot be undone in one),
  3 alternating runs each: the ratio the README quotes.
- **train**: samples/s of one gradient step (gather, forward, NLL, backward, Adam;
  median of --steps after 2 warm-up steps) for the paper's network (`flatten`) and
  the keypoint encoder, at 64² and 128², batch 64 and 128, 1 and 2 threads.
  `baseline` is the path before frames were encoded once: i.i.d. batches, each
  sample's 3 frames through the CNN. `windows` is dexvil's default: runs of 16
  steps, the batch's distinct frames encoded once. `x base` is the ratio to the
  baseline row of the same configuration; `GFLOP/s` counts the FLOPs the step
  executes (`torch.utils.flop_counter`), `% limit` divides by the dense
  convolution's rate at the same thread count (the `limit` rows).
- **options** (paper network, 64², 2 threads, batch 128 unless said): the i.i.d.
  sampler on the encode-once path, other windows, batch 256, `torch.compile`
  (inductor), and the share of a step spent converting uint8 frames to float.
- **layers**: each convolution's forward + backward in channels_last vs contiguous.
- **policies**: each policy class (`--policy`: the paper's `visuomotor`, `diffusion`, `act`, at their
  defaults) through the one training loop's step (`model.training_loss` on a windows batch of 64, Adam),
  samples/s at 1 and 2 threads, and `StudentPolicy.act`'s mean latency per env step (1 thread; a chunking
  class predicts a chunk every `action_steps` steps, or every step when it ensembles), each beside the
  paper's network in the same run (`x paper`).
- **act**: per-step latency of `StudentPolicy.act` (1 thread, as in workers): `before`
  (the whole stack in channels_last, as dexvil acted before), the whole stack in the
  weights' layout, and only the new frame; held-out evaluation episodes/s with 2
  workers on door, each way.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from dexvil.core.config import MODELS
from dexvil.core.tasks import get_task
from dexvil.data.dataset import DemoDataset, sample_order
from dexvil.execution.memory import keep_freed_memory
from dexvil.jobs.collect import CollectConfig, collect
from dexvil.networks.models import ModelConfig, VisuomotorPolicy
from dexvil.networks.policy import StudentPolicy
from dexvil.sim.rollout import EnvConfig, run_episodes

TASK = "door"


def dataset(folder: Path, size: int, device: str = "cpu", workers: int = 2) -> DemoDataset:
    path = folder / f"{TASK}_{size}px.hdf5"
    collect(CollectConfig(task=TASK, episodes=10, out=path, size=size, workers=workers), progress=False)
    return DemoDataset(path, frames=3, split="train", device=device)


def model_for(data: DemoDataset, encoder: str) -> VisuomotorPolicy:
    spec = get_task(TASK)
    config = ModelConfig(image_size=data.env_args["size"], proprio_dim=spec.proprio_dim,
                         touch_dim=len(spec.touch_sensors), action_dim=spec.action_dim, encoder=encoder)
    model = VisuomotorPolicy(config)
    model.set_stats(data.stats)
    return model.to(data.device, memory_format=torch.channels_last).train()


def batches(data: DemoDataset, sampler: str, window: int, batch: int, count: int) -> list[torch.Tensor]:
    """`count` full batches in the sampler's order (over as many epochs as it takes)."""
    generator = torch.Generator().manual_seed(0)
    order = torch.cat([sample_order(data, sampler, window, generator) for _ in range(batch * count // len(data) + 1)])
    return [order[i : i + batch] for i in range(0, batch * count, batch)]


def step_function(model, forward, data: DemoDataset, path: str, bf16: bool = False):
    """One gradient step on a batch of indices, by the baseline path or the encode-once path."""
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-4)
    autocast = (lambda: torch.autocast(data.device.type, dtype=torch.bfloat16)) if bf16 else contextlib.nullcontext

    def step(indices: torch.Tensor) -> None:
        with autocast():
            if path == "baseline":
                batch = data.batch(indices)
                mean = forward(batch["rgb"], batch["proprio"], batch["touch"])
            else:
                batch = data.frame_batch(indices)
                mean = forward(batch["frames"], batch["proprio"], batch["touch"], stacks=batch["stacks"])
        loss = model.loss(mean, batch["action"])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    return step


def time_steps(step, indices: list, warmup: int = 2) -> float:
    """Median seconds of `step` over `indices` after `warmup` calls (synchronising a GPU around each)."""
    synchronize = torch.cuda.synchronize if torch.cuda.is_available() else (lambda: None)
    for batch in indices[:warmup]:
        step(batch)
    times = []
    for batch in indices[warmup:]:
        synchronize()
        start = time.perf_counter()
        step(batch)
        synchronize()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def counted_flops(step, indices: torch.Tensor) -> int:
    with FlopCounterMode(display=False) as counter:
        step(indices)
    return counter.get_total_flops()


def train_row(data, encoder: str, path: str, batch: int, threads: int, steps: int, *, sampler: str = "windows",
              window: int = 16, compile: bool = False, bf16: bool = False) -> dict:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = model_for(data, encoder)
    forward = torch.compile(model) if compile else model
    step = step_function(model, forward, data, path, bf16)
    order = batches(data, "iid" if path == "baseline" else sampler, window, batch, steps + 3)
    flops = counted_flops(step_function(model, model, data, path, bf16), order[-1])
    start = time.perf_counter()
    seconds = time_steps(step, order[:-1], warmup=2)
    return {"encoder": encoder, "size": data.env_args["size"], "batch": batch, "threads": threads, "path": path,
            "sampler": sampler if path != "baseline" else "iid", "window": window, "compile": compile, "bf16": bf16,
            "samples_per_s": batch / seconds, "step_ms": 1000 * seconds, "gflops": flops / seconds / 1e9,
            "gflop_per_sample": flops / batch / 1e9, "warm_s": time.perf_counter() - start}


def conv_limit(threads: int) -> float:
    """GFLOP/s of a large dense 3×3 convolution (forward + backward, fp32, channels_last): the machine's limit."""
    torch.set_num_threads(threads)
    conv = nn.Conv2d(64, 64, 3, padding=1).to(memory_format=torch.channels_last)
    images = torch.randn(32, 64, 64, 64).contiguous(memory_format=torch.channels_last).requires_grad_()

    def step(_: object) -> None:
        conv(images).sum().backward()

    flops = counted_flops(step, None)
    return flops / time_steps(step, [None] * 7) / 1e9


def layer_rows(size: int, frames: int, threads: int, backward: bool = True) -> list[dict]:
    """Each convolution of the paper's encoder at its input shape: channels_last vs contiguous."""
    torch.set_num_threads(threads)
    mode = contextlib.nullcontext if backward else torch.inference_mode
    rows, channels, side = [], 3, size
    for index, out in enumerate((16, 32, 32, 32)):
        conv = nn.Conv2d(channels, out, 3, padding=1)
        timings = {}
        for name, fmt in (("channels_last", torch.channels_last), ("contiguous", torch.contiguous_format)):
            layer = conv.to(memory_format=fmt)
            images = torch.randn(frames, channels, side, side).contiguous(memory_format=fmt).requires_grad_(backward)

            def step(_: object, layer=layer, images=images) -> None:
                with mode():
                    output = layer(images)
                if backward:
                    output.sum().backward()

            timings[name] = time_steps(step, [None] * (7 if backward else 25))
        rows.append({"layer": f"conv{index + 1} {channels}→{out} at {side}², {'training' if backward else 'acting'}",
                     "frames": frames,
                     "channels_last_ms": 1000 * timings["channels_last"], "contiguous_ms": 1000 * timings["contiguous"]})
        channels, side = out, side // 2 if index < 3 else side
    return rows


def conversion_share(data: DemoDataset, batch: int, threads: int) -> dict:
    """Time of the network's uint8 → float [0, 1] conversion of one batch's distinct frames vs the whole step."""
    torch.set_num_threads(threads)
    model = model_for(data, "flatten")
    frames = data.frame_batch(batches(data, "windows", 16, batch, 1)[0])["frames"]
    seconds = time_steps(lambda _: model.to_images(frames), [None] * 12)
    return {"frames": len(frames), "convert_ms": 1000 * seconds}


def acting_model(data: DemoDataset, encoder: str) -> VisuomotorPolicy:
    """The model as a worker gets it: rebuilt from its state, weights in the default layout."""
    trained = model_for(data, encoder)
    model = VisuomotorPolicy(trained.config)
    model.load_state_dict(trained.state_dict())
    return model.eval()


class BeforeStudent(StudentPolicy):
    """Acting as dexvil did before this benchmark: the whole stack, channels_last images, per step."""

    def act(self, obs):
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with torch.inference_mode():
                model = self.model
                rgb = torch.as_tensor(obs["rgb"][None])
                images = rgb.permute(0, 1, 4, 2, 3).float().div_(255.0).reshape(-1, 3, *rgb.shape[2:4])
                encoded = model.encoder(images.contiguous(memory_format=torch.channels_last)).reshape(1, -1)
                touch = (torch.as_tensor(obs["touch"][None]) > 0).float()
                mean = model.head(model.fuse_encoded(encoded, torch.as_tensor(obs["proprio"][None]), touch))
                return model.unnormalise_action(mean).numpy()[0]
        finally:
            torch.set_num_threads(threads)


ACTING = (("before", BeforeStudent, {}), ("whole stack", StudentPolicy, {"cache_frames": False}),
          ("new frame only", StudentPolicy, {}))


def act_rows(data: DemoDataset, encoder: str, steps: int = 200, repeats: int = 10) -> list[dict]:
    """Median per-step latency over `repeats` interleaved passes of `steps` steps of each way of acting."""
    torch.set_num_threads(1)
    model = acting_model(data, encoder)
    sample = data[0]
    frames = data.frame_batch(torch.arange(steps + 3))["frames"].numpy()
    observations = [{"rgb": frames[t : t + 3], "proprio": sample["proprio"].numpy(), "touch": sample["touch"].numpy()}
                    for t in range(steps)]
    times: dict[str, list[float]] = {name: [] for name, _, _ in ACTING}
    for _ in range(repeats):
        for name, kind, options in ACTING:
            student = kind(model, **options)
            start = time.perf_counter()
            for obs in observations:
                student.act(obs)
            times[name].append((time.perf_counter() - start) / steps)
    return [{"encoder": encoder, "size": data.env_args["size"], "acting": name,
             "act_ms": 1000 * statistics.median(times[name])} for name, _, _ in ACTING]


POLICIES = ("visuomotor", "diffusion", "act")


def policy_model(data: DemoDataset, policy: str) -> torch.nn.Module:
    """A policy class at its defaults, for the task's shapes and the data's frames, with the data's statistics."""
    spec, kind = get_task(TASK), MODELS.get(policy)
    observation = {"image_size": data.env_args["size"], "proprio_dim": spec.proprio_dim,
                   "touch_dim": len(spec.touch_sensors), "action_dim": spec.action_dim}
    model = kind.build(kind.compose(observation, {}))
    model.set_stats(data.stats)
    return model.to(data.device, memory_format=torch.channels_last).train()


def policy_rows(data: DemoDataset, steps: int, threads_list: tuple[int, ...], act_steps: int = 48,
                repeats: int = 3) -> list[dict]:
    """Training samples/s (windows batches of 64) and acting ms per env step of each policy class."""
    rows = []
    frames = data.frame_batch(torch.arange(act_steps + 3))["frames"].numpy()
    sample = data[0]
    observations = [{"rgb": frames[t : t + 3], "proprio": sample["proprio"].numpy(), "touch": sample["touch"].numpy()}
                    for t in range(act_steps)]
    for policy in POLICIES:
        row: dict = {"policy": policy, "size": data.env_args["size"], "batch": 64}
        for threads in threads_list:
            torch.set_num_threads(threads)
            torch.manual_seed(0)
            model = policy_model(data, policy)
            optimizer = torch.optim.Adam(model.parameters(), lr=3e-4)

            def step(indices: torch.Tensor) -> None:
                loss = model.training_loss(data.frame_batch(indices, model.horizon))
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()

            row[f"samples_per_s_{threads}"] = 64 / time_steps(step, batches(data, "windows", 16, 64, steps + 2))
        torch.set_num_threads(1)
        student = StudentPolicy(model.eval())
        passes = []
        for _ in range(repeats):
            student.reset()
            start = time.perf_counter()
            for obs in observations:
                student.act(obs)
            passes.append((time.perf_counter() - start) / act_steps)
        rows.append({**row, "act_ms": 1000 * statistics.median(passes),
                     "parameters": sum(p.numel() for p in model.parameters())})
    return rows


def print_policies(rows: list[dict], threads_list: tuple[int, ...]) -> None:
    print("\n## policies (door, windows batches of 64, Adam; acting: 1 thread, mean over an episode's steps)\n")
    paper = {row["size"]: row for row in rows if row["policy"] == "visuomotor"}
    print("| policy | size | parameters | " + " | ".join(f"train samples/s, {t} thread{'s' * (t > 1)} | x paper"
                                                      for t in threads_list) + " | act ms/step | x paper |")
    print("|---|---:|---:|" + "---:|---:|" * len(threads_list) + "---:|---:|")
    for row in rows:
        base = paper[row["size"]]
        rates = [(row[f"samples_per_s_{t}"], base[f"samples_per_s_{t}"]) for t in threads_list]
        trains = " | ".join(f"{rate:.0f} | {rate / paper_rate:.2f}×" for rate, paper_rate in rates)
        print(f"| {row['policy']} | {row['size']} | {row['parameters'] / 1e6:.2f} M | {trains} | {row['act_ms']:.2f} "
              f"| {row['act_ms'] / base['act_ms']:.2f}× |")


def eval_rows(data: DemoDataset, episodes: int) -> list[dict]:
    model = acting_model(data, "flatten")
    env = EnvConfig(task=TASK, size=data.env_args["size"])
    rows = []
    for name, kind, options in ACTING:
        start = time.perf_counter()
        run_episodes(env, kind(model, **options), range(10000, 10000 + episodes), workers=2, progress=False)
        rows.append({"size": data.env_args["size"], "acting": name,
                     "episodes_per_s": episodes / (time.perf_counter() - start)})
    return rows


def headline(folder: Path, sizes: tuple[int, ...], steps: int, repeats: int = 3) -> list[dict]:
    """The paper's network, batch 128, 2 threads: the baseline (glibc's default malloc) and dexvil's default
    (windows, kept memory), each in a fresh process, alternating `repeats` times: the figure the README quotes."""
    rows = []
    for size in sizes:
        for _ in range(repeats):
            for path in ("baseline", "windows"):
                command = [sys.executable, __file__, "--data", str(folder), "--steps", str(steps), "--one", f"{size},{path}"]
                output = subprocess.run(command, capture_output=True, text=True, check=True).stdout
                rows.append(json.loads(output.splitlines()[-1]))
                print(json.dumps(rows[-1]), flush=True)
    return rows


def one_row(folder: Path, steps: int, spec: str) -> None:
    """`--one SIZE,PATH`: one training row in this process; the windows path keeps freed memory, as dexvil does."""
    size, path = spec.split(",")
    data = dataset(folder, int(size))
    if path == "windows":
        keep_freed_memory()
    print(json.dumps(train_row(data, "flatten", path, 128, 2, steps)))


def print_tables(report: dict) -> None:
    limits = report["limit"]
    print("\n## headline (flatten, batch 128, 2 threads; each row a fresh process, 3 alternating runs, median)\n")
    print("| size | baseline samples/s | dexvil samples/s | ratio |")
    print("|---:|---:|---:|---:|")
    for size in sorted({r["size"] for r in report["headline"]}):
        base, ours = ([r["samples_per_s"] for r in report["headline"] if (r["size"], r["path"]) == (size, path)]
                      for path in ("baseline", "windows"))
        print(f"| {size} | {statistics.median(base):.0f} ({', '.join(f'{v:.0f}' for v in base)}) "
              f"| {statistics.median(ours):.0f} ({', '.join(f'{v:.0f}' for v in ours)}) "
              f"| {statistics.median(ours) / statistics.median(base):.2f}× |")
    if not report["train"]:
        return
    base = {(r["encoder"], r["size"], r["batch"], r["threads"]): r["samples_per_s"]
            for r in report["train"] + report["options"] if r["path"] == "baseline" and r["memory"] == "glibc default"}

    def ratio(row: dict) -> str:
        return f"{row['samples_per_s'] / base[(row['encoder'], row['size'], row['batch'], row['threads'])]:.2f}×"

    print("\n## train (door data, NLL + Adam, fp32 on CPU)\n")
    print("| encoder | size | batch | threads | path | samples/s | x base | ms/step | GFLOP/sample | GFLOP/s | % limit |")
    print("|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|")
    for r in sorted(report["train"], key=lambda r: (r["encoder"], r["size"], r["batch"], r["threads"])):
        print(f"| {r['encoder']} | {r['size']} | {r['batch']} | {r['threads']} | {r['path']} | {r['samples_per_s']:.0f} "
              f"| {ratio(r)} | {r['step_ms']:.0f} | {r['gflop_per_sample']:.3f} | {r['gflops']:.1f} "
              f"| {100 * r['gflops'] / limits[str(r['threads'])]:.0f}% |")
    for threads, value in limits.items():
        print(f"| limit: dense 3×3 conv 64→64 at 64², batch 32, fwd+bwd | | | {threads} | | | | | | {value:.1f} | 100% |")
    print("\n## options (flatten, 2 threads; x base: against the baseline row of the same size and batch)\n")
    print("| option | size | batch | samples/s | x base |")
    print("|---|---:|---:|---:|---:|")
    for r in report["options"]:
        print(f"| {r['option']} | {r['size']} | {r['batch']} | {r['samples_per_s']:.0f} | {ratio(r)} |")
    conversion = report["conversion"]
    print(f"\nuint8 → float of a batch's {conversion['frames']} distinct frames: {conversion['convert_ms']:.2f} ms "
          f"({100 * conversion['convert_ms'] / conversion['step_ms']:.1f}% of the step)")
    print("\n## layers (fp32; training: forward + backward, 2 threads; acting: one frame, forward, 1 thread)\n")
    print("| layer | frames | channels_last ms | contiguous ms | contiguous / channels_last |")
    print("|---|---:|---:|---:|---:|")
    for r in report["layers"]:
        print(f"| {r['layer']} | {r['frames']} | {r['channels_last_ms']:.3f} | {r['contiguous_ms']:.3f} "
              f"| {r['contiguous_ms'] / r['channels_last_ms']:.2f}× |")
    print("\n## act (1 thread, as in a worker) and evaluation (door, 2 workers)\n")
    print_acting(report["act"], ("encoder", "size"), "act_ms", "act ms/step", lower_is_better=True)
    if report["eval"]:
        print()
        print_acting(report["eval"], ("size",), "episodes_per_s", "eval episodes/s", lower_is_better=False)
    print_policies(report["policies"], tuple(int(t) for t in limits))


def print_acting(rows: list[dict], keys: tuple[str, ...], value: str, label: str, lower_is_better: bool) -> None:
    """One line per configuration: its three ways of acting (ACTING's order) and the gain of the last over the first."""
    print("| " + " | ".join(keys) + f" | {label}: " + " | ".join(name for name, _, _ in ACTING) + " | gain |")
    print("|" + "---|" * len(keys) + "---:|" * (len(ACTING) + 1))
    for start in range(0, len(rows), len(ACTING)):
        ways = rows[start : start + len(ACTING)]
        gain = ways[0][value] / ways[-1][value] if lower_is_better else ways[-1][value] / ways[0][value]
        print("| " + " | ".join(str(ways[0][key]) for key in keys) + " | "
              + " | ".join(f"{way[value]:.2f}" for way in ways) + f" | {gain:.2f}× |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("bench_data"), help="where the door datasets are kept")
    parser.add_argument("--steps", type=int, default=6, help="timed steps per row (after 2 warm-up steps)")
    parser.add_argument("--quick", action="store_true", help="64² only, 2 threads, no compile or evaluation")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation row")
    parser.add_argument("--json", type=Path, help="also write the measurements as JSON")
    parser.add_argument("--headline-only", action="store_true", help="only the headline comparison")
    parser.add_argument("--policies-only", action="store_true", help="only the policy classes' rows")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        return one_row(args.data, args.steps, args.one)
    sizes = (64,) if args.quick else (64, 128)
    threads_list = (2,) if args.quick else (1, 2)
    if args.policies_only:
        rows = [row for size in sizes for row in policy_rows(dataset(args.data, size), args.steps, threads_list)]
        return print_policies(rows, threads_list)
    report: dict = {"train": [], "options": [], "act": [], "eval": [], "limit": {}, "layers": [], "policies": []}
    report["headline"] = headline(args.data, sizes, args.steps)
    if args.headline_only:
        return print_tables(report)
    grid = [(encoder, size, batch, threads) for encoder in ("flatten", "spatial-softmax") for size in sizes
            for batch in (64, 128) for threads in threads_list]
    data = {size: dataset(args.data, size) for size in sizes}

    def measure(section: str, *arguments, option: str | None = None, **options) -> None:
        encoder, size, path, batch, threads = arguments
        row = train_row(data[size], encoder, path, batch, threads, args.steps, **options)
        memory = "kept" if keep_freed_memory.cache_info().currsize else "glibc default"
        report[section].append({**row, "memory": memory, **({"option": option} if option else {})})
        print(json.dumps(report[section][-1]), flush=True)

    # Phase 1, glibc's default malloc (today's baseline): every baseline row, and encode-once without kept memory.
    for encoder, size, batch, threads in grid:
        measure("train", encoder, size, "baseline", batch, threads)
    measure("options", "flatten", 64, "baseline", 256, 2, option="baseline, batch 256")
    for size in sizes:
        measure("options", "flatten", size, "windows", 128, 2, option="encode once, glibc default malloc")
    # Phase 2, memory kept as dexvil's training keeps it (`dexvil.execution.memory`): the rest.
    keep_freed_memory()
    report["limit"] = {str(threads): conv_limit(threads) for threads in threads_list}
    for encoder, size, batch, threads in grid:
        measure("train", encoder, size, "windows", batch, threads)
    for size in sizes:
        measure("options", "flatten", size, "baseline", 128, 2, option="baseline + kept memory")
    for option, kwargs, batch in [("encode once, iid sampler", {"sampler": "iid"}, 128),
                                  ("windows of 8", {"window": 8}, 128), ("windows of 32", {"window": 32}, 128),
                                  ("batch 256", {}, 256)] + ([] if args.quick else
                                                               [("torch.compile (inductor)", {"compile": True}, 128)]):
        measure("options", "flatten", 64, "windows", batch, 2, option=option, **kwargs)
    reference = next(r for r in report["train"] if (r["encoder"], r["size"], r["batch"], r["threads"], r["path"])
                     == ("flatten", 64, 128, 2, "windows"))
    report["conversion"] = {**conversion_share(data[64], 128, 2), "step_ms": reference["step_ms"]}
    report["layers"] = [row for size in sizes for row in layer_rows(size, 8 * (16 + 2), 2)]
    report["layers"] += [row for size in sizes for row in layer_rows(size, 1, 1, backward=False)]
    for size in sizes:
        for encoder in ("flatten", "spatial-softmax"):
            report["act"] += act_rows(data[size], encoder)
        if not args.quick:
            report["eval"] += eval_rows(data[size], args.eval_episodes)
        report["policies"] += policy_rows(data[size], args.steps, threads_list)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    print_tables(report)


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        main()
