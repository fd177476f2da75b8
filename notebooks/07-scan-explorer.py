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
# # 07 - Scan explorer: region plans on a real SICK scan
#
# A cross-section is made of several curves (paper, Sec. 2.1 step 2), so a *region plan* gives each
# x-range of the profile its own model, RANSAC threshold, burr tolerance epsilon, sensor position
# and cutter radius. The explorer steps through the scan, edits the plan and refits live; the plan
# it saves is what `deburr-lab scan --plan` and `deburr-lab report --plan` use.
#
# Here: the real StripGroove scan (a block with a ~7 mm wide, ~12 mm deep groove; the groove walls
# are in the laser's shadow) and the bundled plan `data/plans/stripgroove.yaml`.
# In JupyterLab, move the sliders; below, the same callbacks are driven from code so the notebook
# also runs headless.

# %%
from IPython.display import Image, display

from deburr_lab.io.formats import read_scan
from deburr_lab.paths import data_file, figures_dir
from deburr_lab.plan.regions import load_plan
from deburr_lab.viz.explorer import ScanExplorer

PROFILE = 275          # a profile in the middle of the scan
SEED = 0

scan = read_scan(data_file("sick", "StripGroove_image_9.json"))
plan = load_plan(data_file("plans", "stripgroove.yaml"))
scan, plan

# %%
explorer = ScanExplorer(scan, plan, rng=SEED)
explorer.widgets["profile"].value = PROFILE
explorer          # the interactive interface (sliders, model selector, statistics, figure)

# %% [markdown]
# The statistics of every region of the current profile (what the table in the interface shows):

# %%
for row in explorer.stats:
    print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in row.items()})
display(Image(explorer.render_png()))

# %% [markdown]
# Why the plan fits the left face with poly2: the face is bowed by ~0.4 mm. Switch its model to a
# line and back and compare the residual-plot criteria (paper Sec. 2.1 step 4) - the line leaves
# about twice the predictable structure. On this real machined face no low order is perfectly
# random (surface texture), so the plan takes the lowest order that removes the bow.

# %%
explorer.widgets["region"].value = "left_face"
for model in ("line", "poly2"):
    explorer.widgets["model"].value = model
    row = explorer.stats[0]
    print(f"{model:6s} R2 = {row['r2']:.4f}  burrs = {row['n_burrs']}  residual plot: "
          + ("random" if row["residuals_ok"] else "; ".join(row["residual_reasons"])))

# %% [markdown]
# Try another model on the groove floor: the selector refits only that region.

# %%
explorer.widgets["region"].value = "groove_floor"
explorer.widgets["model"].value = "poly2"
print(explorer.stats[1])
explorer.widgets["model"].value = "line"      # back to the plan's choice

# %% [markdown]
# Save the (edited) plan and look at the whole scan in 3D, coloured by burr height
# (pyvista, a static off-screen render; every 4th profile to keep it quick).

# %%
saved = explorer.save_plan(figures_dir() / "07-stripgroove-plan.yaml")
print("saved", saved)
display(Image(explorer.show_3d(stride=4)))
