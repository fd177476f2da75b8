"""``python -m deburr_lab.figures [--out DIR] [--list] [--baselines] [NAME ...]``: regenerate
reproduced figures (and the gallery page), or the image-test baselines."""
import argparse
import os
import sys

from deburr_lab import figures
from deburr_lab.paths import REPO_FIGURES

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m deburr_lab.figures", description=__doc__)
    parser.add_argument("names", nargs="*", help="figures to make (default: all)")
    parser.add_argument("--out", default=None,
                        help="output folder (default: the repository's figures/, or "
                             "tests/baseline/ with --baselines)")
    parser.add_argument("--list", action="store_true", help="list the figures and exit")
    parser.add_argument("--baselines", action="store_true",
                        help=f"render the figures at {figures.BASELINE_DPI} dpi into the image "
                             "tests' baselines (approve a change that moves pixels)")
    args = parser.parse_args(argv)
    if args.list:
        for name, entry in figures.registry().items():
            print(f"{name:32s} {entry['paper'] or '':10s} {entry['notebook'] or ''}")
        return 0
    if args.baselines:
        figures.write_baselines(args.names or None, out=args.out)
        return 0
    figures.run(args.names or None, out=args.out or str(REPO_FIGURES))
    return 0


if __name__ == "__main__":
    sys.exit(main())
