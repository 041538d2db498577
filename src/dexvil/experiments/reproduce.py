"""The paper's experiments as resumable sweeps: Fig. 4 (visual RL vs BC vs DAgger), Fig. 5 (touch), Table I (pen
views), and the few-demo protocol of today's policy classes (10 demonstrations, 3D Diffusion Policy's).

Each experiment is a list of runs (`RunSpec`); run r lives in
OUT/<experiment>/<task>/<name>/seed<k>/ and ends by writing `result.json` (its
learning curve and final success). A rerun skips runs with a result and resumes
the others (DAgger resumes by round, visual RL by iteration). `dexvil plot OUT`
redraws every figure from the result files alone (`dexvil.experiments.plots.plot_reproduction`).

BC and DAgger share one code path and one budget: BC is DAgger with β = 1 in
every round (each round adds expert demonstrations and trains the same epochs),
so both curves have the same trajectories and gradient steps at each point.
"""

from __future__ import annotations

import shutil
from dataclasses import asdict, replace
from pathlib import Path

from tqdm.auto import tqdm

from dexvil.algos import compose, train_run
from dexvil.algos.beta import BetaSchedule
from dexvil.algos.configs import BCConfig, DaggerConfig, RLConfig, VisualRLConfig
from dexvil.core.config import PolicyOptions, TrainConfig
from dexvil.core.errors import ConfigError, JobsFailed
from dexvil.core.jsonio import read_json, write_json
from dexvil.core.protocol import TEST, VALIDATION_FINAL_SEED, seed_ranges
from dexvil.core.provenance import source_commit
from dexvil.data.metrics import METRICS, read_metrics, read_rounds
from dexvil.execution.executors import Resources
from dexvil.execution.workers import get_executor, report_above
from dexvil.experiments.plan import (
    BUDGETS,
    FINAL_EPISODES,
    RESULT,
    TABLE1_CAMERAS,
    TEST_EPISODES_FILE,
    VALIDATION_EPISODES_FILE,
    Budget,
    RunSpec,
    plan,
)
from dexvil.experiments.plots import contact_sheet


def reproduce(experiment: str, tasks: tuple[str, ...], seeds: int, budget: str, out: Path,
              progress: bool = True, executor: str = "local", gpus_per_run: float = 0.0,
              views: tuple[str, ...] = TABLE1_CAMERAS, names: tuple[str, ...] = ()) -> list[dict]:
    """Run (or resume) every run of `experiment` (table1: on `views`), or only those called `names` (fig4's
    `dagger`, say); returns their results.

    Locally the runs go one after another in this process. `executor="ray"` hands every unfinished run at
    once to a Ray actor that declares the budget's worker CPUs and `gpus_per_run` GPUs (its rollouts use local
    processes inside it); a failed run is reported and retried once while the others go on, and a run that
    fails twice is named at the end.
    """
    if budget not in BUDGETS:
        raise ConfigError(f"Unknown budget {budget!r}: choose one of {', '.join(BUDGETS)}.")
    runs = plan(experiment, tasks, seeds, BUDGETS[budget].rl_seeds, views)
    if names:
        known = list(dict.fromkeys(spec.name for spec in runs))
        if unknown := [name for name in names if name not in known]:
            raise ConfigError(f"Unknown run {unknown[0]!r} of {experiment}: choose from {', '.join(known)}.")
        runs = [spec for spec in runs if spec.name in names]
    if experiment == "table1":
        _table1_views_sheet(BUDGETS[budget].for_task("pen"), Path(out))
    todo = [spec for spec in runs if not (spec.folder(out) / RESULT).is_file()]
    if experiment == "few-demo":  # once per task and seed, before the runs, which may go in parallel
        for spec in {(spec.task, spec.seed): spec for spec in todo}.values():
            collect_few_demos(spec.task, spec.seed, budget_for(spec, budget), Path(out))
    on_ray = executor == "ray"
    runner = get_executor(executor, workers=max(1, len(todo)) if on_ray else 1,
                          resources=Resources(cpus=BUDGETS[budget].workers, gpus=gpus_per_run))
    with tqdm(total=len(todo), desc=experiment, unit="run", disable=not progress, dynamic_ncols=True) as bar:
        def show(spec: RunSpec) -> None:
            bar.set_postfix_str(f"{spec.task} {spec.name} seed {spec.seed}")

        try:
            for _ in runner.map(_run, todo, context=(budget, Path(out), progress and not on_ray), key_name="run",
                                label=RunSpec.title, on_failure=report_above(bar), on_start=show, keep_going=True):
                bar.update(1)
        except JobsFailed as error:
            raise JobsFailed(f"{error} Rerun to retry them; the finished runs are kept.") from error
    return [read_json(spec.folder(out) / RESULT, "delete it to rerun that run") for spec in runs]


