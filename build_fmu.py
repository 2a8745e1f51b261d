"""Build every registered FMU of torus_fmu into dist/ (``python build_fmu.py [--dest DIR]``).

Thin wrapper around :func:`torus_fmu.fmu.build.build_all`; see that module for the
registry of FMUs. Writes ``<dest>/<Model>.fmu`` and the FMI cross-check sets in
``<dest>/<Model>/``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from torus_fmu.fmu.build import REGISTRY, build_all


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dest", default=str(Path(__file__).resolve().parent / "dist"),
                        help="output directory (default: dist/ beside this script)")
    parser.add_argument("--no-cross-check", action="store_true",
                        help="skip the reference run that writes the cross-check files")
    parser.add_argument("names", nargs="*", help="model names to build (default: all); "
                        f"registered: {', '.join(s.model_name for s in REGISTRY)}")
    args = parser.parse_args(argv)
    results = build_all(args.dest, names=args.names or None,
                        cross_check=not args.no_cross_check, log=print)
    if not results:
        print("nothing built", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
