"""A pyvista scene as one self-contained, interactive HTML page (vtk.js), byte-stable and offline.

The page is trame-vtk's standalone viewer (vtk.js, bundled in the wheel; nothing is fetched when
the page opens) with the scene's synchronised state embedded, the same page that pyvista's
``Plotter.export_html`` writes. It is built here without pyvista's route because that route

- starts a trame web server (aiohttp on a port, and ``nest_asyncio2`` patching the process's
  asyncio), which a report writer running inside a Dask worker must not do, and
- is not byte-stable: the embedded archive carries the time of the export, every VTK object is
  named by its memory address, and the state carries VTK's process-wide modification time.

:func:`scene_html` serialises the render window with trame-vtk's own serialisers (what its
``viewport.geometry.view.get.export`` call does on the server, as a new subscription), renames the objects by order of
first appearance, fixes the modification time, and zips the state with a fixed timestamp, so the same scene gives the same
bytes in every process. Rotate, zoom and pan in any browser; the page is about 1 MB plus the
scene's arrays.

Examples
--------
>>> from deburr_lab.viz import render3d
>>> pv = render3d.pyvista()
>>> p = render3d.new_plotter((300, 200))
>>> _ = p.add_mesh(pv.Cube())
>>> page = scene_html(p)
>>> page == scene_html(p), page[:15]
(True, b'<!doctype html>')
>>> p.close()
"""
from __future__ import annotations

import io
import json
import re
import zipfile

__all__ = ["scene_html", "available"]

# VTK objects are named by their address ("%016x"; user-space addresses on 64-bit Linux, macOS
# and Windows are below 2**48, so the names begin with four zeros), as a string ("id": "...")
# or inside a reference ("instance:${...}", "${...-dataset}"); never a number's digits.
_ADDRESS = re.compile(r'(?<=["{])0000[0-9a-f]{12}(?=["}-])')
# The earliest date a zip entry can carry: the export's time would make every page differ.
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def available():
    """Whether the optional trame-vtk (the vtk.js viewer) can be imported."""
    try:
        import trame_vtk.modules.vtk.serializers  # noqa: F401
        import trame_vtk.tools.vtksz2html  # noqa: F401
    except ImportError:
        return False
    return True


def scene_html(plotter, title=None):
    """The scene of ``plotter`` as a standalone interactive HTML page, in bytes.

    Parameters
    ----------
    plotter : pyvista.Plotter
        An off-screen plotter (its first renderer and camera are exported); it is rendered once.
    title : str, optional
        The page's ``<title>``.

    Returns
    -------
    bytes
        UTF-8 HTML; the same scene gives the same bytes.

    Raises
    ------
    ImportError
        When trame-vtk is not installed (``pip install trame-vtk``).
    """
    try:
        from trame_vtk.modules.vtk.serializers import (SynchronizationContext, extract_array_hash,
                                                       initialize_serializers, reference_id,
                                                       serialize)
        from trame_vtk.tools.vtksz2html import write_html
    except ImportError as exc:  # pragma: no cover - the environment pins trame-vtk
        raise ImportError("an interactive HTML scene needs trame-vtk: pip install trame-vtk") from exc
    plotter.render()
    initialize_serializers()
    context = SynchronizationContext()
    # a whole scene, not the changes since the last export: trame-vtk keeps each object's last
    # properties in a module-level cache and otherwise sends only what changed (an export of
    # the same plotter a second time came out with empty lookup tables)
    context.set_ignore_last_dependencies(True)
    window = plotter.render_window
    camera = plotter.renderer.GetActiveCamera()
    state = serialize(None, window, "1", context, 1)
    for node in _nodes(state):
        # VTK's modification time is a process-wide counter: one page's state, one time
        if "mtime" in node:
            node["mtime"] = 1
        # trame-vtk's camera carries position, focus, view-up and clipping only; the house
        # views are parallel projections (a scale bar holds over the image), which vtk.js takes
        if str(node.get("type", "")).endswith("Camera"):
            node.setdefault("properties", {}).update(
                parallelProjection=bool(camera.GetParallelProjection()),
                parallelScale=float(camera.GetParallelScale()),
                viewAngle=float(camera.GetViewAngle()))
    state["extra"] = {"vtkRefId": reference_id(window),
                      "centerOfRotation": camera.GetFocalPoint(),
                      "camera": reference_id(camera)}
    arrays = {}
    for entry in extract_array_hash(state):
        key = entry.get("hash")
        arrays[key] = dict(**entry, content=context.get_cached_data_array(key, False))
    # insertion order (the serialiser walks the VTK object graph the same way every time); sorting
    # would order some mappings by their keys, which are addresses
    text = json.dumps({"hashes": arrays, "scene": state})
    names = {}
    text = _ADDRESS.sub(lambda m: names.setdefault(m.group(0), f"{len(names) + 1:016x}"), text)
    archive = io.BytesIO()
    with zipfile.ZipFile(archive, "w") as z:
        info = zipfile.ZipInfo("index.json", date_time=_ZIP_EPOCH)
        info.compress_type = zipfile.ZIP_DEFLATED
        z.writestr(info, text)
    page = io.StringIO()
    write_html(archive.getvalue(), page)
    html = page.getvalue()
    if title:
        from html import escape

        html = re.sub(r"<title>.*?</title>", f"<title>{escape(title)}</title>", html, count=1,
                      flags=re.S)
    return html.encode("utf-8")


def _nodes(node):
    """Every dict in a JSON-like tree, depth first."""
    if isinstance(node, dict):
        yield node
        for v in node.values():
            yield from _nodes(v)
    elif isinstance(node, list):
        for v in node:
            yield from _nodes(v)
