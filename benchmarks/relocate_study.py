"""Relocate levers on one budget: which student options make BC (then DAgger) solve relocate.

    python benchmarks/relocate_study.py --dataset D --out DIR [--epochs 6] [--eval-episodes 50]
        [--variants paper,keypoints,...] [--dagger-from NAME --rounds 4 --episodes-per-round 30]

`D` is a relocate dataset with the cameras the variants use (`vil_camera` and
`close`), e.g. `dexvil collect --task relocate --episodes 100 --size 64
--camera close --camera vil_camera --workers 2 --out D`. Every variant trains
BC for the same epochs on the same data and is evaluated on the same held-out
seeds; `--dagger-from` then runs DAgger rounds from that variant's BC run.
Each run lives in DIR/<name>; a rerun skips finished ones. Prints a table and
writes DIR/results.json.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, replace
from pathlib import Path

from dexvil.algos.bc import PolicyOptions, TrainConfig, train_bc
from dexvil.algos.beta import BetaSchedule
from dexvil.algos.dagger import DaggerConfig, run_dagger

PAPER = PolicyOptions(camera="vil_camera")
VARIANTS: dict[str, tuple[PolicyOptions, str]] = {
    "paper": (PAPER, "none"),
    "keypoints": (replace(PAPER, encoder="spatial-softmax"), "none"),
    "keypoints+shift": (replace(PAPER, encoder="spatial-softmax"), "shift"),
    "keypoints+shift+close": (replace(PAPER, encoder="spatial-softmax", camera="close"), "shift"),
    "keypoints+shift+close-touch": (replace(PAPER, encoder="spatial-softmax", camera="close", use_touch=False), "shift"),
    "paper+close": (replace(PAPER, camera="close"), "none"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {', '.join(VARIANTS)}")
    parser.add_argument("--epochs", type=int, default=6)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--dagger-from", choices=list(VARIANTS), help="run DAgger from this variant's BC run")
    parser.add_argument("--rounds", type=int, default=4, help="DAgger rounds after the BC round 0")
    parser.add_argument("--episodes-per-round", type=int, default=30)
    parser.add_argument("--epochs-per-round", type=int, default=2)
    parser.add_argument("--beta-decay", type=float, default=0.5, help="β of DAgger round k is decay^k")
    args = parser.parse_args()

    results_path = args.out / "results.json"
    results = json.loads(results_path.read_text()) if results_path.is_file() else {}
    for name in args.variants.split(","):
        options, augment = VARIANTS[name]
        if name not in results:
            config = TrainConfig(epochs=args.epochs, augment=augment, eval_episodes=args.eval_episodes,
                                 eval_workers=args.workers)
            run = args.out / name
            start = time.perf_counter()
            result = train_bc(dataset=args.dataset, out=run, options=options, config=config,
                              resume=(run / "config.json").exists())
            results[name] = {"algo": "bc", "success_rate": result.success_rate, "ci95": result.success_ci95,
                             "epochs": result.epochs, "train_seconds": result.train_seconds,
                             "wall_seconds": time.perf_counter() - start, "valid_loss": result.valid_loss}
            results_path.write_text(json.dumps(results, indent=2) + "\n")
    if args.dagger_from:
        options, augment = VARIANTS[args.dagger_from]
        name = f"dagger<{args.dagger_from}>"
        start = time.perf_counter()
        schedule = BetaSchedule(beta0=1.0, decay=args.beta_decay)  # round 0 is the adopted BC run
        config = DaggerConfig(task="relocate", rounds=args.rounds + 1, episodes_per_round=args.episodes_per_round,
                              epochs_per_round=args.epochs_per_round, schedule=schedule,
                              init_dataset=str(args.dataset), init_checkpoint=str(args.out / args.dagger_from))
        train = TrainConfig(augment=augment, eval_episodes=args.eval_episodes, eval_workers=args.workers)
        history = run_dagger(config=config, out=args.out / name, options=options, train=train)
        results[name] = {"algo": "dagger", "rounds": [asdict(r) for r in history],
                         "success_rate": history[-1].success_rate, "ci95": history[-1].success_ci95,
                         "wall_seconds": time.perf_counter() - start}
        results_path.write_text(json.dumps(results, indent=2) + "\n")

    print(f"\nrelocate, {args.dataset.name}, {args.epochs} BC epochs, {args.eval_episodes} held-out episodes")
    print(f"{'variant':<34} {'success':>8} {'95% CI':>13} {'train s':>8}")
    for name, row in results.items():
        low, high = row["ci95"]
        seconds = row.get("train_seconds") or row["wall_seconds"]
        print(f"{name:<34} {row['success_rate']:>8.2f} {f'{low:.2f}-{high:.2f}':>13} {seconds:>8.0f}")


if __name__ == "__main__":
    main()
