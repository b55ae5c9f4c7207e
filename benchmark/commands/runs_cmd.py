"""``benchmark runs``: the recorded runs and evaluation records, with what the tables need
to know of each: finished or not, the ``--set`` overrides it was made with beyond its
profile's, whether it was made from an uncommitted tree, and its shipped model."""

from __future__ import annotations

import argparse
import json

from benchmark.core.registry import PROFILES, load_builtins

NAME = "runs"
HELP = "list recorded runs and evaluation records: overrides, dirty tree, shipped model"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default=None, help="only records of this profile")
    parser.add_argument("--evals", action="store_true", help="also list evaluation records")


def main(args: argparse.Namespace) -> int:
    from benchmark.core.runs import provenance, results_root

    load_builtins()
    if args.profile is not None:
        PROFILES.get(args.profile)
    root = results_root()
    kinds = ("runs", "evals") if args.evals else ("runs",)
    rows = []
    for kind in kinds:
        folder = root / kind
        for path in sorted(folder.iterdir()) if folder.is_dir() else ():
            if not path.is_dir() or path.name.startswith("."):
                continue
            try:
                profile = json.loads((path / "config.json").read_text()).get("profile", "?")
            except (OSError, ValueError, AttributeError):
                profile = "?"
            if args.profile is not None and profile != args.profile:
                continue
            prov = provenance(path)
            sets = ", ".join(f"{k}={v}" for k, v in prov.overrides.items()) or "-"
            model = "yes" if (root / "models" / path.name / "config.json").exists() else "-"
            state = "finished" if (path / "summary.json").exists() else "unfinished"
            rows.append(
                (kind[:-1], path.name, state, "dirty" if prov.dirty else "clean", model, sets)
            )
    if not rows:
        print(f"no records under {root}")
        return 0
    import pandas as pd

    frame = pd.DataFrame(rows, columns=["kind", "id", "state", "tree", "model", "overrides"])
    print(frame.to_markdown(index=False))
    shown = (frame["overrides"] != "-") | (frame["tree"] == "dirty")
    print(
        f"{len(frame)} records; {int(shown.sum())} left out of the tables by default "
        "(made with --set overrides or from an uncommitted tree)"
    )
    return 0
