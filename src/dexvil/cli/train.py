"""`dexvil train ALGORITHM`: one subcommand per registered algorithm, its flags built from its dataclasses.

`--config RUN` makes a stored run's settings the defaults (`--resume --out RUN` alone: RUN's own); a missing
algorithm (that run's, else bc) is written in as `train NAME` before parsing; the removed `--algo NAME`
spelling gets a sentence naming the new one.
"""

from __future__ import annotations

import argparse
import itertools
import os
from pathlib import Path

from dexvil.core.errors import ConfigError

_GLOBAL_VALUES = ("--gl", "--executor", "--ray-address")


def named_algorithm(argv: list[str]) -> list[str]:
    """`train …` without an algorithm, as `train NAME …`: --config's run's algorithm, else bc."""
    position = 0
    while position < len(argv) and argv[position].startswith("-"):
        position += 2 if argv[position] in _GLOBAL_VALUES else 1
    if position >= len(argv) or argv[position] != "train":
        return argv
    head, rest = argv[: position + 1], argv[position + 1 :]
    if rest and not rest[0].startswith("-"):
        return argv  # `train NAME …`
    for index, arg in enumerate(rest):
        if arg == "--algo" or arg.startswith("--algo="):
            value = arg.partition("=")[2] or (rest[index + 1] if index + 1 < len(rest) else "NAME")
            raise ConfigError(f"--algo is gone: name the algorithm as the subcommand, `dexvil train {value} …`.")
    if rest and rest[0] in ("-h", "--help"):
        return argv
    config = _settings_run(_value_of("--config", rest), "--resume" in rest, _value_of("--out", rest))
    return [*head, _stored_run(config).algo if config else "bc", *rest]


def _value_of(flag: str, argv: list[str]) -> str | None:
    return next((argv[i + 1] for i, arg in enumerate(argv[:-1]) if arg == flag), None)


def stored_settings(args: argparse.Namespace) -> Path | None:
    """The run whose settings are a parsed train command's defaults (`_settings_run`)."""
    return _settings_run(getattr(args, "config", None), getattr(args, "resume", False), getattr(args, "out", None))


def _settings_run(config: str | Path | None, resume: bool, out: str | Path | None) -> Path | None:
    """--config's run, else with --resume the --out run when it has a config.json, else None."""
    if config:
        return Path(config)
    if resume and out and (Path(out) / "config.json").is_file():
        return Path(out)
    return None


def _stored_run(path: Path):
    """The run config that `--config` names: RUN or RUN/config.json."""
    from dexvil.core.config import read_run_config

    return read_run_config(path.parent if path.name == "config.json" else path)


def config_defaults(path: Path, algorithm: str) -> dict:
    """The flag values of a stored run (RUN or RUN/config.json): its algorithm's, student's and trainer's."""
    from dataclasses import asdict

    from dexvil.algos import ALGORITHMS
    from dexvil.cli.args import flag_values
    from dexvil.core.config import PolicyOptions

    run = _stored_run(path)
    if run.algo != algorithm:
        raise ConfigError(f"{path} is a {run.algo} run, not {algorithm}: run `dexvil train {run.algo} --config {path}`.")
    registered = ALGORITHMS.get(run.algo)
    parts = (registered.config, run.algo_config), (PolicyOptions, asdict(run.options())), (registered.trainer, run.train)
    options = run.options()
    return {**flag_values(*parts), **dict(options.encoder_options), **dict(options.policy_options)}


def train_command(args: argparse.Namespace) -> int:
    from dexvil.algos import train_run

    run = _run_config(args)
    if args.ddp > 1 and "WORLD_SIZE" not in os.environ:
        from dexvil.execution.distributed import launch

        if run.train["batch_size"] % args.ddp:
            raise ConfigError(f"--batch-size {run.train['batch_size']} must be a multiple of the {args.ddp} DDP "
                              "processes.")
        return launch(args.entry_point, _without_option(args.argv, "--ddp"), args.ddp)
    result = train_run(run, Path(args.out), resume=args.resume)
    import torch.distributed as dist

    if not dist.is_initialized() or dist.get_rank() == 0:
        print(f"{result.run}: {result.describe()}")
    if dist.is_initialized():  # a rank of torchrun's group or of --ddp's
        from dexvil.execution.distributed import leave_group

        leave_group(0)
    return 0


