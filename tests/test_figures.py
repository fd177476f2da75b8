"""Figures as images: every registered figure against its baseline, the house style's numbers and
colours, the gallery page.

The image tests render each figure small (``figures.BASELINE_DPI``; the registered ``test_params``
variant where the full figure takes long) and compare it with ``tests/baseline/<name>/`` by RMS
difference (matplotlib.testing.compare.compare_images). A change that moves pixels fails here until
the baselines are regenerated and committed on purpose: ``make baselines`` (docs/figures.md).
"""
import doctest
import re

import numpy as np
import pytest

from deburr_lab import figures
from deburr_lab.viz import style

NAMES = sorted(figures.registry())


# ------------------------------------------------------------------------------ images

@pytest.mark.parametrize("name", NAMES)
def test_figure_matches_its_baseline(name, tmp_path):
    from matplotlib.testing.compare import compare_images

    baseline = figures.BASELINE_DIR / name
    want = sorted(p.relative_to(baseline) for p in baseline.rglob("*.png"))
    assert want, f"no baseline for {name}: run `make baselines` and commit tests/baseline/{name}"
    got = figures.render_small(name, tmp_path)
    assert got == want, f"{name} wrote {got}, its baseline has {want}"
    tol = figures.registry()[name]["tolerance"]
    failures = []
    for rel in got:
        result = compare_images(str(baseline / rel), str(tmp_path / rel), tol=tol,
                                in_decorator=True)
        if result is not None:
            failures.append(f"{rel}: RMS {result['rms']:.2f} > {tol:g} (diff image "
                            f"{result['diff']})")
    assert not failures, (f"{name} moved pixels; look at the diff, then approve with "
                          f"`python -m deburr_lab.figures --baselines {name}`:\n"
                          + "\n".join(failures))


def test_image_comparison_sees_a_moved_line(tmp_path):
    """The comparison is not blind: the same small plot with one line moved by 2 % fails."""
    import matplotlib.pyplot as plt
    from matplotlib.testing.compare import compare_images

    from deburr_lab.viz.images import save_png

    paths = []
    for k, shift in enumerate((0.0, 0.02)):
        with style.house_style():
            fig, ax = plt.subplots(figsize=style.figsize("single", 50.0))
            ax.plot([0, 1], [shift, 1 + shift])
            ax.set(xlabel="x (mm)", ylabel="z (mm)")
            paths.append(save_png(fig, tmp_path / f"{k}.png", dpi=figures.BASELINE_DPI))
    assert compare_images(str(paths[0]), str(paths[0]), tol=0) is None
    assert compare_images(str(paths[0]), str(paths[1]), tol=figures.TOLERANCE) is not None


def test_figures_are_byte_stable(tmp_path):
    """Same seed, same bytes (no timestamps in the PNGs): a matplotlib figure and a 3D one."""
    for name in ("fig05_regions", "fig02_regions"):
        a = figures.render_small(name, tmp_path / "a" / name)
        b = figures.render_small(name, tmp_path / "b" / name)
        assert a == b
        for rel in a:
            assert (tmp_path / "a" / name / rel).read_bytes() == \
                (tmp_path / "b" / name / rel).read_bytes(), rel


def test_baselines_are_small():
    total = sum(p.stat().st_size for p in figures.BASELINE_DIR.rglob("*.png"))
    assert 0 < total < 1_500_000, total


# ------------------------------------------------------------------------------ gallery

def test_gallery_lists_every_figure_with_caption_paper_and_command(tmp_path):
    from PIL import Image

    for name in NAMES:
        Image.new("RGB", (4, 4)).save(tmp_path / f"{name}.png")
    (tmp_path / "fig90_report_stripgroove").mkdir()
    (tmp_path / "fig90_report_stripgroove" / "report.html").write_text("<html></html>")
    page = figures.write_gallery(tmp_path).read_text(encoding="utf-8")
    again = figures.write_gallery(tmp_path).read_text(encoding="utf-8")
    assert page == again
    reg = figures.registry()
    for name in NAMES:
        assert f"<img src='{name}.png'" in page
        assert f"python -m deburr_lab.figures {name}" in page
        assert reg[name]["caption"] and len(reg[name]["caption"]) > 80, name
        words = reg[name]["caption"].split()[:6]
        assert " ".join(words) in page.replace("&#x27;", "'")
    assert "Reproduces: Fig. 3." in page and "not in the paper" in page
    assert "href='fig90_report_stripgroove/report.html'" in page
    # only links inside the folder
    for ref in re.findall(r"(?:src|href)='([^']+)'", page):
        assert "://" not in ref and not ref.startswith("/")


