"""`dexvil reproduce` at the smoke budget, end to end for each experiment, and plotting from the JSON alone."""

import json
import shutil

import pytest

from dexvil.cli.commands import main
from dexvil.core.intervals import wilson_interval
from dexvil.core.protocol import TEST, VALIDATION_FINAL_SEED
from dexvil.core.shifts import FACTORS
from dexvil.experiments.plan import (
    BUDGETS,
    LEROBOT_REFERENCE,
    PAPER_FIGURES,
    PAPER_TABLE1,
    RANDOMIZED_HELD_OUT,
    TABLE1_CAMERAS,
    plan,
    read_results,
)
from dexvil.experiments.plots import plot_reproduction
from dexvil.experiments.summary import few_demo_table
from dexvil.networks.policy import read_run_config

pytest.importorskip("stable_baselines3")


def test_budgets_per_task():
    long = BUDGETS["cpu-long"]
    pen, relocate, door = (long.for_task(task) for task in ("pen", "relocate", "door"))
    assert (pen.size, relocate.size, door.size) == (64, 64, 64)
    assert (relocate.epochs_per_round, pen.epochs_per_round) == (15, 3)
    assert (relocate.rounds, pen.rounds, door.rounds) == (9, 5, 5)
    assert (pen.episodes_per_round, relocate.episodes_per_round) == (100, 40)
    assert (pen.expert, long.for_task("hammer").expert) == ("hand_vil_cp", "hand_dapg")
    assert (pen.lr_schedule, door.lr_schedule) == ("cosine", "constant")
    assert (long.test_episodes, long.validation_final_episodes, long.rl_wall_matched) == (500, 100, True)


def test_plans():
    assert [(r.task, r.name) for r in plan("fig4", ("door",), 1)] == [("door", "bc"), ("door", "dagger"),
                                                                      ("door", "visual-rl")]
    assert len(plan("fig5", ("door", "pen"), 3)) == 12
    assert [(r.name, r.seed) for r in plan("fig4", ("pen",), 2, rl_seeds=1)] == [
        ("bc", 0), ("bc", 1), ("dagger", 0), ("dagger", 1), ("visual-rl", 0)]
    table = plan("table1", ("door",), 1)
    assert {r.task for r in table} == {"pen"} and len(table) == 16
    assert [r.name for r in plan("table1", ("pen",), 1, views=("vil_camera", "view_1"))] == [
        "view_1/touch", "view_1/no-touch", "vil_camera/touch", "vil_camera/no-touch"], "in the table's order"
    with pytest.raises(ValueError, match="Unknown Table I view 'close'"):
        plan("table1", ("pen",), 1, views=("close",))
    with pytest.raises(ValueError, match="Unknown experiment 'fig9'"):
        plan("fig9", ("pen",), 1)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    for experiment in ("fig4", "fig5"):
        assert main(["reproduce", experiment, "--tasks", "pen", "--seeds", "1", "--budget", "smoke",
                     "--out", str(out)]) == 0
    return out


