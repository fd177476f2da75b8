# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 04 - Burr detection: the oriented sign test (paper Sec. 2.3, Figs. 5 and 6)
#
# The fitted boundary `f(x, z) = 0` splits the section plane in two. Substituting the sensor
# position decides which side is the environment: the model is flipped so that the sensor side is
# positive and the workpiece is `f <= 0` (Fig. 5a). For a boundary of several segments the
# workpiece is where every `f_i <= 0` (Fig. 5b). A point with `f > epsilon` is a burr (Fig. 6).
#
# Rules used by `deburr_lab.burrs` (reported with every result):
# - `eps="auto"`: `3 * max(1.4826 * MAD(inlier residuals), sensor precision 1 um)`;
# - points above epsilon are chained along the profile (dropouts skipped, gaps of <= 2 points
#   merged); a chain of >= 4 points is a burr, a shorter one an isolated spike;
# - the decision: the longest run of exceedances against the noise alone
#   (p-value of the longest run in `n` Bernoulli(`p0`) trials).

# %%
import numpy as np
from IPython.display import Image, display

from deburr_lab import burrs
from deburr_lab.engine.profile import process_profile
from deburr_lab.figures.fig_burrs import (
    REAL_THRESHOLD,
    fig05_regions,
    fig06_burrs,
    planted_real_profile,
    synthetic_cases,
)

SEED = 20221

# %% [markdown]
# ## Fig. 5 - workpiece and environment regions
# (a) a poly4 parting line with the sensor above; (b) the two faces of the real SICK prism
# (AnalyzeHeightMap, row 40), each oriented by the same sensor: the prism is their intersection.

# %%
for path in fig05_regions():
    display(Image(filename=str(path)))

# %% [markdown]
# ## One profile by hand
# A synthetic parting line with two burrs, two spikes and a dropout: fit, then the sign test.

# %%
case = synthetic_cases()["parting"]
result = process_profile(case.x, case.z, case.valid, model="poly4", sensor=case.sensor, rng=SEED)
b = result.burrs
print(result)
print("epsilon:", round(b.eps, 4), "mm -", b.eps_rule)
print(b.test)
print("exceedance fraction CI:", b.test.ci())
for seg in b.segments:
    print(seg.to_dict())
print("planted:", [{k: round(v, 3) for k, v in s.items() if k in ("x_start", "x_end", "height_mm")}
                   for s in case.burr_segments])
print("spike rows:", np.flatnonzero(b.spikes).tolist(), "- planted spike rows:",
      np.flatnonzero(case.spike).tolist())

# %% [markdown]
# Moving the sensor below the part flips every sign: the same bumps are then inside the material.

# %%
below = burrs.detect_burrs(case.x, case.z, case.valid, result.model, sensor=(0.0, -80.0))
print("sensor above:", len(b.segments), "burrs; sensor below:", len(below.segments), "burrs",
      "(sign", below.sign, ")")

# %% [markdown]
# ## Real SICK profile with planted burrs
# The StripGroove block's top face (row 275, x < 4 mm) has no burr; three bumps 5-10 noise sigmas
# high are planted along +z. The RANSAC threshold is set to 0.05 mm for the coarse real data.

# %%
x, z, valid, truth = planted_real_profile()
real = process_profile(x, z, valid, model="poly4", threshold=REAL_THRESHOLD, rng=SEED)
print(real)
print([s.to_dict() for s in real.burrs.segments])

# %% [markdown]
# ## Fig. 6 - automatic burr detection
# (a) processed edge (corner fit), (b) parting line / riser (poly4), (c) the real face above,
# each with its residual plot: oriented distance to the nominal and epsilon.

# %%
for path in fig06_burrs():
    display(Image(filename=str(path)))
