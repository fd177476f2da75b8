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
# # 08 - Inspecting a part against its golden part and against CAD
#
# A real scan comes in the sensor's frame, not the CAD's. `deburr-lab inspect` registers it to a
# reference (a CAD mesh, or the scan of a good part), measures every point against the nominal of
# its section, separates burrs from design, and joins burr points into 3D burrs (issue 14).
#
# 1. The real SICK EdgeMatcher3D pair: the same round part scanned twice, turned by about half a
#    turn inside a fixture that did not move. The teach scan is the golden part; the part is
#    segmented automatically (the fixture is not registered, or a whole-scene registration locks
#    onto it).
# 2. A simulated burred part (featuretype.STL with beads on three edges and a gate stub), set on a
#    table beside a fixture, misplaced by half a turn, tilted and shifted, against its CAD model.

# %%
import numpy as np
from IPython.display import Image, display

from deburr_lab.figures.fig_inspect import casting, fig30_inspect_real, fig31_inspect_casting
from deburr_lab.inspect import inspect
from deburr_lab.inspect.reference import load_reference
from deburr_lab.inspect.registration import coarse, pose_error, refine
from deburr_lab.inspect.scanpoints import read_scan_points
from deburr_lab.inspect.segment import segment_part
from deburr_lab.paths import data_file, figures_dir

SEED = 0

# %% [markdown]
# ## Real pair: segmentation, coarse and fine registration
# The part is the largest smooth blob that does not run off the view, cut from its fixture by a
# 2 mm erosion. The coarse pose comes from FPFH features and a seeded RANSAC, the fine one from
# Tukey-weighted point-to-plane ICP.

# %%
scan = read_scan_points(data_file("sick", "EdgeMatcher3D_matchImages.json"))
ref = load_reference(data_file("sick", "EdgeMatcher3D_teachImages.json"))
part = segment_part(scan)
print(scan, ref, f"part: {part.mean():.1%} of the scan", sep="\n")

T0, voxel, n_inliers = coarse(scan.points[part], ref.points, ref.normals, rng=SEED)
T1, rmse, used, _ = refine(scan.points[part][::20], ref, T0, k=1.0)
print(f"coarse: voxel {voxel:.2f} mm, {n_inliers} agreeing features; "
      f"turn {np.degrees(np.arctan2(T0[1, 0], T0[0, 0])):.1f} deg")
print(f"fine (one stage): turn {np.degrees(np.arctan2(T1[1, 0], T1[0, 0])):.2f} deg, "
      f"rmse {rmse * 1000:.0f} um on {used} points")

# %% [markdown]
# ## Real pair: the whole inspection
# (`inspect` runs the stages above with its multi-start and all checks, then the per-section
# nominal fit and the 3D burrs.) The part has no burrs: what is left are edge pixels.

# %%
res = inspect(scan, ref, rng=SEED)
reg = res.registration
print(res)
print(f"fitness {reg.fitness:.3f} (part {reg.fitness_part:.3f}), rmse {reg.rmse_mm:.4f} mm, "
      f"overlap {reg.overlap:.3f}, burr points {res.burr.sum() / res.matched.sum():.3%} of matched")
paths = fig30_inspect_real(out=figures_dir())
for p in paths:
    display(Image(str(p)))

# %% [markdown]
# ## Simulated burred part against CAD
# Truth is known: the pose, and for every point whether it lies on a burr, the part or the table.

# %%
sim, res_sim = casting()
ang, dist = pose_error(res_sim.registration.transform, np.linalg.inv(sim.pose),
                       sim.points.points[sim.on_part].mean(0))
truth = sim.on_burr & (sim.height > res_sim.eps_mm)
tp = np.sum(res_sim.burr & truth)
f1 = 2 * tp / (2 * tp + np.sum(res_sim.burr & ~truth) + np.sum(~res_sim.burr & truth))
print(f"pose error {ang:.4f} deg, {dist:.4f} mm; burr F1 per point {f1:.3f}")
for b in res_sim.burrs:
    print(f"burr {b['burr_id']}: {b['n_points']} points, length {b['length_mm']:.1f} mm, "
          f"max height {b['max_height_mm']:.4f} mm")
for p in fig31_inspect_casting(out=figures_dir()):
    display(Image(str(p)))
