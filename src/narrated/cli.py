"""The `narrated` command line. Thin: each command is a frozen config dataclass in its stage's module,
parsed by tyro (so `--help` is the documentation), then handed to that module's `run(config)`.

A stage adds its command by adding one line to `COMMANDS`: ``"name": "module.path"``; the module
defines ``Config`` (a frozen dataclass with a docstring on each field) and ``run(config)``. Config
modules must import cheaply: heavy imports (torch, pybullet) belong inside functions.
"""

from __future__ import annotations

import importlib
import sys

COMMANDS: dict[str, str] = {
    "generate": "narrated.demos.generate",
    "train-policy": "narrated.policy.train",
    "benchmark-policies": "narrated.policy.benchmark",
    "instruct": "narrated.policy.instruct",
    "pretrain": "narrated.reward.pretrain",
    "finetune": "narrated.reward.finetune",
    "benchmark-rewards": "narrated.reward.benchmark",
    "plot": "narrated.reward.plot",
    "ingest": "narrated.demos.ingest",
    "reproduce": "narrated.report.reproduce",
}

# Two-word commands, so that `narrated benchmark rewards` reads naturally.
_GROUPS = {"benchmark"}


def _normalise_argv(argv: list[str]) -> list[str]:
    if len(argv) >= 2 and argv[0] in _GROUPS and not argv[1].startswith("-"):
        return [f"{argv[0]}-{argv[1]}", *argv[2:]]
    return argv


def main(argv: list[str] | None = None) -> None:
    """Entry point of the `narrated` script."""
    import tyro

    argv = _normalise_argv(list(sys.argv[1:] if argv is None else argv))
    modules = {name: importlib.import_module(path) for name, path in COMMANDS.items()}
    config = tyro.extras.subcommand_cli_from_dict(
        {name: module.Config for name, module in modules.items()},
        args=argv,
        prog="narrated",
        description="Reward learning from narrated demonstrations.",
    )
    for module in modules.values():
        if type(config) is module.Config:
            module.run(config)
            return
    raise AssertionError(f"no command takes a {type(config).__name__}")


if __name__ == "__main__":
    main()