def _run_config(args: argparse.Namespace):
    """The composed run config of `dexvil train ALGORITHM`'s flags (on top of --config's, when given)."""
    from dexvil.algos import ALGORITHMS, compose
    from dexvil.cli.args import build
    from dexvil.core.config import MODELS, PolicyOptions
    from dexvil.core.encoders import ENCODERS

    algorithm = ALGORITHMS.get(args.algorithm)
    chosen = {"encoder": (ENCODERS.get(args.encoder), ENCODERS), "policy": (MODELS.get(args.policy), MODELS)}
    own = {}
    for part, (entry, registry) in chosen.items():
        own[part] = {name: getattr(args, name) for name in _field_names(entry.options) if hasattr(args, name)}
        stray = sorted(name for name in _option_names(registry) if hasattr(args, name) and name not in own[part])
        if stray:
            raise ConfigError(f"--{stray[0].replace('_', '-')} is not an option of the {entry.name} {part}.")
    try:
        return compose(algorithm.name, build(algorithm.config, args),
                       build(PolicyOptions, args, overrides={"encoder_options": own["encoder"],
                                                             "policy_options": own["policy"]}),
                       build(algorithm.trainer, args))
    except argparse.ArgumentTypeError as error:
        raise ConfigError(f"dexvil train {algorithm.name}: {error}.") from None


def _check_one_part_per_flag(algorithm) -> None:
    """A clear error where an algorithm's options, its student's and its trainer's name one flag twice: each flag
    sets one field (a stored run's values could not both be its default)."""
    from dexvil.cli.args import flag_names
    from dexvil.core.config import PolicyOptions

    parts = {f"{algorithm.name}'s options": flag_names(algorithm.config), "the student's": flag_names(PolicyOptions),
             "its trainer's": flag_names(algorithm.trainer, algorithm.unused)}
    for (first, one), (second, other) in itertools.combinations(parts.items(), 2):
        if one & other:
            flag = "--" + sorted(one & other)[0].replace("_", "-")
            raise ConfigError(f"{first} and {second} both have a field {flag[2:]}, so {flag} would set two settings: "
                              f"rename the one in the {algorithm.name} algorithm's dataclass.")


def _field_names(cls: type | None) -> list[str]:
    from dataclasses import fields

    return [] if cls is None else [field.name for field in fields(cls)]


def _option_names(registry) -> set[str]:
    """Every option name of a registry's entries (encoders, policy classes)."""
    return {name for entry in registry for name in _field_names(registry.get(entry).options)}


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


def add_train_parser(commands: argparse._SubParsersAction) -> dict[str, argparse.ArgumentParser]:
    """`dexvil train ALGORITHM`: one subcommand per registered algorithm, flags built from its dataclasses."""
    from dexvil.algos import ALGORITHMS
    from dexvil.cli.args import add_flags
    from dexvil.core.config import MODELS, PolicyOptions
    from dexvil.core.encoders import ENCODERS

    train = commands.add_parser("train", help="train a visuomotor policy: " + ", ".join(ALGORITHMS.names()),
                                description="Train a visuomotor policy. `dexvil train ALGORITHM --help` lists its "
                                "flags; `--config RUN/config.json` repeats a run (flags given override it).")
    algorithms = train.add_subparsers(title="algorithms", metavar="ALGORITHM", dest="algorithm")
    parsers = {}
    for name in ALGORITHMS:
        algorithm = ALGORITHMS.get(name)
        _check_one_part_per_flag(algorithm)
        parser = algorithms.add_parser(name, help=algorithm.summary, description=algorithm.summary)
        parser.add_argument("--out", required=True, help="run folder: config.json, metrics.jsonl, checkpoint/")
        parser.add_argument("--resume", action="store_true",
                            help="continue the run in --out from its last checkpoint, its config.json the defaults "
                                 "(without --config)")
        parser.add_argument("--config", type=Path, help="a run's config.json: its settings are the defaults")
        if name == "bc":
            parser.add_argument("--ddp", type=int, default=1,
                                help="train with G data-parallel processes on this machine (torch DDP: one GPU each, "
                                "or gloo on CPU); --batch-size is the global batch. Under torchrun, leave this out")
        taken = add_flags(parser.add_argument_group(f"{name} options"), algorithm.config)
        add_flags(parser.add_argument_group("student (what it sees, how it is built)"), PolicyOptions, taken=taken)
        for registry, part in ((MODELS, "policy"), (ENCODERS, "encoder")):
            group = parser.add_argument_group(f"{part} options (each applies to the {part} it names)")
            for entry in (registry.get(name) for name in registry):
                if entry.options is not None:
                    add_flags(group, entry.options, taken=taken, suppress_default=True)
        add_flags(parser.add_argument_group(f"trainer ({algorithm.trainer.__name__})"), algorithm.trainer,
                  skip=algorithm.unused, taken=taken)
        parser.set_defaults(handler=train_command, ddp=1)
        parsers[name] = parser
    return parsers
