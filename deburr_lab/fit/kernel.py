"""The bridge between model objects and the compiled RANSAC kernel's parameter vectors (family
codes, absolute parameters, models built from a kernel result).
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.models.registry import KERNEL_MODELS, get_model

#: ``{name: (family code, degree)}`` of the compiled families, from the models' capabilities.
KERNEL_FAMILIES = KERNEL_MODELS

def kernel_params(family, deg, w):
    """Absolute kernel parameters -> the models' named parameters."""
    if family == 0:
        a, b, c = float(w[0]), float(w[1]), float(w[2])
        if b < 0.0 or (b == 0.0 and a < 0.0):
            a, b, c = -a, -b, -c
        return {"phi": math.atan2(b, a), "rho": c}
    if family == 2:
        return {"xc": float(w[0]), "zc": float(w[1]), "r": float(w[2])}
    out = {"x0": float(w[deg + 1])}
    out.update({f"a{k}": float(w[k]) for k in range(deg + 1)})
    return out

def build_model(name, family, deg, w):
    """Model object from the kernel's absolute parameters (the constructors, without the
    keyword checks of ``from_params``: the kernel's numbers are finite by construction)."""
    cls = get_model(name)
    if family == 0:
        a, b, c = w[:3].tolist()
        model = cls(math.atan2(b, a), c)
    elif family == 2:
        model = cls(*w[:3].tolist())
    else:
        model = cls(float(w[deg + 1]), w[: deg + 1], 1.0)
    # The kernel's own parameter vector: a tracker passes it back as ``init`` without going
    # through the named parameters (see kernel_vector).
    model._kernel_vector = w[: deg + 2] if family == 1 else w[:3]
    return model

def kernel_vector(family, deg, model):
    """A model of the family -> absolute kernel parameters (the layout ``run`` returns)."""
    cached = getattr(model, "_kernel_vector", None)
    if cached is not None:
        return cached
    p = model.params
    if family == 0:
        return np.array([math.cos(p["phi"]), math.sin(p["phi"]), p["rho"]])
    if family == 2:
        return np.array([p["xc"], p["zc"], p["r"]])
    return np.array([p[f"a{k}"] for k in range(deg + 1)] + [p["x0"]], dtype=np.float64)

#: ``init`` of a kernel call without a warm start (empty: none).
NO_INIT = np.empty(0)
