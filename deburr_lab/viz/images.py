"""Byte-stable PNG output: no timestamp or version metadata, so reruns give identical files.

:func:`output_dpi` lowers (or raises) the resolution of every PNG written inside it, whatever dpi
the figure code asks for: the image tests and ``--baselines`` render the same figure functions
small.
"""
import contextlib
import io
from pathlib import Path

import numpy as np

__all__ = ["save_png", "png_bytes", "output_dpi", "current_dpi"]

#: Resolution of saved figures when nothing else is asked (the house style's print dpi).
DEFAULT_DPI = 300
_OVERRIDE = []


@contextlib.contextmanager
def output_dpi(dpi):
    """Context: every :func:`save_png` inside writes at ``dpi`` (image tests, baselines)."""
    _OVERRIDE.append(float(dpi))
    try:
        yield
    finally:
        _OVERRIDE.pop()


def current_dpi(dpi=None):
    """The dpi :func:`save_png` will use: the :func:`output_dpi` override, else ``dpi``, else
    :data:`DEFAULT_DPI`."""
    if _OVERRIDE:
        return _OVERRIDE[-1]
    return DEFAULT_DPI if dpi is None else dpi


def save_png(fig, path, dpi=None):
    """Save a matplotlib figure as a PNG with no timestamp or version metadata; returns the path.

    ``dpi`` defaults to :data:`DEFAULT_DPI`; inside :func:`output_dpi` that context's value wins.
    """
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=current_dpi(dpi), metadata={"Software": None}, bbox_inches=None)
    plt.close(fig)
    return path


def png_bytes(image):
    """(H, W, 3|4) uint8 image -> PNG bytes (matplotlib's writer, no metadata)."""
    import matplotlib.image

    buf = io.BytesIO()
    matplotlib.image.imsave(buf, np.ascontiguousarray(image), format="png",
                            metadata={"Software": None})
    return buf.getvalue()
