"""Where the repository's data and figures live (the package is installed editable)."""
import os
import tempfile
from pathlib import Path

__all__ = ["REPO_ROOT", "REPO_FIGURES", "data_dir", "figures_dir", "data_file"]

REPO_ROOT = Path(__file__).resolve().parents[1]


def data_dir():
    """Folder of bundled data: ``$DEBURR_LAB_DATA`` or ``<repo>/data``."""
    return Path(os.environ.get("DEBURR_LAB_DATA", REPO_ROOT / "data"))


def data_file(*parts):
    """Path of a bundled data file, e.g. ``data_file("sick", "StripGroove_image_9.json")``."""
    path = data_dir().joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"{path}: bundled data file not found (is DEBURR_LAB_DATA right?)")
    return path


#: The repository's figure folder: written by ``make figures`` (``python -m deburr_lab.figures``).
REPO_FIGURES = REPO_ROOT / "figures"


def figures_dir():
    """Folder figures are written to when no ``out`` is given: ``$DEBURR_LAB_FIGURES``, else a
    scratch folder (``<tmp>/deburr_lab-figures``).

    Notebooks and interactive calls write there, so exploring never touches the tracked files in
    ``figures/``; ``make figures`` writes to :data:`REPO_FIGURES` explicitly, and
    ``DEBURR_LAB_FIGURES=figures`` asks for the repository's folder from a notebook.
    """
    default = Path(tempfile.gettempdir()) / "deburr_lab-figures"
    path = Path(os.environ.get("DEBURR_LAB_FIGURES") or default)
    path.mkdir(parents=True, exist_ok=True)
    return path
