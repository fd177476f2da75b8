"""The house style of every figure: print sizes, fonts, colours and how numbers are written.

One home for what a reader of the figures sees the same way everywhere:

- **Sizes** of a journal page: a single-column figure is 85 mm wide, a double-column one 175 mm
  (Elsevier's and MDPI's artwork guides give 85-90 and 170-180 mm); :func:`figsize` turns them into
  inches. Figures are drawn at print size, so a 7 pt label is 7 pt on paper (journals ask for 6-8
  pt), and saved at :data:`PRINT_DPI`.
- **Fonts**: :data:`RC`, the matplotlib settings used by :func:`house_style` (a context) and
  :func:`use` (for a whole session, e.g. a notebook).
- **Colours**: one perceptually uniform sequential map for burr height, :data:`BURR_CMAP` (low =
  light, high = dark: the tallest burrs, the ones that matter, draw the eye), the same in 2D maps,
  pyvista renders, the report and the explorer; one diverging map for signed deviation,
  :data:`DEVIATION_CMAP`; colour-blind-safe categorical colours (Okabe & Ito 2008),
  :data:`OKABE_ITO`, with a fixed meaning per role in :data:`COLORS`.
- **Numbers**: :func:`format_length` writes lengths below 1 mm in µm and the rest in mm;
  :func:`round_to_uncertainty` / :func:`format_measurement` keep the digits the uncertainty
  supports; :func:`format_pvalue` writes tiny p-values as ``< 1e-6``. Every annotation and table
  uses these.

>>> format_length(0.0253)
'25 µm'
>>> format_length(3.0018, uncertainty=0.004)
'3.002 mm'
>>> format_measurement(0.7523, 0.0031)
'752 ± 3 µm'
>>> format_pvalue(4.53e-19)
'< 1e-6'
"""
from __future__ import annotations

import contextlib
import math

import numpy as np
from cycler import cycler

__all__ = ["SINGLE_COLUMN_MM", "DOUBLE_COLUMN_MM", "PRINT_DPI", "SCREEN_DPI", "MM_PER_INCH", "RC",
           "OKABE_ITO", "COLORS", "BURR_CMAP", "DEVIATION_CMAP", "figsize", "house_style", "use", "burr_cmap",
           "deviation_cmap", "length_unit", "format_length", "round_to_uncertainty",
           "format_measurement", "format_pvalue", "format_number", "scale_bar",
           "category_colors", "LengthFormatter", "burr_norm"]

MM_PER_INCH = 25.4
#: Figure widths of a journal page, mm (Elsevier artwork guide: single column 90 mm, double 190;
#: MDPI: 85 and 175 mm; the narrower pair fits both).
SINGLE_COLUMN_MM = 85.0
DOUBLE_COLUMN_MM = 175.0
#: Resolution of the saved PNGs: 300 dpi, the minimum journals accept for halftones (combination
#: art asks 500+, but PNGs that size would bloat the repository for no screen benefit).
PRINT_DPI = 300
#: Resolution of figures meant for a screen (the burr report's HTML pages): 200 dpi keeps a
#: 175 mm figure 1,378 px wide, sharp on a laptop, a third of the bytes of print.
SCREEN_DPI = 200

# Okabe, M. & Ito, K. (2008), "Color Universal Design": eight colours that stay distinct under
# protanopia, deuteranopia and tritanopia.
OKABE_ITO = {
    "black": "#000000", "orange": "#E69F00", "sky_blue": "#56B4E9", "bluish_green": "#009E73",
    "yellow": "#F0E442", "blue": "#0072B2", "vermillion": "#D55E00", "reddish_purple": "#CC79A7",
}
_OI = OKABE_ITO
#: One colour per role, used by every figure (so "vermillion" always means burr).
COLORS = {
    "points": "#595959",          # measured profile points (grey: the data, not a result)
    "outlier": "#b3b3b3",         # RANSAC outliers, points a fit ignores
    "fit": _OI["blue"],           # fitted / nominal boundary, first face
    "fit2": _OI["bluish_green"],  # second face or region
    "fit3": _OI["reddish_purple"],
    "burr": _OI["vermillion"],    # burr points and burr segments
    "truth": _OI["orange"],       # planted (known) burrs, truth curves
    "spike": _OI["reddish_purple"],
    "cutter": _OI["reddish_purple"],
    "laser": _OI["sky_blue"],     # the LJ-X8080 is a blue (405 nm) laser
    "sensor": _OI["black"],
    "eps": _OI["vermillion"],     # the +epsilon burr threshold (burr beyond it)
    "band": "#e3e3e3",            # +/- 2 noise band of residual plots
    "workpiece": "#f2dcc7",       # region A (f <= 0), a warm tint
    "environment": "#dcebf7",     # region B (f > 0), a cool tint
    "part": "#c8c8c8",            # CAD parts in 3D renders
    "pass": "#1b7837", "warn": "#b35806", "fail": "#b2182b",
}
_CYCLE = [_OI[k] for k in ("blue", "vermillion", "bluish_green", "orange", "reddish_purple",
                           "sky_blue", "yellow", "black")]