def test_fig4_and_fig5_smoke_runs_write_results_and_figures(smoke, capsys):
    results = read_results(smoke)
    names = sorted((r["experiment"], r["name"]) for r in results)
    assert names == [("fig4", "bc"), ("fig4", "dagger"), ("fig4", "visual-rl"), ("fig5", "no-touch"),
                     ("fig5", "touch")]
    by_name = {(r["experiment"], r["name"]): r for r in results}
    bc, dagger = by_name["fig4", "bc"], by_name["fig4", "dagger"]
    assert [p["beta"] for p in bc["curve"]] == [1.0, 1.0] and [p["beta"] for p in dagger["curve"]] == [1.0, 0.2]
    assert [p["trajectories"] for p in bc["curve"]] == [p["trajectories"] for p in dagger["curve"]] == [1, 2]
    assert all(0.0 <= r["success_rate"] <= 1.0 for r in results)
    # fig5's touch run is fig4's DAgger run, trained once
    assert by_name["fig5", "touch"]["curve"] == dagger["curve"]
    assert by_name["fig5", "touch"]["wall_seconds"] == dagger["wall_seconds"] > 0
    assert by_name["fig5", "touch"]["run_folder"] == "fig4/pen/dagger/seed0/run"
    assert not (smoke / "fig5" / "pen" / "touch" / "seed0" / "run").exists()
    # every run's final student on the test seeds, beside the expert on the same episodes, and on validation seeds
    expert = json.loads((smoke / "experts" / "pen" / "hand_dapg" / f"seed{TEST.first}_n2.json").read_text())
    for (experiment, name), result in by_name.items():
        folder = smoke / experiment / "pen" / name / "seed0"
        episodes = json.loads((folder / "test_episodes.json").read_text())
        assert [e["seed"] for e in episodes] == [TEST.first, TEST.first + 1] and all(e["steps"] == 100 for e in episodes)
        assert [e["expert_success"] for e in episodes] == [e["success"] for e in expert]
        assert result["test"]["episodes"] == 2 and result["test"]["seeds"] == [TEST.first, TEST.first + 1]
        assert result["test"]["success_rate"] == sum(e["success"] for e in episodes) / 2
        assert result["test"]["expert_success_rate"] == sum(e["success"] for e in expert) / 2
        validation = json.loads((folder / "validation_episodes.json").read_text())
        assert [e["seed"] for e in validation] == [VALIDATION_FINAL_SEED] == result["validation_final"]["seeds"][:1]
        assert (result["size"], result["expert"]) == (32, "hand_dapg")
        provenance = result["provenance"]
        assert provenance["seed_ranges"]["test"]["first"] == TEST.first and len(provenance["commit"]) == 40
        trained_by = "fig4" if (experiment, name) == ("fig5", "touch") else experiment  # the run it shares
        assert provenance["command"] == f"dexvil reproduce {trained_by} --tasks pen --seeds 1 --budget smoke --out OUT"
    assert by_name["fig5", "touch"]["test"] == dagger["test"], "evaluated once, in the shared run folder"
    # the budget's per-task settings reach the trainer: smoke decays pen's rate within each round
    for run in ("bc", "dagger"):
        folder = smoke / "fig4" / "pen" / run / "seed0" / "run"
        lines = [json.loads(line) for line in (folder / "metrics.jsonl").read_text().splitlines()]
        rates = [line["lr"] for line in lines if "lr" in line]
        train = json.loads((folder / "config.json").read_text())["train"]
        assert train["lr_schedule"] == by_name["fig4", run]["settings"]["lr_schedule"] == "cosine"
        assert len(rates) == 2 and all(rate < train["lr"] for rate in rates)
    assert all(p["eval_episodes"] == 1 for r in results for p in r["curve"])
    assert (smoke / "fig4" / "fig4_pen.png").stat().st_size > 10_000
    assert (smoke / "fig5" / "fig5_pen.png").is_file()


def test_rerun_skips_finished_runs_and_plot_uses_the_json_alone(smoke, tmp_path, capsys):
    smoke = shutil.copytree(smoke, tmp_path / "copy")  # the other tests read the run folders this one deletes
    result = smoke / "fig4" / "pen" / "bc" / "seed0" / "result.json"
    stamp = result.stat().st_mtime_ns
    assert main(["reproduce", "fig4", "--tasks", "pen", "--seeds", "1", "--budget", "smoke", "--out", str(smoke)]) == 0
    assert result.stat().st_mtime_ns == stamp
    (smoke / "fig4" / "fig4_pen.png").unlink()
    for run in smoke.rglob("run"):  # the runs themselves are not needed to draw the figures
        if run.is_dir():
            shutil.rmtree(run)
    capsys.readouterr()
    assert main(["plot", str(smoke)]) == 0
    assert "fig4_pen.png" in capsys.readouterr().out and (smoke / "fig4" / "fig4_pen.png").is_file()


