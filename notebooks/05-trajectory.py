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
# # 05 - Deburring trajectory: cutter placement on the nominal contour (paper Fig. 7)
#
# Two placements of the 6 mm end mill (radius r = 3 mm):
# - `mode="end"`: the cutter bottom on the contour, the tool axis along the contour normal;
# - `mode="flank"` (default, the command line's): the cutter axis parallel to the contour
#   direction (out of the section plane), its centre shifted by r along the normal n1.
#
# Poses every 0.1 mm along the contour, over the burr segments plus a 1 mm lead-in/lead-out, or
# over the whole contour. Around a convex vertex the cutter rolls; in a concave corner it stops
# where it touches both faces. `gouge_check` verifies that no centre comes closer than r to the
# nominal.

# %%
import numpy as np
from IPython.display import Image, display

from deburr_lab.engine.profile import process_profile
from deburr_lab.figures.fig_burrs import fig07_toolpath, synthetic_cases
from deburr_lab.paths import figures_dir
from deburr_lab.toolpath.cutter import cutter_path
from deburr_lab.toolpath.gouge import gouge_check

SEED = 20221
RADIUS = 3.0     # mm: the paper's 6 mm four-edge end mill
STEP = 0.1       # mm between poses along the contour
LEAD = 1.0       # mm lead-in / lead-out

# %% [markdown]
# ## Processed edge: flank path over the burrs

# %%
edge = synthetic_cases()["edge"]
res = process_profile(edge.x, edge.z, edge.valid, model="corner", sensor=edge.sensor, rng=SEED,
                      tool_radius=RADIUS, step=STEP, lead=LEAD)
path = res.toolpath
print(res)
print(path, gouge_check(path, res.model))
print("first poses [x, z, nx, nz]:\n", np.round(path.points[:3], 4))
# The centre is exactly r from the nominal (the corner's two rays):
print("clearance range:", np.ptp(np.abs(res.model.residuals(path.centres))), "mm")

# %% [markdown]
# ## Parting line: flank versus end placement, and the CSV export

# %%
part = synthetic_cases()["parting"]
res = process_profile(part.x, part.z, part.valid, model="poly4", sensor=part.sensor, rng=SEED)
ranges = [(s.x_start, s.x_end) for s in res.burrs.segments]
flank = cutter_path(res.model, sensor=part.sensor, x_ranges=ranges, points=part.points)
end = cutter_path(res.model, sensor=part.sensor, x_ranges=ranges, points=part.points, mode="end")
print(flank, gouge_check(flank, res.model))
print(end)
print("end TCPs lie on the nominal:", float(np.abs(res.model.residuals(end.points[:, :2])).max()), "mm")
csv = flank.to_csv(figures_dir() / "05-parting-line-toolpath.csv")
print(csv.read_text().splitlines()[:3])

# %% [markdown]
# ## Fig. 7 - deburring trajectory generation
# (a) workpiece edge, (b) parting line / riser, (c) a real concave corner (SICK prism on its base
# plate, whole contour).

# %%
for p in fig07_toolpath():
    display(Image(filename=str(p)))
