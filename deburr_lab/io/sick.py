"""SICK AppEngine height maps (JSON, ``Object.save``): the uint16 range image as profiles."""
from __future__ import annotations

import base64
import binascii
import json

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.scan import Scan
from deburr_lab.io.units import check_path
from deburr_lab.paths import data_file

__all__ = ['SICK_FILES', 'read_sick_json', 'load_sick']


SICK_FILES = {
    "StripGroove": "StripGroove_image_9.json",
    "AnalyzeHeightMap": "AnalyzeHeightMap_heightMap.json",
    "HighLowPoint": "HighLowPoint_image_4.json",
    "EdgeMatcher3D": "EdgeMatcher3D_teachImages.json",
}

def read_sick_json(path):
    """Read a SICK AppEngine ``Object.save`` JSON height map; each image row is one profile.

    The first object of class ``Image`` with ``data.Data.ImageType == "uint16"`` is the range
    image (base64 pixels, ``Pixels.endian`` byte order, ``Height x Width``):
    ``z = Origin.z + value * PixelSize.z``, ``x = Origin.x + col * PixelSize.x``,
    ``y = Origin.y + row * PixelSize.y`` (mm); a pixel value of 0 is no data (dropout).

    Returns
    -------
    Scan
        ``meta``: ``reader``, ``units``, ``pixel_size``, ``origin`` (dicts of x, y, z), ``shape``
        (Height, Width), ``endian``, ``handle_zero_pixels``, ``encoder`` (per-row encoder values of
        a ``SensorData`` object, or None), ``has_reflectance``.
    """
    p = check_path(path)
    with open(p, "rb") as fh:
        raw = fh.read()
    if not raw.strip():
        raise DataError(path, "empty file")
    try:
        doc = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise DataError(path, f"not JSON ({exc})") from None
    objects = doc if isinstance(doc, list) else [doc]
    images = [o for o in objects if isinstance(o, dict) and o.get("class") == "Image"]

    def image_type(obj):
        try:
            return obj["data"]["Data"]["ImageType"]
        except (KeyError, TypeError):
            return None

    range_images = [o for o in images if image_type(o) == "uint16"]
    if not range_images:
        raise DataError(path, "no uint16 Image object (SICK AppEngine range image) in the JSON")
    data = range_images[0]["data"]
    try:
        img = data["Data"]
        width, height = int(img["Width"]), int(img["Height"])
        pixels = img["Pixels"]
        endian = pixels.get("endian", "big")
        buf = base64.b64decode(pixels["data"], validate=True)
        size, origin = data["PixelSize"], data["Origin"]
        sx, sy, sz = (float(size[k]) for k in "xyz")
        ox, oy, oz = (float(origin[k]) for k in "xyz")
    except (KeyError, TypeError, ValueError, binascii.Error) as exc:
        raise DataError(path, f"malformed SICK range image ({type(exc).__name__}: {exc})") from None
    if endian not in ("big", "little"):
        raise DataError(path, f"unknown pixel byte order {endian!r}")
    if width <= 0 or height <= 0 or len(buf) != 2 * width * height:
        raise DataError(path, f"range image has {len(buf)} bytes, expected 2 x {height} x {width}")
    values = np.frombuffer(buf, dtype=">u2" if endian == "big" else "<u2").reshape(height, width)
    valid = values != 0
    if not valid.any():
        raise DataError(path, "every pixel of the range image is 0 (no data)")
    z = np.where(valid, oz + values.astype(np.float64) * sz, np.nan)
    x = ox + np.arange(width, dtype=np.float64) * sx
    y = oy + np.arange(height, dtype=np.float64) * sy
    encoder = None
    for o in objects:
        if isinstance(o, dict) and o.get("class") == "SensorData":
            try:
                content = o["data"]["MetaData"]["data"]["Content"]
            except (KeyError, TypeError):
                continue
            for item in content:
                if isinstance(item, dict) and item.get("Key") == "EncoderValue":
                    encoder = list(item.get("Value") or [])
    meta = {"reader": "sick_json", "units": "mm",
            "pixel_size": {"x": sx, "y": sy, "z": sz}, "origin": {"x": ox, "y": oy, "z": oz},
            "shape": (height, width), "endian": endian,
            "handle_zero_pixels": data.get("HandleZeroPixels"), "encoder": encoder,
            "has_reflectance": any(image_type(o) == "uint8" for o in images)}
    return Scan(np.broadcast_to(x, (height, width)), z, valid, y=y, ids=np.arange(height),
                counts=np.full(height, width), source=str(path), meta=meta)

def load_sick(name):
    """One of the bundled SICK height maps as a Scan: ``"StripGroove"``, ``"AnalyzeHeightMap"``,
    ``"HighLowPoint"`` or ``"EdgeMatcher3D"`` (see data/README.md)."""
    if name not in SICK_FILES:
        raise DataError(None, f"unknown SICK sample {name!r}; known: {', '.join(SICK_FILES)}")

    return read_sick_json(data_file("sick", SICK_FILES[name]))