def test_runs_names_the_runs_of_an_experiment_to_run_alone(smoke, tmp_path, capsys):
    smoke = shutil.copytree(smoke, tmp_path / "copy")
    for name in ("bc", "visual-rl"):
        (smoke / "fig4" / "pen" / name / "seed0" / "result.json").unlink()
    args = ["reproduce", "fig4", "--tasks", "pen", "--seeds", "1", "--budget", "smoke", "--out", str(smoke)]
    capsys.readouterr()
    assert main([*args, "--runs", "visual-rl"]) == 0
    printed = capsys.readouterr().out
    assert "visual-rl" in printed and " bc " not in printed and "dagger" not in printed
    assert (smoke / "fig4" / "pen" / "visual-rl" / "seed0" / "result.json").is_file()
    assert not (smoke / "fig4" / "pen" / "bc" / "seed0" / "result.json").exists(), "not run"
    assert main([*args, "--runs", "dagger", "ppo"]) == 2
    assert "Unknown run 'ppo' of fig4: choose from bc, dagger, visual-rl." in capsys.readouterr().err


def test_fig5_touch_takes_fig4_dagger_result_without_its_run_folder(smoke, tmp_path):
    """A checkout with fig4's committed results but no run folders does not train fig4's DAgger run again."""
    out = tmp_path / "out"
    shutil.copytree(smoke, out, ignore=shutil.ignore_patterns("run"))
    touch = out / "fig5" / "pen" / "touch" / "seed0"
    shutil.rmtree(touch)
    assert main(["reproduce", "fig5", "--tasks", "pen", "--seeds", "1", "--budget", "smoke", "--out", str(out)]) == 0
    dagger = out / "fig4" / "pen" / "dagger" / "seed0"
    assert not (dagger / "run").exists(), "not trained again"
    result, twin = (json.loads((folder / "result.json").read_text()) for folder in (touch, dagger))
    assert result == twin | {"experiment": "fig5", "name": "touch"}
    assert (touch / "test_episodes.json").read_bytes() == (dagger / "test_episodes.json").read_bytes()


def _summary_rows(path):
    """summary.md's table as {(experiment, task, run): the other cells}."""
    rows = [[cell.strip() for cell in line.split("|")[1:-1]] for line in path.read_text().splitlines()
            if line.startswith(("| fig", "| table1"))]
    table = {tuple(cells[:3]): cells[3:] for cells in rows}
    assert len(table) == len(rows), "one row per run"
    return table


def test_summary_sets_every_paper_number_beside_the_measured_one(smoke):
    assert smoke / "summary.md" in plot_reproduction(smoke)
    rows = _summary_rows(smoke / "summary.md")
    for (experiment, task, name), paper in PAPER_FIGURES.items():
        assert rows[experiment, task, name][0] == paper
    assert rows["fig4", "hammer", "bc"][1:] == ["not run yet"] + [""] * 8
    table1 = {key: cells for key, cells in rows.items() if key[0] == "table1"}
    assert len(table1) == 16 and rows["table1", "pen", "view_5, no-touch"][:2] == ["0.76", "not run yet"]
    assert [rows["table1", "pen", f"{view}, touch"][0] for view in TABLE1_CAMERAS] == [
        f"{p / 100:.2f}" for p in PAPER_TABLE1[True]] + ["–", "–"]
    bc = json.loads((smoke / "fig4" / "pen" / "bc" / "seed0" / "result.json").read_text())
    rate = bc["test"]["success_rate"]
    low, high = wilson_interval(round(2 * rate), 2)
    first = TEST.first
    assert rows["fig4", "pen", "bc"][:6] == [
        "0.70", f"**{rate:.3f}** ({low:.3f}-{high:.3f}; 2 episodes, seeds {first}-{first + 1})", f"{rate:.2f}",
        f"{bc['test']['expert_success_rate']:.2f}",
        f"{rate / bc['test']['expert_success_rate']:.2f}" if bc["test"]["expert_success_rate"] else "–",
        rows["fig4", "pen", "bc"][5]]
    assert rows["fig4", "pen", "bc"][5].endswith("; 1 episodes, seeds 100000-100000)")
    assert rows["fig4", "pen", "bc"][6:] == ["1", "32²", f"2, {bc['curve'][-1]['steps']}",
                                             f"{bc['wall_seconds'] / 60:.0f} min"]
    summary = (smoke / "summary.md").read_text()
    assert "- fig4 pen, test episodes (2; 1 and 1 seeds): DAgger" in summary
    assert "- fig5 pen, test episodes (2; 1 and 1 seeds): touch" in summary
    assert rows["fig5", "pen", "touch"][1:] == rows["fig4", "pen", "dagger"][1:], "the same run"


