"""One function per reproduced figure; ``python -m deburr_lab.figures`` regenerates all of them.

Figure functions live in the submodules ``deburr_lab.figures.fig_*`` (one per pipeline stage) and
register themselves with :func:`figure`, with a caption, the paper figure they reproduce and the
notebook that walks through them. Each takes ``out`` (a folder, default
:func:`deburr_lab.paths.figures_dir`) and returns the list of files it wrote. A registered function
always runs in the house style (:func:`deburr_lab.viz.style.house_style`: print sizes, fonts,
colour maps), also when a notebook calls it directly. PNGs are written by
:func:`deburr_lab.viz.images.save_png`, which strips the metadata matplotlib would otherwise stamp
into them, so reruns give byte-identical files.

:func:`run` makes figures and writes the gallery page ``index.html`` (:func:`write_gallery`);
:func:`write_baselines` renders every figure small into the image-test baselines
(``tests/baseline/``, see ``docs/figures.md``).
"""
import functools
import html
import importlib
import pkgutil
from pathlib import Path

from deburr_lab.paths import REPO_ROOT, figures_dir
from deburr_lab.viz.images import output_dpi, save_png
from deburr_lab.viz.style import house_style

__all__ = ["figure", "save_png", "registry", "run", "write_gallery", "write_baselines",
           "render_small", "BASELINE_DIR", "BASELINE_DPI", "GALLERY", "TOLERANCE"]

_REGISTRY = {}
#: Where the image tests keep their baselines, and the resolution they are drawn at (a 175 mm
#: figure is 345 px wide at 50 dpi: every panel and label is there, the files stay ~30 kB).
BASELINE_DIR = REPO_ROOT / "tests" / "baseline"
BASELINE_DPI = 50
GALLERY = "index.html"
#: RMS difference (grey levels of 255) an image test lets through: anti-aliasing and VTK's
#: software rasteriser move single pixels between library builds; a moved line, label or panel
#: is well above it.
TOLERANCE = 2.0


def figure(name, *, paper=None, notebook=None, caption=None, test_params=None, tolerance=None):
    """Register a figure function under ``name`` (e.g. ``"fig03_residuals"``).

    Parameters
    ----------
    name : str
        Stem of the figure, used in the figure index and on the command line.
    paper : str, optional
        The paper figure it reproduces ("Fig. 3"), for the README's index and the gallery.
    notebook : str, optional
        The notebook that walks through it ("02-model-selection.py").
    caption : str, optional
        The figure's caption (gallery page); what each panel shows and where its data come from.
    test_params : dict, optional
        Keyword arguments of a smaller variant of the same figure for the image tests and their
        baselines (fewer sections or profiles), when the full figure takes long.
    tolerance : float, optional
        RMS tolerance (0-255 grey levels) of the image test; default :data:`TOLERANCE`.
    """
    def decorate(func):
        if name in _REGISTRY and _REGISTRY[name]["func"].__wrapped__ is not func:
            raise ValueError(f"figure {name!r} registered twice")

        @functools.wraps(func)
        def styled(*args, **kwargs):
            with house_style():
                return func(*args, **kwargs)

        styled.figure_name = name
        _REGISTRY[name] = {"func": styled, "paper": paper, "notebook": notebook,
                           "caption": caption or (func.__doc__ or "").strip().split("\n\n")[0],
                           "module": func.__module__, "test_params": dict(test_params or {}),
                           "tolerance": TOLERANCE if tolerance is None else float(tolerance)}
        return styled
    return decorate


def _load_all():
    package = Path(__file__).parent
    for info in sorted(pkgutil.iter_modules([str(package)]), key=lambda m: m.name):
        if info.name.startswith("fig_"):
            importlib.import_module(f"{__name__}.{info.name}")


def registry():
    """All registered figures, ``{name: {"func", "paper", "notebook", "caption", "module"}}``,
    sorted by name."""
    _load_all()
    return dict(sorted(_REGISTRY.items()))


def run(names=None, out=None, verbose=True, gallery=True):
    """Run the named figure functions (all when ``names`` is None); returns ``{name: [paths]}``.

    With ``gallery``, also (re)writes ``out/index.html`` over every registered figure whose PNG
    is in ``out``.
    """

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
    if gallery:
        page = write_gallery(out)
        if verbose:
            print(f"[figures]   wrote {page}", flush=True)
    return written


