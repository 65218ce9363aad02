"""``python -m executive.run --tree NAME``: run a FabricFold tree in the pybullet dry-run."""
from __future__ import annotations

import argparse
import sys

from trees.registry import UnknownTree, known_trees


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m executive.run", description=__doc__)
    p.add_argument("--tree", default="fold_tshirt", help="tree to run: " + ", ".join(known_trees()))
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.tree not in known_trees():
        print(f"error: {UnknownTree(args.tree)}", file=sys.stderr)
        return 2
    print(f"error: tree {args.tree!r} is registered but the executive is not built yet", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