def _check_table1(out, views):
    """Table I from a smoke run of `views`: a measured cell for each of them, the paper's rows, the contact sheet,
    and each cell a DAgger run (pen's budget) whose student learns from that view, with and without touch."""
    table = (out / "table1" / "table1.md").read_text()
    assert "| paper, with touch | " + " | ".join(map(str, PAPER_TABLE1[True])) + " | – | – |" in table
    header = next(line for line in table.splitlines() if line.startswith("| | "))
    columns = header.strip("| ").split(" | ")
    assert columns == list(TABLE1_CAMERAS) and "| view_5_no_table |" in table
    for row in (line for line in table.splitlines() if line.startswith("| dexvil")):
        cells = row.strip("| ").split(" | ")[1:]
        assert [cell.endswith(", n=1)") for cell in cells] == [view in views for view in columns], row
        assert all(cell == "–" for cell, view in zip(cells, columns, strict=True) if view not in views)
    assert (out / "table1" / "pen" / "views.png").stat().st_size > 5_000
    for touch in ("touch", "no-touch"):  # each view's validation curve
        assert (out / "table1" / f"table1_pen_{touch}.png").stat().st_size > 5_000
    for view in views:
        for touch in ("touch", "no-touch"):
            result = json.loads((out / "table1" / "pen" / view / touch / "seed0" / "result.json").read_text())
            assert [(p["trajectories"], p["beta"]) for p in result["curve"]] == [(1, 1.0), (2, 0.2)], "DAgger's rounds"
            assert result["success_rate"] == result["curve"][-1]["success_rate"]
            assert result["test"]["episodes"] == 2 and result["settings"]["lr_schedule"] == "cosine"
            run_config = json.loads((out / result["run_folder"] / "config.json").read_text())
            assert (run_config["env"]["camera"], run_config["model"]["use_touch"]) == (view, touch == "touch")


def test_table1_smoke_on_two_views_and_an_unknown_view(tmp_path, capsys):
    views = ["vil_camera", "view_3_no_table"]
    assert main(["reproduce", "table1", "--seeds", "1", "--budget", "smoke", "--views", *views,
                 "--out", str(tmp_path)]) == 0
    _check_table1(tmp_path, views)
    assert sorted(p.parent.name for p in (tmp_path / "table1" / "pen").glob("*/*/seed0")) == [
        "no-touch", "no-touch", "touch", "touch"]
    # vil_camera's cells are Fig. 5's runs (fig4's DAgger for touch), trained once: Fig. 5 takes their results
    cells = {touch: json.loads((tmp_path / "table1" / "pen" / "vil_camera" / touch / "seed0" / "result.json")
                               .read_text()) for touch in ("touch", "no-touch")}
    assert (cells["touch"]["run_folder"], cells["no-touch"]["run_folder"]) == (
        "fig4/pen/dagger/seed0/run", "fig5/pen/no-touch/seed0/run")
    assert main(["reproduce", "fig5", "--tasks", "pen", "--seeds", "1", "--budget", "smoke",
                 "--out", str(tmp_path)]) == 0
    for touch, cell in cells.items():
        fig5 = json.loads((tmp_path / "fig5" / "pen" / touch / "seed0" / "result.json").read_text())
        assert fig5["curve"] == cell["curve"] and fig5["test"] == cell["test"], "not trained again"
    capsys.readouterr()
    assert main(["reproduce", "table1", "--budget", "smoke", "--views", "view_9", "--out", str(tmp_path)]) == 2
    assert ("Unknown Table I view 'view_9': choose from " + ", ".join(TABLE1_CAMERAS) + ".") in capsys.readouterr().err