# Fonts: 7 pt text, 8 pt panel titles, 6.5 pt ticks and legends (journal minimum 6 pt at print
# size). DejaVu Sans ships with matplotlib, so every machine draws the same glyphs (byte-stable).
RC = {
    "font.family": "DejaVu Sans",
    "font.size": 7.0,
    "axes.titlesize": 7.5,
    "axes.titlelocation": "left",
    "axes.titlepad": 3.0,
    "axes.labelsize": 7.0,
    "axes.labelpad": 2.0,
    "axes.linewidth": 0.6,
    "axes.prop_cycle": cycler(color=_CYCLE),
    "axes.spines.top": False,
    "axes.spines.right": False,
    "xtick.labelsize": 6.5,
    "ytick.labelsize": 6.5,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "xtick.major.pad": 1.5,
    "ytick.major.pad": 1.5,
    "legend.fontsize": 6.5,
    "legend.frameon": True,
    "legend.framealpha": 0.9,
    "legend.edgecolor": "0.8",
    "legend.borderpad": 0.3,
    "legend.handlelength": 1.5,
    "legend.labelspacing": 0.3,
    "legend.markerscale": 1.0,
    "figure.titlesize": 8.0,
    "figure.dpi": 100,
    "figure.constrained_layout.use": True,
    "figure.constrained_layout.h_pad": 0.02,
    "figure.constrained_layout.w_pad": 0.02,
    "lines.linewidth": 1.0,
    "lines.markersize": 2.0,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.5,
    "image.cmap": "burr_height",
    "savefig.dpi": PRINT_DPI,
    "mathtext.default": "regular",
    "axes.unicode_minus": True,
    "svg.hashsalt": "deburr_lab",
}


def _register():
    """Register the house colour maps with matplotlib (idempotent); returns (burr, deviation)."""
    import matplotlib
    from matplotlib.colors import ListedColormap

    if "burr_height" not in matplotlib.colormaps:
        # magma reversed, its last 12 % (near white) left out so the lowest burr still shows on a
        # white page or a grey part; a sub-range of a perceptually uniform map stays uniform.
        base = matplotlib.colormaps["magma_r"]
        colours = base(np.linspace(0.12, 1.0, 256))
        matplotlib.colormaps.register(ListedColormap(colours, name="burr_height"))
    if "deviation" not in matplotlib.colormaps:
        # ColorBrewer RdBu (reversed: + = red, the sensor side, where burrs are), colour-blind safe.
        dev = matplotlib.colormaps["RdBu_r"].resampled(256)
        matplotlib.colormaps.register(ListedColormap(dev(np.linspace(0, 1, 256)),
                                                     name="deviation"))
    return matplotlib.colormaps["burr_height"], matplotlib.colormaps["deviation"]


#: Names of the house colour maps (registered with matplotlib on import of this module).
BURR_CMAP = "burr_height"
DEVIATION_CMAP = "deviation"


def burr_cmap():
    """The burr-height colour map (a matplotlib ``Colormap``; pyvista takes it as ``cmap=``)."""
    return _register()[0]


def deviation_cmap():
    """The diverging map for signed deviation (matplotlib ``Colormap``), centred on 0."""
    return _register()[1]