def _paragraphs(text):
    return " ".join(text.split())


def write_gallery(out=None):
    """Write ``out/index.html``: every registered figure found in ``out`` with its caption, the
    paper figure it reproduces and the command that made it. No timestamps (byte-stable)."""
    out = Path(out) if out is not None else figures_dir()
    parts = ["<!DOCTYPE html>", "<html lang='en'>", "<head>", "<meta charset='utf-8'>",
             "<title>deburr_lab: reproduced figures</title>",
             "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
             "figure{margin:0 0 2.5em;border-top:1px solid #ccc;padding-top:1em}"
             "img{max-width:100%}figcaption{font-size:0.92em;line-height:1.4}"
             "code{background:#f4f4f4;padding:0 3px}.meta{color:#555;font-size:0.88em}</style>",
             "</head>", "<body>", "<h1>deburr_lab: reproduced figures</h1>",
             "<p>Every figure below is made by <code>make figures</code> "
             "(<code>python -m deburr_lab.figures --out figures</code>); seeds are fixed, so a "
             "rerun gives the same bytes. Figures are drawn at print size (85 or 175 mm wide, "
             "300 dpi) in the house style of <code>deburr_lab/viz/style.py</code>. "
             "How to change a figure and approve it: <code>docs/figures.md</code>.</p>",
             "<ul>"]
    figs = [(n, e) for n, e in registry().items() if (out / f"{n}.png").exists()]
    for name, entry in figs:
        parts.append(f"<li><a href='#{name}'>{name}</a>"
                     + (f" ({html.escape(entry['paper'])})" if entry["paper"] else "") + "</li>")
    parts.append("</ul>")
    for name, entry in figs:
        paper = entry["paper"] or "not in the paper (an addition)"
        extra = ""
        if (out / name / "report.html").exists():
            extra = f" Full report: <a href='{name}/report.html'>{name}/report.html</a>."
        notebook = (f" Notebook: <code>notebooks/{html.escape(entry['notebook'])}</code>."
                    if entry["notebook"] else "")
        parts += [f"<figure id='{name}'>", f"<img src='{name}.png' alt='{name}'>",
                  f"<figcaption><b>{name}.</b> {html.escape(_paragraphs(entry['caption']))}"
                  f"<br><span class='meta'>Reproduces: {html.escape(paper)}. Made by "
                  f"<code>python -m deburr_lab.figures {name}</code>.{notebook}{extra}</span>"
                  "</figcaption>", "</figure>"]
    parts += ["</body>", "</html>", ""]
    path = out / GALLERY
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def render_small(name, out, dpi=BASELINE_DPI):
    """Make figure ``name`` as the image tests see it: its ``test_params`` variant at ``dpi``,
    into the folder ``out``; returns its PNGs as paths relative to ``out``, sorted."""
    entry = registry()[name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with output_dpi(dpi):
        entry["func"](out=out, **entry["test_params"])
    return sorted(p.relative_to(out) for p in out.rglob("*.png"))


def write_baselines(names=None, out=None, dpi=BASELINE_DPI, verbose=True):
    """Render figures small (:func:`render_small`) into the image-test baselines (default
    :data:`BASELINE_DIR`, one folder per figure, PNGs only).

    This is how a change that moves pixels is approved: rerun, look at the new baselines
    (``git status tests/baseline``, an image viewer), commit them. Returns ``{name: [paths]}``.
    """
    out = Path(out) if out is not None else BASELINE_DIR
    figs = registry()
    unknown = sorted(set(names or ()) - set(figs))
    if unknown:
        raise KeyError(f"unknown figure(s) {unknown}; known: {sorted(figs)}")
    written = {}
    for name in (names or figs):
        folder = out / name
        if folder.exists():
            for old in sorted(folder.rglob("*"), reverse=True):
                old.unlink() if old.is_file() else old.rmdir()
        pngs = render_small(name, folder, dpi=dpi)
        for p in sorted(folder.rglob("*"), reverse=True):
            if p.is_file() and p.suffix != ".png":
                p.unlink()
            elif p.is_dir() and not any(p.iterdir()):
                p.rmdir()
        written[name] = [folder / p for p in pngs]
        if verbose:
            print(f"[baselines] {name}: {len(pngs)} PNG(s) in {folder}", flush=True)
    return written