@pytest.mark.slow
def test_table1_smoke_on_every_view(tmp_path):
    assert main(["reproduce", "table1", "--seeds", "1", "--budget", "smoke", "--out", str(tmp_path)]) == 0
    _check_table1(tmp_path, list(TABLE1_CAMERAS))
    assert (tmp_path / "table1" / "table1.md").read_text().count(", n=1)") == 16

def test_visual_rl_at_equal_wall_time_trains_as_long_as_its_tasks_dagger_run(tmp_path, monkeypatch):
    from dataclasses import replace

    from dexvil.core.errors import ConfigError
    from dexvil.experiments.reproduce import run_and_save

    monkeypatch.setitem(BUDGETS, "smoke", replace(BUDGETS["smoke"], rl_wall_matched=True, test_episodes=0,
                                                  validation_final_episodes=0))
    dagger, rl = (spec for spec in plan("fig4", ("door",), 1) if spec.name in ("dagger", "visual-rl"))
    with pytest.raises(ConfigError, match="wall time of door's DAgger run, which has no result yet"):
        run_and_save(rl, "smoke", tmp_path)
    run_and_save(dagger, "smoke", tmp_path)
    wall = json.loads((dagger.folder(tmp_path) / "result.json").read_text())["wall_seconds"]
    result = json.loads((run_and_save(rl, "smoke", tmp_path)).read_text())
    config = json.loads((tmp_path / result["run_folder"] / "config.json").read_text())["train"]
    assert config["max_minutes"] == pytest.approx(wall / 60) and config["timesteps"] == 10**9
    assert result["wall_seconds"] >= wall, "PPO stops after the iteration that crosses DAgger's wall time"


def test_robustness_scores_the_final_students_under_each_shift_and_all_at_once(smoke, tmp_path, capsys):
    out = shutil.copytree(smoke, tmp_path / "sweep")
    argv = ["reproduce", "robustness", "--out", str(out), "--episodes", "1", "--factors", "fov,table_color",
            "--levels", "hard", "--workers", "1"]
    assert main(argv) == 0
    table = (out / "robustness" / "robustness.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| pen |")]
    assert len(rows) == 3 * 3 + 1 + 3 + 3, "3 students × (2 factors + all), touch − no touch clean and per shift, " \
                                           "mean drops"
    touch = [row for row in rows if row.startswith(("| pen | clean |", "| pen | fov | hard |"))]
    assert len(touch) == 2 and touch[0].endswith("| – |") and touch[1].count(" to ") == 2, "success and drop"
    assert {row.split(" | ")[1] for row in rows[:9]} == {"bc", "dagger", "no-touch"}
    cell = out / "robustness" / "pen" / "dagger" / "seed0" / "all-hard.json"
    assert [e["seed"] for e in json.loads(cell.read_text())] == [TEST.first]
    dagger = json.loads((out / "fig4" / "pen" / "dagger" / "seed0" / "test_episodes.json").read_text())[0]
    assert f"| pen | dagger | fov | hard | {float(dagger['success']):.2f} |" in table, "clean: its first test episode"
    assert (out / "robustness" / "robustness.png").stat().st_size > 5_000
    stamp = cell.stat().st_mtime_ns
    assert main(argv) == 0 and cell.stat().st_mtime_ns == stamp, "a rerun scores no cell again"
    shutil.rmtree(out / "fig4" / "pen" / "bc" / "seed0" / "run")
    (out / "robustness" / "robustness.md").unlink()
    assert main(["plot", str(out)]) == 0, "drawing the table from the scored cells needs no run folder"
    assert (out / "robustness" / "robustness.md").read_text() == table
    (out / "robustness" / "pen" / "bc" / "seed0" / "fov-hard.json").unlink()
    capsys.readouterr()
    assert main(argv) == 0, "a student whose run folder is gone keeps its cells; the others are scored"
    assert "fig4/pen/bc/seed0/run is gone: that student's unscored cells are left out" in capsys.readouterr().err
    kept = (out / "robustness" / "robustness.md").read_text()
    assert "| pen | bc | fov | hard |" not in kept and "| pen | bc | table_color | hard |" in kept
    assert [line for line in kept.splitlines() if "| dagger |" in line] == [
        line for line in table.splitlines() if "| dagger |" in line]
    shutil.rmtree(out / "robustness")
    for folder in ("fig4/pen/dagger", "fig5/pen/no-touch"):
        shutil.rmtree(out / folder / "seed0" / "run")
    assert main(argv) == 2 and "the student's run folder is needed" in capsys.readouterr().err, "nothing to score"


