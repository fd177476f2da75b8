"""One function per reproduced figure; ``python -m deburr_lab.figures`` regenerates all of them.

Figure functions live in the submodules ``deburr_lab.figures.fig_*`` (one per pipeline stage) and
register themselves with :func:`figure`. Each takes ``out`` (a folder, default
:func:`deburr_lab.paths.figures_dir`) and returns the list of files it wrote. PNGs are written by
:func:`deburr_lab.viz.images.save_png`, which strips the metadata matplotlib would otherwise stamp into them, so reruns
give byte-identical files.
"""
import importlib
import pkgutil
from pathlib import Path

from deburr_lab.paths import figures_dir
from deburr_lab.viz.images import save_png

__all__ = ["figure", "save_png", "registry", "run"]

_REGISTRY = {}


def figure(name, *, paper=None, notebook=None):
    """Register a figure function under ``name`` (e.g. ``"fig03_residuals"``).

    Parameters
    ----------
    name : str
        Stem of the figure, used in the figure index and on the command line.
    paper : str, optional
        The paper figure it reproduces ("Fig. 3"), for the README's index.
    notebook : str, optional
        The notebook that walks through it ("02-model-selection.py").
    """
    def decorate(func):
        if name in _REGISTRY and _REGISTRY[name]["func"] is not func:
            raise ValueError(f"figure {name!r} registered twice")
        func.figure_name = name
        _REGISTRY[name] = {"func": func, "paper": paper, "notebook": notebook,
                           "module": func.__module__}
        return func
    return decorate


def _load_all():
    package = Path(__file__).parent
    for info in sorted(pkgutil.iter_modules([str(package)]), key=lambda m: m.name):
        if info.name.startswith("fig_"):
            importlib.import_module(f"{__name__}.{info.name}")


def registry():
    """All registered figures, ``{name: {"func", "paper", "notebook", "module"}}``, sorted by name."""
    _load_all()
    return dict(sorted(_REGISTRY.items()))


def run(names=None, out=None, verbose=True):
    """Run the named figure functions (all when ``names`` is None); returns ``{name: [paths]}``."""

    out = Path(out) if out is not None else figures_dir()
    out.mkdir(parents=True, exist_ok=True)
    figs = registry()
    unknown = sorted(set(names or ()) - set(figs))
    if unknown:
        raise KeyError(f"unknown figure(s) {unknown}; known: {sorted(figs)}")
    written = {}
    for name, entry in figs.items():
        if names and name not in names:
            continue
        if verbose:
            print(f"[figures] {name} ...", flush=True)
        written[name] = [Path(p) for p in (entry["func"](out=out) or [])]
        if verbose:
            for p in written[name]:
                print(f"[figures]   wrote {p}", flush=True)
    return written
