"""The model registry: :data:`MODELS` by name, :data:`ORDER` (candidates from the lowest order up),
:func:`get_model`, and the lists other modules derive from the models' capabilities
(:data:`KERNEL_MODELS`, :data:`MODEL_CHOICES`) so that no module outside ``models`` lists names.
"""
from __future__ import annotations

from deburr_lab.errors import DataError
from deburr_lab.models.base import CurveModel
from deburr_lab.models.conic import Circle, Ellipse
from deburr_lab.models.corner import Corner
from deburr_lab.models.line import Line
from deburr_lab.models.polynomial import POLY_CLASSES
from deburr_lab.models.superellipse import Superellipse

__all__ = ['MODELS', 'ORDER', 'AUTO', 'MODEL_CHOICES', 'KERNEL_MODELS', 'get_model']


# ----------------------------------------------------------------------------------------------
MODELS = {cls.name: cls for cls in (Line, *(POLY_CLASSES[d] for d in range(1, 7)), Circle,
                                     Ellipse, Superellipse, Corner)}

#: Candidates from lowest to highest order, the order the selector tries them in. Sorted by the
#: number of free parameters (``n_params``); at equal count the linear fit comes first (poly2
#: before circle, poly4 before ellipse: cheaper, and the paper's default family), and the
#: superellipse (6) comes last although poly6 has 7, because it generalises the ellipse and is a
#: slow nonlinear fit. ``poly1`` is left out: the line is the same curve with orthogonal
#: (rotation-invariant) residuals. The corner is not a smooth-curve candidate; the selector
#: considers it only when asked (``candidates=[..., "corner"]``).
ORDER = ("line", "poly2", "circle", "poly3", "poly4", "ellipse", "poly5", "poly6", "superellipse")

#: The word that asks for model selection per profile instead of a family (the engine's
#: ``model="auto"``, a plan region's ``model: auto``).
AUTO = "auto"

#: What a user may ask for: every registered family, then :data:`AUTO`.
MODEL_CHOICES = (*MODELS, AUTO)

#: ``{name: (family code, degree)}`` of the families the compiled kernels run
#: (:attr:`Capabilities.kernel`), in registry order.
KERNEL_MODELS = {name: cls.capabilities.kernel for name, cls in MODELS.items()
                 if cls.capabilities.kernel is not None}

def get_model(name):
    """The model class registered as ``name`` (a class is passed through).

    Raises
    ------
    ValueError
        For an unknown name, listing the known ones.
    """
    if isinstance(name, type) and issubclass(name, CurveModel):
        return name
    try:
        return MODELS[str(name).lower()]
    except KeyError:
        raise DataError(None, f"unknown curve model {name!r}; known: {sorted(MODELS)}") from None