def describe_result(result: dict) -> str:
    """One line of a run's result: task, run name, seed, final success, wall time."""
    return (f"{result['task']:<9} {result['name']:<22} seed {result['seed']}: success {result['success_rate']:.2f} "
            f"({result['wall_seconds']:.0f} s)")


def _run(env: None, context: tuple[str, Path, bool], spec: RunSpec) -> Path:
    """The executor's job: `run_and_save(spec, *context)`."""
    return run_and_save(spec, *context)


def run_and_save(spec: RunSpec, budget: str, out: Path, progress: bool = False) -> Path:
    """Run `spec` at `budget` (resuming what is there) and write its result.json.

    Its `wall_seconds` is the run's own, as its curve records it (so a run reused or resumed keeps its time);
    a run that is `same_as` a finished one takes that one's result. The result records what a reviewer needs to
    rerun it: the source's commit, the command and the protocol's seed ranges.
    """
    path = spec.folder(out) / RESULT
    path.parent.mkdir(parents=True, exist_ok=True)
    if _copy_twin_result(spec, budget, out):
        return path
    task_settings = budget_for(spec, budget)
    curve = _execute(spec, task_settings, out, progress)
    result = {**asdict(spec), "budget": budget, "settings": asdict(task_settings), "curve": curve,
              "success_rate": curve[-1]["success_rate"], "wall_seconds": curve[-1]["wall_seconds"],
              "run_folder": str(spec.run_folder(out).relative_to(out)), "size": task_settings.size,
              "expert": task_settings.expert}
    if spec.experiment == "few-demo":
        result["best5_validation"] = best_of(curve)
    if task_settings.test_episodes:
        result["test"] = _test_evaluation(spec, task_settings, out, progress)
    if task_settings.validation_final_episodes:
        result["validation_final"] = _validation_evaluation(spec, task_settings, out, progress)
    result["provenance"] = {**source_commit(), "seed_ranges": seed_ranges(),
                            "command": f"dexvil reproduce {spec.experiment} --tasks {spec.task} --seeds "
                                       f"{spec.seed + 1} --budget {budget} --out OUT"}
    write_json(path, result)
    return path


BEST_OF = 5
"""The few-demo protocol's number: the mean of a run's 5 best evaluations (here on validation seeds)."""


def best_of(curve: list[dict]) -> float:
    """The few-demo protocol's number of a run from its curve: the mean of its `BEST_OF` best evaluations."""
    best = sorted((point["success_rate"] for point in curve), reverse=True)[:BEST_OF]
    return sum(best) / len(best)


def budget_for(spec: RunSpec, budget: str) -> Budget:
    """The budget `spec` runs at: the named one as its task runs it; a few-demo run's test episodes and frame
    size are its `FewDemo`'s."""
    settings = BUDGETS[budget].for_task(spec.task)
    if spec.experiment != "few-demo":
        return settings
    return replace(settings, size=settings.few_demo.size, test_episodes=settings.few_demo.test_episodes,
                   validation_final_episodes=0)


def _copy_twin_result(spec: RunSpec, budget: str, out: Path) -> bool:
    """Give `spec` its twin's finished result at `budget` (fig5 touch: fig4's DAgger), if there is one.

    So a checkout that has the twin's result.json but not its run folder does not train the run again."""
    twin = spec.same_as()
    source = twin.folder(out) if twin else None
    if source is None or not (source / RESULT).is_file():
        return False
    result = read_json(source / RESULT, "delete it to rerun that run")
    if result["budget"] != budget:
        return False
    write_json(spec.folder(out) / RESULT, result | asdict(spec))
    for name in (TEST_EPISODES_FILE, VALIDATION_EPISODES_FILE, FINAL_EPISODES):
        if (source / name).is_file():
            shutil.copyfile(source / name, spec.folder(out) / name)
    return True