def test_gallery_leaves_out_figures_not_made(tmp_path):
    from PIL import Image

    Image.new("RGB", (4, 4)).save(tmp_path / "fig05_regions.png")
    page = figures.write_gallery(tmp_path).read_text(encoding="utf-8")
    assert "fig05_regions.png" in page and "fig07_toolpath.png" not in page


# ------------------------------------------------------------------------------ house style

def test_style_doctests():
    result = doctest.testmod(style, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 10 and result.failed == 0


@pytest.mark.parametrize("value, uncertainty, expected", [
    (3.00184, 0.0021, ("3.0018", "0.0021")),      # leading 2: two significant digits
    (3.00184, 0.004, ("3.002", "0.004")),         # leading 4: one
    (752.3, 3.1, ("752", "3")),
    (0.75234, 0.0148, ("0.752", "0.015")),
    (12346.0, 150.0, ("12350", "150")),       # rounds to tens
    (1.0, 0.0, ("1.0", "0")),                     # no uncertainty: two significant digits
])
def test_round_to_uncertainty(value, uncertainty, expected):
    assert style.round_to_uncertainty(value, uncertainty) == expected


@pytest.mark.parametrize("mm, text", [
    (0.0253, "25 µm"), (0.75, "750 µm"), (0.0034, "3.4 µm"), (0.999, "999 µm"),
    (1.0, "1.0 mm"), (3.0, "3.0 mm"), (12.25, "12 mm"), (-0.2, "-200 µm"),
    (float("nan"), "–"), (None, "–"),
])
def test_format_length_writes_um_below_a_millimetre(mm, text):
    assert style.format_length(mm) == text


def test_format_length_rounds_to_its_uncertainty():
    # fig11's old "3.0018 mm": the centre is known to ~2 um, so 4 decimals of mm are too many
    assert style.format_length(3.0018, uncertainty=0.004) == "3.002 mm"
    assert style.format_measurement(0.7523, 0.0031) == "752 ± 3 µm"
    assert style.format_measurement(3e-4, 5e-4, unit="µm") == "0.3 ± 0.5 µm"


@pytest.mark.parametrize("p, text", [
    (4.53e-19, "< 1e-6"), (0.0, "< 1e-6"), (2.2e-4, "2e-4"), (0.0312, "0.031"), (0.5, "0.50"),
    (1.0, "1.0"), (None, "–"), (float("nan"), "–"),
])
def test_format_pvalue(p, text):
    assert style.format_pvalue(p) == text


def test_figure_sizes_are_journal_columns():
    assert style.figsize("single", 60.0) == (round(85 / 25.4, 3), round(60 / 25.4, 3))
    w, h = style.figsize("double")
    assert w == round(175 / 25.4, 3) and h == pytest.approx(0.4 * w, abs=1e-3)


def _lightness(rgb):
    """CIE L* of sRGB colours (D65), 0 (black) .. 100 (white)."""
    rgb = np.asarray(rgb, float)[..., :3]
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    y = lin @ np.array([0.2126, 0.7152, 0.0722])
    return np.where(y > 216 / 24389, 116 * np.cbrt(y) - 16, y * 24389 / 27)


def test_burr_map_runs_light_to_dark_and_stays_visible():
    cmap = style.burr_cmap()
    L = _lightness(cmap(np.linspace(0, 1, 64)))
    assert np.all(np.diff(L) < 0)             # monotone: low = light, high = dark
    assert L[0] < 85                           # the lowest burr is not white on a white page
    # perceptually uniform (magma is uniform in CAM02-UCS; in CIE L* its steps vary by < 2x):
    # equal steps in height, similar steps in lightness
    steps = -np.diff(_lightness(cmap(np.linspace(0, 1, 9))))
    assert steps.max() < 2.0 * steps.min()


def test_deviation_map_diverges_from_a_light_centre():
    cmap = style.deviation_cmap()
    L = _lightness(cmap(np.linspace(0, 1, 65)))
    assert L.argmax() in range(28, 37) and L[0] < 50 and L[-1] < 50


def test_categorical_colours_are_okabe_ito_and_leave_vermillion_to_burrs():
    cols = style.category_colors(5)
    assert len(set(cols)) == 5 and set(cols) <= set(style.OKABE_ITO.values())
    assert style.OKABE_ITO["vermillion"] not in cols
    assert style.COLORS["burr"] == style.OKABE_ITO["vermillion"]


def test_scale_bar_on_an_image_uses_its_pixel_scale():
    import matplotlib.pyplot as plt

    with style.house_style():
        fig, ax = plt.subplots()
        ax.imshow(np.zeros((100, 400, 3)))
        bar = style.scale_bar(ax, pixels_per_mm=8.0)   # 50 mm across: a 10 mm bar (1-2-5 step)
        assert bar.txt_label.get_text() == "10 mm"
        plt.close(fig)
