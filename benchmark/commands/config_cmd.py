"""``benchmark config``: the resolved config of a run, as ``benchmark run`` would train it.

The same arguments as ``run`` (task, agent, trainer, profile, seed, ``--set``), every
check included; nothing is created. Prints the config as JSON (the layout of a record's
``config.json``), or with ``--flat`` one ``key = value`` line per setting, which diffs
line by line against the paper's YAML (``docs/reference.md``) or another profile's.

Example: ``python -m benchmark config --task imagenav --agent ef --profile paper --flat``.
"""

from __future__ import annotations

import argparse
import json

from benchmark.core import config as config_mod
from benchmark.core.identity import overrides, run_id
from benchmark.validation import add_identity_arguments, resolve_config

NAME = "config"
HELP = "print the resolved config of a run (task, agent, profile, --set) without running it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_identity_arguments(parser)
    parser.add_argument("--flat", action="store_true", help="one 'key = value' line per setting")


def main(args: argparse.Namespace) -> int:
    cfg = resolve_config(args)
    data = config_mod.to_dict(cfg)
    if args.flat:
        for key, value in sorted(config_mod.flatten(data).items()):
            print(f"{key} = {json.dumps(value)}")
    else:
        print(json.dumps(data, indent=2, sort_keys=True))
    changed = overrides(cfg)
    sets = ", ".join(f"{k}={v}" for k, v in changed.items()) or "none (the profile's run)"
    print(f"# run id {run_id(cfg)}; overrides: {sets}")
    return 0