def _test_evaluation(spec: RunSpec, budget: Budget, out: Path, progress: bool) -> dict:
    """The run's final student on the budget's test episodes (`dexvil.core.protocol.TEST`), scored once, beside the
    expert on the same episodes; the per-episode results go beside result.json (TEST_EPISODES_FILE)."""
    report = _evaluate_final(spec, budget, out, TEST.first, budget.test_episodes, progress)
    expert_rate = write_test_episodes(spec.folder(out), spec.task, budget, out, report["per_episode"], progress)
    return {**_summary(report), "expert_success_rate": expert_rate}


def write_test_episodes(folder: Path, task: str, budget: Budget, out: Path, per_episode: list[dict],
                        progress: bool = False) -> float:
    """A final student's per-episode results on the test episodes (`EpisodeResult`s as dicts, from `TEST.first`)
    written to folder/TEST_EPISODES_FILE, each beside the budget's expert on the same episode (rolled out once per
    sweep `out`); returns the expert's success rate on them."""
    expert = _expert_episodes(task, budget, out, TEST.first, len(per_episode), progress)
    episodes = [{**_episode(e), "expert_success": x["success"]} for e, x in zip(per_episode, expert, strict=True)]
    write_json(folder / TEST_EPISODES_FILE, episodes, indent=1)
    return sum(e["expert_success"] for e in episodes) / len(episodes)


def _validation_evaluation(spec: RunSpec, budget: Budget, out: Path, progress: bool) -> dict:
    """The run's final student on the validation episodes from VALIDATION_FINAL_SEED too, so that the same student
    on both sets shows what the choice of episodes does (VALIDATION_EPISODES_FILE)."""
    report = _evaluate_final(spec, budget, out, VALIDATION_FINAL_SEED, budget.validation_final_episodes, progress)
    write_json(spec.folder(out) / VALIDATION_EPISODES_FILE, [_episode(e) for e in report["per_episode"]], indent=1)
    return _summary(report)


def _evaluate_final(spec: RunSpec, budget: Budget, out: Path, seed: int, episodes: int, progress: bool) -> dict:
    from dexvil.jobs.evaluate import evaluate_run

    return evaluate_run(spec.run_folder(out), episodes, seed=seed, workers=budget.workers, progress=progress,
                        reuse=True)


def _expert_episodes(task: str, budget: Budget, out: Path, seed: int, episodes: int, progress: bool) -> list[dict]:
    """The budget's expert on episodes seed … seed+episodes-1 of `task`, rolled out once per sweep folder
    (OUT/experts/<task>/<variant>/seed<seed>_n<episodes>.json)."""
    from dexvil.jobs.evaluate import evaluate_expert

    path = Path(out) / "experts" / task / budget.expert / f"seed{seed}_n{episodes}.json"
    if not path.is_file():
        _, results = evaluate_expert(task, budget.expert, episodes, seed=seed, workers=budget.workers,
                                     progress=progress)
        write_json(path, [_episode(asdict(r)) for r in results], indent=1)
    return read_json(path, "delete it to roll the expert out again")


def _episode(result: dict) -> dict:
    """An episode's record in a per-episode file, from an `EpisodeResult` as a dict."""
    return {"seed": result["seed"], "success": result["success"], "goal_achieved_steps": result["goal_achieved_steps"],
            "steps": result["length"]}


def _summary(report: dict) -> dict:
    return {"success_rate": report["success_rate"], "success_ci95": report["success_ci95"],
            "episodes": report["episodes"], "seeds": report["seeds"]}


