"""Where the repository's data and figures live (the package is installed editable)."""
import os
from pathlib import Path

__all__ = ["REPO_ROOT", "data_dir", "figures_dir", "data_file"]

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


def figures_dir():
    """Folder figures are written to: ``$DEBURR_LAB_FIGURES`` (tests use a scratch folder) or ``<repo>/figures``."""
    path = Path(os.environ.get("DEBURR_LAB_FIGURES", REPO_ROOT / "figures"))
    path.mkdir(parents=True, exist_ok=True)
    return path
