"""Byte-stable PNG output: no timestamp or version metadata, so reruns give identical files."""
import io
from pathlib import Path

import numpy as np

__all__ = ["save_png", "png_bytes"]


def save_png(fig, path, dpi=120):
    """Save a matplotlib figure as a PNG with no timestamp or version metadata; returns the path."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, metadata={"Software": None}, bbox_inches=None)
    plt.close(fig)
    return path


def png_bytes(image):
    """(H, W, 3|4) uint8 image -> PNG bytes (matplotlib's writer, no metadata)."""
    import matplotlib.image

    buf = io.BytesIO()
    matplotlib.image.imsave(buf, np.ascontiguousarray(image), format="png",
                            metadata={"Software": None})
    return buf.getvalue()