# ---------------------------------------------------------------- runners
def _execute(spec: RunSpec, budget: Budget, root: Path, progress: bool) -> list[dict]:
    """Run `spec` at `budget` (as its task runs it); its curve: one point per evaluation (trajectories,
    wall_seconds, steps, success_rate)."""
    folder = spec.run_folder(root)
    if spec.name == "visual-rl":
        return _visual_rl(spec, budget, root, folder, progress)
    if spec.experiment == "few-demo":
        return _few_demo(spec, budget, root, folder, progress)
    camera, touch = spec.student_view()
    factors, level = spec.randomization()
    decay = 1.0 if spec.name == "bc" else 0.2  # BC: β = 1 in every round; DAgger: the authors' 1, 0.2, 0.04, ...
    options = DaggerConfig(task=spec.task, rounds=budget.rounds, episodes_per_round=budget.episodes_per_round,
                           epochs_per_round=budget.epochs_per_round,
                           schedule=BetaSchedule(beta0=1.0, decay=decay), size=budget.size,
                           episode_seed=1000 * spec.seed, variant=budget.expert, randomize=factors,
                           randomize_level=level)
    trainer = TrainConfig(batch_size=budget.batch_size, seed=spec.seed, lr_schedule=budget.lr_schedule,
                          eval_episodes=budget.eval_episodes, eval_workers=budget.workers,
                          eval_shift=factors, eval_shift_level=level)  # a randomised run: also on its own shifts
    train_run(compose("dagger", options, PolicyOptions(camera=camera, use_touch=touch), trainer), folder,
              progress=progress)
    return [{"trajectories": r.trajectories, "wall_seconds": r.wall_seconds, "steps": r.steps,
             "success_rate": r.success_rate, "eval_episodes": budget.eval_episodes, "beta": r.beta,
             **({} if r.shifted_success_rate is None else {"shifted_success_rate": r.shifted_success_rate})}
            for r in read_rounds(folder)]