def burr_norm(top):
    """The burr-height colour scale 0 .. ``top`` mm, as a matplotlib ``Normalize``."""
    from matplotlib.colors import Normalize

    return Normalize(0.0, float(top) if top and top > 0 else 0.1)


def category_colors(n):
    """``n`` colour-blind-safe categorical colours for regions, segments, series (Okabe-Ito
    without yellow and black, and without vermillion, which means burr; cycled)."""
    base = [_OI[k] for k in ("blue", "bluish_green", "orange", "reddish_purple", "sky_blue")]
    return [base[k % len(base)] for k in range(n)]


def figsize(width="double", height_mm=None, aspect=None):
    """Figure size in inches for a journal column.

    Parameters
    ----------
    width : {"single", "double"} or float
        Column (85 or 175 mm) or a width in mm.
    height_mm : float, optional
        Height, mm. Default: ``width / aspect``, or 0.4 of the width.
    aspect : float, optional
        Width / height.

    >>> figsize("single", 60.0)
    (3.346, 2.362)
    """
    w = {"single": SINGLE_COLUMN_MM, "double": DOUBLE_COLUMN_MM}.get(width, width)
    w = float(w)
    if height_mm is None:
        height_mm = w / aspect if aspect else 0.4 * w
    return (round(w / MM_PER_INCH, 3), round(float(height_mm) / MM_PER_INCH, 3))


@contextlib.contextmanager
def house_style(**overrides):
    """Context in which new matplotlib figures take the house style (:data:`RC` + ``overrides``)."""
    import matplotlib

    _register()
    with matplotlib.rc_context({**RC, **overrides}):
        yield


def use(**overrides):
    """Apply the house style for the rest of the session (notebooks)."""
    import matplotlib

    _register()
    matplotlib.rcParams.update({**RC, **overrides})


# ---------------------------------------------------------------------------- numbers

def length_unit(value_mm):
    """``("µm", 1e3)`` for magnitudes below 1 mm, else ``("mm", 1.0)``.

    >>> length_unit(0.2), length_unit(12.0)
    (('µm', 1000.0), ('mm', 1.0))
    """
    v = abs(float(value_mm))
    return ("µm", 1e3) if v < 1.0 else ("mm", 1.0)


def _decimals_for(uncertainty, sig=1):
    """Decimals that keep ``sig`` significant digits of ``uncertainty``."""
    u = abs(float(uncertainty))
    if not math.isfinite(u) or u == 0:
        return None
    return sig - 1 - math.floor(math.log10(u))   # negative: round to tens, hundreds...


def round_to_uncertainty(value, uncertainty, sig=None):
    """``value`` and ``uncertainty`` rounded to the digits the uncertainty supports.

    The uncertainty keeps one significant digit, two when its leading digit is 1 or 2 (so
    0.0014 stays 0.0014 rather than 0.001, a 30 % change; the Particle Data Group's rule, in short).

    Returns
    -------
    (str, str)
        The value and the uncertainty written with the same number of decimals.

    >>> round_to_uncertainty(3.00184, 0.0021)
    ('3.0018', '0.0021')
    >>> round_to_uncertainty(752.3, 3.1)
    ('752', '3')
    """
    u = abs(float(uncertainty))
    if sig is None:
        lead = int(f"{u:e}"[0]) if u > 0 and math.isfinite(u) else 9
        sig = 2 if lead <= 2 else 1
    d = _decimals_for(u, sig)
    if d is None:
        return format_number(value), format_number(u)
    if d < 0:
        return f"{round(float(value), d):.0f}", f"{round(u, d):.0f}"
    return f"{float(value):.{d}f}", f"{u:.{d}f}"


def format_measurement(value_mm, uncertainty_mm, unit=None):
    """A length with its uncertainty, ``"752 ± 3 µm"``; µm below 1 mm unless ``unit`` says."""
    unit, factor = (unit, {"µm": 1e3, "mm": 1.0}[unit]) if unit else length_unit(value_mm)
    v, u = round_to_uncertainty(value_mm * factor, uncertainty_mm * factor)
    return f"{v} ± {u} {unit}"


