"""Curve models of a profile's boundary: line, polynomial, circle, ellipse, superellipse, corner.

Every model follows one small protocol (docs/design.md, "Curve models"), in the style of
scikit-image's ``measure`` models: ``from_sample`` (minimal sample, for RANSAC),
``from_estimate`` (least squares on many points), ``residuals`` (signed *orthogonal* distance),
``project``, ``normal``, ``evaluate``, named ``params`` and ``from_params``. A degenerate input
returns a falsy :class:`EstimateFailure` with a reason; it never raises, warns or returns NaN.

Every fit centres and scales the points first, so a profile in robot coordinates (x near 700 mm,
5 um noise) fits as well as one near the origin. Linear fits use ``numpy.linalg.lstsq`` (QR/SVD),
never normal equations; circle and ellipse are refined geometrically (orthogonal distances) after
their algebraic fit, which is biased.

Sign conventions: line and polynomials are positive above (z larger; +x for a vertical line);
circle, ellipse and superellipse positive outside; corner positive outside the sector (< 180 deg)
between its two rays.
"""
from deburr_lab.models.base import CurveModel, EstimateFailure, as_points
from deburr_lab.models.conic import Circle, Ellipse
from deburr_lab.models.corner import Corner
from deburr_lab.models.line import Line
from deburr_lab.models.polynomial import Poly1, Poly2, Poly3, Poly4, Poly5, Poly6, Polynomial
from deburr_lab.models.base import Capabilities
from deburr_lab.models.registry import AUTO, KERNEL_MODELS, MODEL_CHOICES, MODELS, ORDER, get_model
from deburr_lab.models.superellipse import Superellipse

__all__ = [
    'EstimateFailure',
    'CurveModel',
    'Line',
    'Polynomial',
    'Poly1',
    'Poly2',
    'Poly3',
    'Poly4',
    'Poly5',
    'Poly6',
    'Circle',
    'Ellipse',
    'Superellipse',
    'Corner',
    'MODELS',
    'ORDER',
    'AUTO',
    'MODEL_CHOICES',
    'KERNEL_MODELS',
    'Capabilities',
    'get_model',
    'as_points',
]
