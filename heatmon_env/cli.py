"""The ``heatmon`` command line: ``rollout``, ``compare``, ``campaign``, ``analyze``, ``train``.

Each sub-command lives in its own module, which exposes ``register(subparsers)``
adding its parser with ``set_defaults(func=...)``; ``func(args)`` returns an exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# module that registers each sub-command, in the order of ``heatmon --help``
COMMAND_MODULES = {
    "rollout": "heatmon_env.rollout",
    "compare": "heatmon_env.rollout",
    "campaign": "heatmon_env.campaign",
    "analyze": "heatmon_env.campaign",
    "train": "agents.train",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="heatmon", description="Multi-robot persistent monitoring: rollouts, comparisons,"
        " statistical campaigns and learned policies.")
    sub = parser.add_subparsers(dest="command", required=True)
    seen = set()
    for module in COMMAND_MODULES.values():
        if module in seen:
            continue
        seen.add(module)
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as err:  # an optional extra (rl, dist) is not installed
            if err.name != module and (err.name or "").split(".")[0] in ("heatmon_env", "agents"):
                raise
            continue
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
