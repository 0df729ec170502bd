"""The ``intermittent-mas`` command line."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

__all__ = ["main"]


def _rollout(args: argparse.Namespace) -> int:
    from .rollout import rollout

    result = rollout(args.env, args.policy, args.seed, Path(args.out), args.disturbance)
    print(json.dumps(result.__dict__, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="intermittent-mas",
        description="Multi-agent control with intermittent communication (Xu et al.).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rollout", help="run one episode of a baseline leader, save a figure")
    p.add_argument("--env", default="IntermittentMAS-v0", help="a registered Gymnasium id")
    p.add_argument("--policy", default="heuristic", choices=["heuristic", "random"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--disturbance", default="uniform", choices=["uniform", "worst-case", "zero"])
    p.add_argument("--out", default="out/rollout", help="folder for rollout.png/.json")
    p.set_defaults(func=_rollout)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except (ValueError, KeyError) as err:
        print(f"intermittent-mas: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