def format_length(value_mm, uncertainty=None, unit=None, digits=2):
    """A length for a label: µm below 1 mm, mm above, with the digits it deserves.

    Parameters
    ----------
    value_mm : float
    uncertainty : float, optional
        Its uncertainty, mm: the value is rounded to it (:func:`round_to_uncertainty`).
        Without one, ``digits`` significant digits (at least the integer part).
    unit : {"µm", "mm"}, optional
        Force the unit.

    >>> format_length(0.0034), format_length(0.75), format_length(3.0), format_length(-12.25)
    ('3.4 µm', '750 µm', '3.0 mm', '-12 mm')
    """
    if value_mm is None or not math.isfinite(float(value_mm)):
        return "–"
    unit, factor = (unit, {"µm": 1e3, "mm": 1.0}[unit]) if unit else length_unit(value_mm)
    v = float(value_mm) * factor
    if uncertainty is not None and float(uncertainty) > 0:
        return f"{round_to_uncertainty(v, float(uncertainty) * factor)[0]} {unit}"
    return f"{format_number(v, digits)} {unit}"


def format_number(value, digits=2):
    """``digits`` significant digits, never fewer than the integer part; no exponent in 1e-3..1e5.

    >>> format_number(0.012345), format_number(752.3), format_number(3.0), format_number(1.5e-7)
    ('0.012', '752', '3.0', '1.5e-07')
    """
    v = float(value)
    if not math.isfinite(v):
        return "–"
    if v == 0:
        return "0"
    mag = math.floor(math.log10(abs(v)))
    if mag < -3 or mag >= 5:
        return f"{v:.{digits - 1}e}"
    d = max(0, digits - 1 - mag)
    return f"{v:.{d}f}"


def format_pvalue(p, floor=1e-6):
    """A p-value as a reader needs it: ``"< 1e-6"`` below ``floor``, else two significant digits.

    >>> format_pvalue(0.0312), format_pvalue(0.5), format_pvalue(2e-9), format_pvalue(None)
    ('0.031', '0.50', '< 1e-6', '–')
    """
    if p is None or not math.isfinite(float(p)):
        return "–"
    p = float(p)
    if p < floor:
        return f"< {floor:.0e}".replace("e-0", "e-")
    if p < 1e-3:
        return f"{p:.0e}".replace("e-0", "e-")
    return format_number(p, 2)


class LengthFormatter:
    """A matplotlib tick formatter for an axis in mm that writes its ticks in ``unit``.

    Use :func:`length_unit` on the axis span to choose ``unit`` and put it in the axis label.
    """

    def __new__(cls, unit="µm"):
        from matplotlib.ticker import FuncFormatter

        factor = {"µm": 1e3, "mm": 1.0}[unit]
        return FuncFormatter(lambda v, _pos: f"{v * factor:g}")


def _nice(length):
    """The largest 1-2-5 x 10^k not above ``length``."""
    k = math.floor(math.log10(length))
    for m in (5, 2, 1):
        if m * 10 ** k <= length:
            return m * 10 ** k
    return 10 ** k


def scale_bar(ax, length_mm=None, fraction=0.25, loc="lower right", color="black",
              pixels_per_mm=None, label=None):
    """Draw a scale bar on ``ax`` (a data axis in mm, or an image with ``pixels_per_mm``).

    Parameters
    ----------
    length_mm : float, optional
        Bar length; default the largest 1-2-5 step below ``fraction`` of the axis width.
    pixels_per_mm : float, optional
        For a rendered image shown with ``imshow``: image pixels per mm at the focal plane.

    Returns
    -------
    matplotlib.offsetbox.AnchoredOffsetbox
    """
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    x0, x1 = ax.get_xlim()
    per = float(pixels_per_mm) if pixels_per_mm else 1.0
    width_mm = abs(x1 - x0) / per
    if length_mm is None:
        length_mm = _nice(fraction * width_mm)
    unit, factor = length_unit(length_mm)
    text = label or f"{length_mm * factor:g} {unit}"
    bar = AnchoredSizeBar(ax.transData, length_mm * per, text, loc, pad=0.4, sep=2,
                          color=color, frameon=False, size_vertical=0,
                          fontproperties={"size": 6.5})
    bar.size_bar.get_children()[0].set_linewidth(1.5)
    ax.add_artist(bar)
    return bar
