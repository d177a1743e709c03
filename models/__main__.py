"""Command line of the model library: ``python -m models build [NAME ...] [--out-dir DIR]``,
``python -m models list`` and ``python -m models reference [NAME ...]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .builder import BuildError, build, list_models
from .reference import CASES, write_reference


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m models", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build the FMUs (FMI 2.0 and 3.0) into models/build/")
    b.add_argument("names", nargs="*", help="models to build (default: all)")
    b.add_argument("--out-dir", type=Path, default=None, help="output folder")
    sub.add_parser("list", help="list the bundled models")
    ref = sub.add_parser("reference", help="rewrite the models' reference.csv files")
    ref.add_argument("names", nargs="*", help="models (default: all with a reference case)")
    args = parser.parse_args(argv)
    if args.command == "list":
        for m in list_models(None):
            print(f"{m['name']:<12} {m['kind']:<11} {m['title']}")
        return 0
    if args.command == "reference":
        for name in args.names or list(CASES):
            print(write_reference(name))
        return 0

    try:
        paths = build(args.names or None, out_dir=args.out_dir)
    except BuildError as exc:
        print(f"error [{exc.code}]: {exc.message}", file=sys.stderr)
        return 1
    for path in paths.values():
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