def _visual_rl(spec: RunSpec, budget: Budget, root: Path, folder: Path, progress: bool) -> list[dict]:
    """PPO for `rl_timesteps`, or (`rl_wall_matched`) for the wall time of the same task and seed's fig4 DAgger run,
    evaluated about five times along the way."""
    per_iteration = budget.rl_n_steps * budget.rl_envs
    timesteps, minutes = budget.rl_timesteps, None
    iterations = max(1, timesteps // per_iteration)
    if budget.rl_wall_matched:
        minutes = _dagger_minutes(spec, root)
        timesteps, iterations = 10**9, max(5, round(minutes * 60 / _SECONDS_PER_ITERATION))
    trainer = RLConfig(timesteps=timesteps, envs=budget.rl_envs, n_steps=budget.rl_n_steps,
                       batch_size=min(256, per_iteration), n_epochs=budget.rl_ppo_epochs,
                       eval_every=max(1, iterations // 5), eval_episodes=budget.eval_episodes,
                       eval_workers=budget.workers, seed=spec.seed, max_minutes=minutes)
    run = compose("visual-rl", VisualRLConfig(task=spec.task, size=budget.size), PolicyOptions(),
                  trainer)
    train_run(run, folder, resume=(folder / "config.json").exists(), progress=progress)
    lines = read_metrics(folder / METRICS)
    return [{"trajectories": m["trajectories"], "wall_seconds": m["wall_seconds"], "steps": m["step"],
             "success_rate": m["success_rate"], "eval_episodes": budget.eval_episodes}
            for m in lines if m.get("success_rate") is not None]


def _few_demo(spec: RunSpec, budget: Budget, root: Path, folder: Path, progress: bool) -> list[dict]:
    """BC of one policy class (with its recipe, `FewDemo.recipes`) on the seed's few demonstrations (every one
    trained on, none held out), evaluated on validation seeds every `eval_every` epochs."""
    settings = budget.few_demo
    demos = _few_demos_path(spec.task, spec.seed, root)
    if not demos.is_file():
        raise ConfigError(f"{demos} holds no demonstrations yet: `reproduce` collects them before the runs "
                          f"(`dexvil reproduce few-demo --tasks {spec.task} …`).")
    policy, augment, touch = spec.few_demo_student()
    recipe = settings.recipe(policy)
    encoder = _encoder_source(spec, recipe.encoder_from, root)
    trainer = TrainConfig(epochs=settings.epochs, batch_size=settings.batch_size, seed=spec.seed, augment=augment,
                          hold_out=False, eval_every=settings.eval_every, eval_episodes=settings.eval_episodes,
                          eval_workers=budget.workers, ema=recipe.ema, init_encoder=encoder and str(encoder))
    student = PolicyOptions(policy=policy, use_touch=touch, policy_options=dict(recipe.options))
    run = compose("bc", BCConfig(dataset=str(demos)), student, trainer)
    train_run(run, folder, resume=(folder / "config.json").exists(), progress=progress)
    encoder_training = read_metrics(encoder / METRICS)[-1]["train_seconds"] if encoder else 0.0
    curve, evaluating = [], 0.0
    for line in read_metrics(folder / METRICS):
        if line.get("success_rate") is None:
            continue
        evaluating += line["eval_seconds"]
        curve.append({"epoch": line["epoch"], "steps": line["step"], "trajectories": settings.demos,
                      "wall_seconds": encoder_training + line["train_seconds"] + evaluating,
                      "success_rate": line["success_rate"], "eval_episodes": line["eval_episodes"]})
    return curve


def _encoder_source(spec: RunSpec, policy: str | None, root: Path) -> Path | None:
    """The run folder of `policy`'s few-demo run of the same task, seed and touch as `spec`, whose trained encoder
    `spec`'s starts from (None: no `policy`)."""
    if policy is None:
        return None
    from dexvil.networks.policy import has_checkpoint  # torch: only where a recipe names an encoder

    source = spec.few_demo_class_run(policy)
    folder = source.run_folder(root)
    if not (source.folder(root) / RESULT).is_file() or not has_checkpoint(folder):
        raise ConfigError(f"{spec.title()} starts its encoder from {source.title()}, which has not finished here "
                          f"({folder}): run that first (the local executor does, in the plan's order); if its "
                          "result.json is here without its run folder, delete the result.json to train it again.")
    return folder


def _few_demos_path(task: str, seed: int, root: Path) -> Path:
    """Where a few-demo seed's demonstrations of `task` are, which all its policy classes learn from."""
    return Path(root) / "few-demo" / task / "demos" / f"seed{seed}.hdf5"


def collect_few_demos(task: str, seed: int, budget: Budget, root: Path) -> Path:
    """A few-demo seed's demonstrations, collected or completed: the first episodes the expert solves from seed
    1000·seed of the training range, failed ones rolled out again with the next seeds (3D Diffusion Policy keeps
    only solved demonstrations too)."""
    from dexvil.jobs.collect import CollectConfig, collect

    path = _few_demos_path(task, seed, root)
    collect(CollectConfig(task=task, episodes=budget.few_demo.demos, out=path, size=budget.few_demo.size,
                          seed=1000 * seed, variant=budget.expert, workers=budget.workers, only_success=True,
                          top_up=True), progress=False)
    return path


_SECONDS_PER_ITERATION = 9
"""A rough PPO iteration (1,024 env steps at 64², 2 environments, 2 cores; door's wall-matched run: 344 in 3,042 s):
only sets how often it is evaluated, about five times."""


def _dagger_minutes(spec: RunSpec, root: Path) -> float:
    """The wall time of fig4's DAgger run of the same task and seed, which runs before visual RL in the plan."""
    dagger = RunSpec("fig4", spec.task, "dagger", spec.seed).folder(root) / RESULT
    if not dagger.is_file():
        raise ConfigError(f"Visual RL trains for the wall time of {spec.task}'s DAgger run, which has no result yet "
                          f"({dagger}): run fig4's DAgger seed {spec.seed} first (the local executor does).")
    return read_json(dagger, "delete it to rerun that run")["wall_seconds"] / 60


def _table1_views_sheet(budget: Budget, root: Path) -> Path:
    """`OUT/table1/pen/views.png`: one expert episode's frame from every Table I camera, side by side."""
    from dexvil.jobs.collect import CollectConfig, collect

    folder = Path(root) / "table1" / "pen"
    sheet = folder / "views.png"
    if not sheet.is_file():  # drawn from one episode of seed 0, which never changes
        episode = folder / "views_episode.hdf5"
        collect(CollectConfig(task="pen", episodes=1, out=episode, cameras=TABLE1_CAMERAS, size=budget.size,
                              variant=budget.expert), progress=False)
        contact_sheet(episode, TABLE1_CAMERAS, sheet, step=50)
    return sheet