def test_randomized_students_train_under_shifts_and_join_the_robustness_table(smoke, tmp_path):
    out = shutil.copytree(smoke, tmp_path / "sweep")
    assert main(["reproduce", "randomized", "--tasks", "pen", "--seeds", "1", "--budget", "smoke", "--out",
                 str(out)]) == 0
    runs = {name: read_run_config(out / "randomized" / "pen" / name / "seed0" / "run") for name in ("all", "held-out")}
    assert runs["all"].algo_config["randomize"] == ",".join(FACTORS)
    assert runs["held-out"].algo_config["randomize"] == ",".join(f for f in FACTORS if f != RANDOMIZED_HELD_OUT)
    assert {run.algo_config["randomize_level"] for run in runs.values()} == {"hard"}
    assert {(run.train["eval_shift"], run.train["eval_shift_level"]) for run in runs.values()} == {
        (run.algo_config["randomize"], "hard") for run in runs.values()}, "validated on its own shifts too"
    curve = json.loads((out / "randomized" / "pen" / "all" / "seed0" / "result.json").read_text())["curve"]
    assert all(point["shifted_success_rate"] is not None for point in curve)
    assert main(["reproduce", "robustness", "--out", str(out), "--episodes", "1", "--levels", "hard", "--workers", "1",
                 "--factors", f"fov,{RANDOMIZED_HELD_OUT}"]) == 0
    table = (out / "robustness" / "robustness.md").read_text()
    assert f"| pen | held-out | {RANDOMIZED_HELD_OUT} | hard |" in table
    mean_drop = [line for line in table.splitlines() if line.startswith("| pen | held-out | hard |")]
    assert len(mean_drop) == 1 and mean_drop[0].split(" | ")[4] == "1", "fov alone: the held-out factor is apart"
    clean = [line for line in table.splitlines() if line.startswith(("| pen | all | 0", "| pen | all | 1"))]
    assert len(clean) == 1 and clean[0].endswith("| 2 |"), "beside fig4's DAgger on its 2 test episodes"
    section = table.split("Does randomised training hold success up")[1].split("\n\n")[1]
    against = [line.split(" | ")[1:4] for line in section.splitlines()[2:]]
    assert against == [["all", "mean of 2 factors", "hard"], ["all", "all", "hard"],
                       ["held-out", "mean of 1 factor", "hard"], ["held-out", f"{RANDOMIZED_HELD_OUT} (held out)", "hard"],
                       ["held-out", "all", "hard"]], "randomised − DAgger under the same shifts"


def test_plans_the_few_demo_protocol():
    runs = plan("few-demo", ("door",), 3)
    assert [(r.name, r.seed) for r in runs if r.seed > 0] == [(name, seed) for name in ("visuomotor", "diffusion", "act")
                                                              for seed in (1, 2)]
    assert sorted(r.name for r in runs if r.seed == 0) == sorted(
        ["visuomotor", "diffusion", "act", "visuomotor/no-augment", "visuomotor/no-touch", "diffusion/no-touch",
         "act/no-touch"])
    assert [r.few_demo_student() for r in runs[:1]] == [("visuomotor", "shift", True)]


