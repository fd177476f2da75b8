"""The nominal of every section, from the registered reference, and the fit with it as a prior.

The paper fits each segment of a cross-section with the model its CAD section prescribes and
calls what stands out of that fit burr. Here the laser plane of each profile crosses the
registered reference's surface patches (:mod:`deburr_lab.inspect.reference`: faces split at
edges, or a golden scan's smooth pieces); each crossing is one *segment* of that profile's
nominal section, and its model is the reference surface itself. The scanned points of a segment
are fitted with the nominal as a prior: the nominal may move by a bounded offset along its
normal and tilt by a bounded slope along the profile (what is left of the registration error,
and the form error of a casting), robustly (Tukey's biweight: burr points, far out, get no
weight). The deviation of a point is then its signed distance to the moved nominal.

:func:`section_curves` cuts the registered reference mesh with chosen laser planes
(:func:`deburr_lab.sections.cut_sections`) for the report's section plots.
"""
import numpy as np

from deburr_lab.cad.sections import cut_sections
from deburr_lab.inspect.settings import DEFAULT

__all__ = ["segment_ids", "fit_segments", "section_frames_of", "section_curves"]


def segment_ids(row, patch):
    """(K,) int64 segment of each point: one per (profile, reference patch) pair, and the count.

    >>> segment_ids(np.array([0, 0, 1, 1]), np.array([3, 5, 3, 3]))[0].tolist()
    [0, 1, 2, 2]
    """
    patch = np.asarray(patch, np.int64) + 1          # -1 (no patch) is a segment of its own
    key = np.asarray(row, np.int64) * (int(np.max(patch)) + 1) + patch
    _, seg = np.unique(key, return_inverse=True)
    return seg.astype(np.int64), int(seg.max()) + 1 if len(seg) else 0


def _tukey(r, k):
    u = np.clip(np.abs(r) / k, 0.0, 1.0)
    return (1.0 - u * u) ** 2


def fit_segments(signed, along, seg, n_seg, use, sigma, settings=DEFAULT, iterations=5):
    """Bounded robust fit of every segment: ``signed ~ a_s + b_s (along - centre_s)``.

    Parameters
    ----------
    signed : (K,) float
        Signed distance of each point to the nominal (+ outside), mm.
    along : (K,) float
        Position of each point along its profile (mm), for the slope.
    seg : (K,) int64
        Segment of each point (:func:`segment_ids`), ``n_seg`` in all.
    use : (K,) bool
        Points allowed to take part (matched points).
    sigma : float
        Noise sigma, mm: the Tukey width is 4.685 sigma (95 % Gaussian efficiency, Holland &
        Welsch 1977) and the offset bound grows with it.
    settings : Settings
        ``prior_offset`` (+ ``prior_offset_sigma`` sigmas) bounds ``|a|``, ``prior_slope``
        bounds ``|b|``; segments of fewer than ``min_segment_points`` points keep a = b = 0.

    Returns
    -------
    correction : (K,) float
        ``a_s + b_s (along - centre_s)`` at each point (0 where the segment is not fitted).
    a, b : (n_seg,) float
    """
    signed = np.where(use, signed, 0.0)
    k = 4.685 * sigma
    bound = settings.prior_offset + settings.prior_offset_sigma * sigma
    w0 = use.astype(float)
    cnt = np.bincount(seg, w0, n_seg)
    centre = np.bincount(seg, w0 * along, n_seg) / np.maximum(cnt, 1)
    t = along - centre[seg]
    a = np.zeros(n_seg)
    b = np.zeros(n_seg)
    # start from the nominal itself (a = b = 0): burr points are out of the kernel from the start
    for _ in range(iterations):
        r = signed - a[seg] - b[seg] * t
        # burrs stand out on the + side only: + residuals beyond 2 sigma get no say, or a
        # segment mostly covered by a low burr would be lifted onto it (bias on clean noise:
        # E[r | r < 2 sigma] = -0.055 sigma)
        w = w0 * _tukey(r, k) * (r < 2.0 * sigma)
        sw = np.bincount(seg, w, n_seg)
        st = np.bincount(seg, w * t, n_seg)
        stt = np.bincount(seg, w * t * t, n_seg)
        sr = np.bincount(seg, w * signed, n_seg)
        srt = np.bincount(seg, w * signed * t, n_seg)
        det = sw * stt - st * st
        ok = (np.bincount(seg, (w > 0).astype(float), n_seg) >= settings.min_segment_points)
        good = ok & (det > 1e-12 * np.maximum(sw * stt, 1e-300))
        na = np.where(good, (stt * sr - st * srt) / np.where(good, det, 1.0),
                      np.where(ok, sr / np.maximum(sw, 1e-300), 0.0))
        nb = np.where(good, (sw * srt - st * sr) / np.where(good, det, 1.0), 0.0)
        a = np.clip(na, -bound, bound)
        b = np.clip(nb, -settings.prior_slope, settings.prior_slope)
    return a[seg] + b[seg] * t, a, b


def section_frames_of(transform, y, x0=0.0):
    """Laser-plane frames, in the reference frame, of height-map profiles at scan positions ``y``.

    A profile of a height map lies in the scan plane ``y = y_i`` with local x = scan x and
    local z = scan z; mapped by ``transform`` (scan -> reference) that is the section frame
    :func:`deburr_lab.sections.cut_sections` expects (columns x, y = plane normal, z, origin).

    Returns
    -------
    (F, 4, 4) float
    """
    y = np.atleast_1d(np.asarray(y, float))
    S = np.tile(np.eye(4), (len(y), 1, 1))
    S[:, 0, 3] = x0
    S[:, 1, 3] = y
    return np.einsum("ij,fjk->fik", np.asarray(transform, float), S)


def section_curves(mesh, transform, y, half_width=400.0):
    """The registered reference mesh cut by the laser planes of profiles at ``y``.

    Returns
    -------
    list of deburr_lab.sections.Section
        Polylines in profile coordinates ``(x, z)`` of the scan (the section frame is the
        profile's own).
    """
    return cut_sections(mesh, section_frames_of(transform, y), half_width=half_width)
