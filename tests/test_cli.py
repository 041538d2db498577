"""The CLI, run in-process through `main([...])`."""

import json
import os
import subprocess
import sys

import imageio.v2 as imageio
import pytest

from dexvil.cli.commands import main


def test_tasks_table(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert "AdroitHandPenSparse-v1" in out and "view_5" in out


def test_experts_fetch_list_and_eval_json(capsys):
    assert main(["experts", "fetch", "--task", "door", "--task", "pen"]) == 0
    assert "hand_dapg door:" in capsys.readouterr().out
    assert main(["experts", "list"]) == 0
    listing = capsys.readouterr().out
    assert listing.count("cached ") >= 2 and "aravindr93/hand_dapg/9a1de23" in listing
    assert main(["experts", "eval", "--task", "pen", "--episodes", "3", "--seed", "5", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert {"success_rate", "episodes", "mean_return", "seconds_per_episode"} <= set(report)
    assert report["episodes"] == 3 and [e["seed"] for e in report["per_episode"]] == [5, 6, 7]
    assert report["horizon"] == 100


def test_experts_eval_text(capsys):
    assert main(["experts", "eval", "--task", "door", "--episodes", "2", "--workers", "2", "--horizon", "50"]) == 0
    out = capsys.readouterr().out
    assert "door (hand_dapg, horizon 50): success 0.00" in out and "s/episode" in out


def test_experts_import_needs_trust_for_unknown_files(tmp_path, experts_dir, capsys):
    copy = tmp_path / "policy.pickle"
    copy.write_bytes((experts_dir / "hand_dapg/hammer-v0.pickle").read_bytes() + b"\n")
    assert main(["experts", "import", str(copy), "--task", "hammer"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dexvil: error: ") and "pass --trust" in err and err.count("\n") == 1
    assert main(["experts", "import", str(copy), "--task", "hammer", "--trust", "--variant", "mine"]) == 0
    assert "as the mine hammer expert" in capsys.readouterr().out


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["experts", "fetch", "--task", "door"]) == 0
    assert main(["experts", "fetch", "--task", "door", "--source", str(tmp_path)]) == 0, "cached: source unused"
    capsys.readouterr()
    assert main(["experts", "fetch", "--task", "door", "--source", str(tmp_path), "--force"]) == 2
    err = capsys.readouterr().err
    assert "Could not read" in err and "DEXVIL_EXPERTS_URL" in err
    with pytest.raises(SystemExit):
        main(["experts", "eval", "--task", "drawer"])
    assert "invalid choice: 'drawer'" in capsys.readouterr().err


def test_demo_runs_the_pipeline_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--demos", "2", "--size", "32", "--epochs", "1", "--eval-episodes", "2", "--workers", "1",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["demos"] == 2 and summary["episodes"] == 2 and summary["epochs"] == 1
    assert "learned by behaviour cloning from 2 expert demonstrations" in (out / "summary.md").read_text()
    frames = imageio.mimread(out / "door_student.mp4", memtest=False)
    assert len(frames) == 3 * 200 and frames[0].shape[1] == 2 * 4 * 32
    assert (out / "learning_curve.png").stat().st_size > 1000 and (out / "door_32px.hdf5").is_file()


def test_python_dash_m_and_help():
    result = subprocess.run([sys.executable, "-m", "dexvil", "experts", "eval", "--help"], capture_output=True,
                            check=False, text=True)
    assert result.returncode == 0 and "--workers" in result.stdout and "seed+i" in result.stdout


def test_workers_default_to_the_machines_cores(capsys):
    from dexvil.cli.commands import _parser
    from dexvil.execution.workers import available_cores

    parser = _parser()
    for argv in (["eval", "run"], ["collect", "--task", "door", "--episodes", "1", "--out", "x"],
                 ["render", "--dataset", "a", "--out", "b", "--camera", "fixed"], ["train", "bc", "--out", "r"],
                 ["train", "dagger", "--task", "door", "--out", "r"], ["train", "visual-rl", "--task", "door", "--out", "r"],
                 ["demo"],
                 ["experts", "eval", "--task", "door"]):
        assert parser.parse_args(argv).workers == available_cores(), argv
        assert parser.parse_args([*argv, "--workers", "auto"]).workers == available_cores()
        assert parser.parse_args([*argv, "--workers", "3"]).workers == 3
    for bad in ("0", "many"):
        with pytest.raises(SystemExit):
            parser.parse_args(["eval", "run", "--workers", bad])
    err = capsys.readouterr().err
    assert "workers must be at least 1, got 0" in err and "expected a number of workers or auto, got 'many'" in err
    assert f"{available_cores()} here" in parser._subparsers._group_actions[0].choices["eval"].format_help()


def test_sampler_flags_and_their_bad_input(door_dataset, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train", "--dataset", str(door_dataset), "--out", str(tmp_path / "a"), "--sampler", "random"])
    assert "invalid choice: 'random'" in capsys.readouterr().err
    assert main(["train", "--dataset", str(door_dataset), "--out", str(tmp_path / "b"), "--window", "500"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "window of 500 steps is longer than" in err and "shortest episode (200 steps)" in err
    assert main(["train", "--dataset", str(door_dataset), "--out", str(tmp_path / "c"), "--window", "0"]) == 2
    assert "window must be at least 1 step, got --window 0" in capsys.readouterr().err
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists(), "refused before anything is written"
    assert main(["train", "--dataset", str(door_dataset), "--out", str(tmp_path / "d"), "--epochs", "1",
                 "--batch-size", "64", "--sampler", "iid", "--window", "8"]) == 0
    train = json.loads((tmp_path / "d" / "config.json").read_text())["train"]
    assert (train["sampler"], train["window"]) == ("iid", 8)


def test_global_flags_apply_to_one_command_only(monkeypatch, capsys):
    import os

    monkeypatch.setenv("RAY_ADDRESS", "ray://elsewhere:10001")
    assert main(["--executor", "local", "--ray-address", "ray://head:10001", "--gl", "egl", "tasks"]) == 0
    assert "DEXVIL_EXECUTOR" not in os.environ and os.environ["RAY_ADDRESS"] == "ray://elsewhere:10001"
    assert os.environ.get("MUJOCO_GL") == "egl", "set by `import dexvil` before, and left as it was"


def test_train_config_repeats_a_run_and_flags_override_it(door_dataset, tmp_path, capsys):
    first, again, changed = tmp_path / "first", tmp_path / "again", tmp_path / "changed"
    assert main(["train", "bc", "--dataset", str(door_dataset), "--out", str(first), "--epochs", "1",
                 "--batch-size", "32", "--no-touch", "--frames", "2", "--seed", "3", "--workers", "1"]) == 0
    stored = json.loads((first / "config.json").read_text())
    assert stored["algo"] == {"name": "bc", "dataset": str(door_dataset)}
    assert stored["train"]["seed"] == 3 and stored["model"]["use_touch"] is False and stored["env"]["frames"] == 2
    # No algorithm named: it is the stored run's; every setting comes back.
    assert main(["train", "--config", str(first / "config.json"), "--out", str(again)]) == 0
    assert json.loads((again / "config.json").read_text()) == stored
    assert main(["train", "bc", "--config", str(first), "--out", str(changed), "--lr", "0.001"]) == 0
    assert json.loads((changed / "config.json").read_text())["train"] == {**stored["train"], "lr": 0.001}
    capsys.readouterr()
    assert main(["train", "dagger", "--config", str(first), "--out", str(tmp_path / "x")]) == 2
    assert "is a bc run, not dagger" in capsys.readouterr().err


def test_resume_alone_continues_a_run_with_its_own_settings(door_dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "bc", "--dataset", str(door_dataset), "--out", str(run), "--epochs", "1",
                 "--batch-size", "32", "--no-touch", "--seed", "3", "--workers", "1"]) == 0
    stored = json.loads((run / "config.json").read_text())
    # Neither the algorithm nor the dataset named: both, and every other setting, are the run's own.
    assert main(["train", "--resume", "--out", str(run), "--epochs", "2"]) == 0
    assert json.loads((run / "config.json").read_text())["train"] == {**stored["train"], "epochs": 2}
    assert [json.loads(line)["epoch"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2]
    capsys.readouterr()
    assert main(["train", "bc", "--resume", "--out", str(tmp_path / "none")]) == 2  # nothing there to resume
    assert "--dataset is required (or give --config, or --resume a run in --out)" in capsys.readouterr().err


def test_the_removed_algo_flag_names_the_subcommand_instead(door_dataset, tmp_path, capsys):
    for argv in (["--algo", "dagger"], ["--algo=dagger"]):
        assert main(["train", *argv, "--task", "door", "--out", str(tmp_path / "old")]) == 2
        assert ("dexvil: error: --algo is gone: name the algorithm as the subcommand, `dexvil train dagger …`."
                in capsys.readouterr().err)
    assert not (tmp_path / "old").exists()


def test_each_algorithm_shows_only_its_own_flags(capsys):
    def flags(algorithm: str) -> str:
        with pytest.raises(SystemExit):
            main(["train", algorithm, "--help"])
        return capsys.readouterr().out

    bc, dagger, rl = flags("bc"), flags("dagger"), flags("visual-rl")
    assert "--dataset" in bc and "--rounds" not in bc and "--timesteps" not in bc
    assert "--rounds" in dagger and "--beta-decay" in dagger and "--epochs " not in dagger and "--dataset" not in dagger
    assert "--timesteps" in rl and "--ppo-epochs" in rl and "--sampler" not in rl and "--rounds" not in rl
    assert "Adam learning rate (default: 0.0003)" in bc, "help and default from the dataclass field"


def test_a_bug_in_library_code_keeps_its_traceback(monkeypatch):
    import dexvil.cli.commands

    def broken():
        raise ValueError("a bug, not bad input")

    monkeypatch.setattr(dexvil.cli.commands, "describe_tasks", broken)  # the library code `dexvil tasks` calls
    with pytest.raises(ValueError, match="a bug, not bad input"):
        dexvil.cli.commands.main(["tasks"])


def test_corrupt_run_files_are_one_sentence_naming_the_file(door_dataset, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    assert main(["train", "bc", "--dataset", str(door_dataset), "--out", str(run), "--epochs", "1",
                 "--batch-size", "32"]) == 0
    cases = [
        ("metrics.jsonl", b'{"epoch": 1\n', ["plot", "{run}"], "metrics.jsonl line 1 is not valid JSON"),
        ("checkpoint/trainer.pt", b"not a checkpoint", ["train", "bc", "--dataset", str(door_dataset), "--out",
                                                        "{run}", "--epochs", "2", "--resume"],
         "trainer.pt is not a readable weights-only checkpoint"),
        ("config.json", b"{", ["eval", "{run}", "--episodes", "1"], "config.json is not valid JSON"),
    ]
    for index, (name, content, argv, message) in enumerate(cases):
        broken = tmp_path / f"broken{index}"
        shutil.copytree(run, broken)
        (broken / name).write_bytes(content)
        capsys.readouterr()
        assert main([arg.format(run=broken) for arg in argv]) == 2, name
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err and str(broken) in err, err


def test_flags_from_a_dataclass_take_paths_lists_positionals_and_required_values(tmp_path, capsys):
    """`cli_args` as every command uses it: a positional Path, a required flag, a repeatable tuple flag, a tuple
    flag of several values, choices from a function and from a Literal, and defaults kept where a flag is absent."""
    import argparse
    from dataclasses import dataclass, field
    from pathlib import Path
    from typing import Literal

    from dexvil.cli.args import add_flags, build

    @dataclass(frozen=True)
    class Options:
        run: Path = field(metadata={"positional": True})
        """a run"""
        task: str = field(metadata={"choices_from": "dexvil.core.tasks:task_names"})
        """a task"""
        cameras: tuple[str, ...] = field(default=("vil_camera",), metadata={"flag": "camera", "repeat": True})
        """a camera (repeatable)"""
        levels: tuple[Literal["easy", "hard"], ...] = field(default=("easy", "hard"), metadata={"nargs": "+"})
        """levels"""
        out: Path | None = None
        """an output"""

    parser = argparse.ArgumentParser()
    add_flags(parser, Options, require=True)
    given = build(Options, parser.parse_args([str(tmp_path), "--task", "pen", "--camera", "a", "--camera", "b",
                                              "--levels", "hard", "--out", "x.png"]))
    assert given == Options(run=tmp_path, task="pen", cameras=("a", "b"), levels=("hard",), out=Path("x.png"))
    assert build(Options, parser.parse_args(["r", "--task", "door"])) == Options(run=Path("r"), task="door")
    for argv, complaint in ((["r"], "the following arguments are required: --task"),
                            (["r", "--task", "cup"], "invalid choice: 'cup'"),
                            (["r", "--task", "pen", "--levels", "medium"], "invalid choice: 'medium'")):
        with pytest.raises(SystemExit):
            parser.parse_args(argv)
        assert complaint in capsys.readouterr().err
    assert "(default: easy hard)" in parser.format_help() and "(default: vil_camera)" in parser.format_help()


def test_an_algorithm_whose_options_repeat_a_students_field_is_one_sentence(tmp_path):
    """Each flag sets one field, so a plug-in algorithm that names a field of the student's options is refused."""
    (tmp_path / "clash_plugin.py").write_text(
        "from dataclasses import dataclass\n"
        "from dexvil import register_algorithm\n\n\n"
        "@dataclass(frozen=True)\n"
        "class ClashOptions:\n"
        "    task: str\n"
        "    camera: str = 'fixed'\n\n\n"
        "register_algorithm('clash', ClashOptions, 'clash_plugin:train')\n")
    done = subprocess.run([sys.executable, "-m", "dexvil", "train", "clash", "--help"], capture_output=True, text=True,
                          env={**os.environ, "DEXVIL_PLUGINS": "clash_plugin", "PYTHONPATH": str(tmp_path)})
    assert done.returncode == 2
    assert ("clash's options and the student's both have a field camera, so --camera would set two settings: rename "
            "the one in the clash algorithm's dataclass.") in done.stderr