def _few_demo_result(name: str, successes: list[bool]) -> dict:
    """A few-demo result as the sweep (or scripts/lerobot_diffusion.py) writes it, with its test episodes."""
    episodes = [{"seed": TEST.first + i, "success": s, "expert_success": True} for i, s in enumerate(successes)]
    return {"experiment": "few-demo", "task": "door", "name": name, "seed": 0, "size": 84, "best5_validation": 0.5,
            "curve": [{"epoch": 300, "steps": 9600, "success_rate": 0.5}], "wall_seconds": 3600.0,
            "test": {"success_rate": sum(successes) / len(successes), "expert_success_rate": 1.0},
            "per_episode": {"test": episodes}}


def test_the_few_demo_table_sets_lerobots_run_after_dexvils_classes_and_names_it():
    dexvil_only = few_demo_table([_few_demo_result("diffusion", [True, False])])
    assert not any(LEROBOT_REFERENCE in line for line in dexvil_only)
    lines = few_demo_table([_few_demo_result(LEROBOT_REFERENCE, [False, False]),
                            _few_demo_result("diffusion", [True, False])])
    rows = [line for line in lines if line.startswith("| door |")]
    assert [row.split(" | ")[1] for row in rows] == ["diffusion", LEROBOT_REFERENCE]
    assert "**0.000** (0.000-0.658; 2 episodes" in rows[1], "its test episodes, Wilson for one seed"
    assert "LeRobot's own DiffusionPolicy" in lines[1] and "no input for touch" in lines[1]


def test_few_demo_smoke_trains_every_class_on_the_same_demonstrations(tmp_path, capsys):
    out = tmp_path / "few"
    assert main(["reproduce", "few-demo", "--tasks", "door", "--seeds", "1", "--budget", "smoke",
                 "--out", str(out)]) == 0
    results = {r["name"]: r for r in read_results(out)}
    assert len(results) == 7
    assert [p.name for p in (out / "few-demo" / "door" / "demos").iterdir()] == ["seed0.hdf5"], "shared by every class"
    for name, result in results.items():
        config = json.loads((out / result["run_folder"] / "config.json").read_text())
        policy, _, ablation = name.partition("/")
        assert config["model"]["type"] == policy and config["model"]["use_touch"] == (ablation != "no-touch")
        assert config["train"]["augment"] == ("none" if ablation == "no-augment" else "shift")
        assert config["train"]["hold_out"] is False and config["train"]["eval_seed"] == 10000, "validation seeds"
        if policy == "diffusion":  # 3D Diffusion Policy's recipe, its encoder from the paper's network's run
            assert {key: config["model"][key] for key in ("prediction", "horizon", "action_steps")} == \
                {"prediction": "sample", "horizon": 4, "action_steps": 3} and config["train"]["ema"] == 0.999
            source = out / results[name.replace("diffusion", "visuomotor")]["run_folder"]  # same touch
            assert config["train"]["init_encoder"] == str(source)
            source_training = json.loads((source / "metrics.jsonl").read_text().splitlines()[-1])["train_seconds"]
            assert result["wall_seconds"] > source_training, "its encoder's training counts in its wall time"
        else:
            assert config["train"]["ema"] == 0.0 and config["train"]["init_encoder"] is None
        assert result["test"]["seeds"] == [TEST.first, TEST.first + 1] and 0 <= result["best5_validation"] <= 1
        assert result["curve"][-1]["steps"] == 13, "both demonstrations trained on (400 steps, batches of 32)"
    summary = (out / "summary.md").read_text()
    assert "| door | diffusion | 50 ± 5 | 62 ± 4 |" in summary
    assert (out / "few-demo" / "few-demo_door.png").stat().st_size > 10_000


def test_a_diffusion_run_before_the_run_its_encoder_starts_from_is_refused_in_one_sentence(tmp_path, capsys):
    assert main(["reproduce", "few-demo", "--tasks", "door", "--seeds", "1", "--budget", "smoke", "--runs",
                 "diffusion", "--out", str(tmp_path)]) != 0
    error = capsys.readouterr().err
    assert "starts its encoder from few-demo door visuomotor seed 0, which has not finished here" in error
    assert "Traceback" not in error
    assert not (tmp_path / "few-demo" / "door" / "diffusion" / "seed0" / "result.json").exists()
