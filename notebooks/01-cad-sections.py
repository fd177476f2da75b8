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
# # 01 - CAD sections and the simulated laser line sensor
#
# Paper Sec. 2.1 steps 1-2 and Sec. 3: the CAD model says *where* to deburr (processed edges of a
# machined part; parting lines, gates and risers of a casting, Fig. 2). Planes perpendicular to a
# region's path cut the mesh into 2D sections in the sensor's own (x, z) frame; each section is split
# into segments, one curve model each. A laser line sensor (Keyence LJ-X8080 preset) moved along the
# same path measures those sections on the real part (Fig. 4), a lead distance ahead of the spindle
# (Fig. 10).
#
# Units: STL files carry none. `load_mesh` states them (from a table of the bundled files, or the
# caller's `units=`) and converts to mm once, at load: `featuretype.STL` is in inch.

# %%
from dataclasses import replace

import numpy as np
from IPython.display import Image, display

from deburr_lab import cad as sections
from deburr_lab.cad import sensor
from deburr_lab.figures import fig_cad
from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file

STEP = 0.5          # mm between section planes
HALF_WIDTH = 20.0   # mm: keep the section within |x|, |z| <= HALF_WIDTH of the path point

# %% [markdown]
# ## Deburring regions (Fig. 2)

# %%
mesh = load_mesh(data_file("cad", "featuretype.STL"))
print(mesh.metadata["source_units"], "->", mesh.metadata["units"], "extents (mm):", mesh.extents.round(2))
edges = sections.sharp_edges(mesh, angle_deg=60)
print(len(edges), "sharp-edge chains; longest:", edges[0])
part, parting, gate = fig_cad.casting_regions()
print(parting, gate, sep="\n")
display(Image(filename=str(fig_cad.fig02_regions()[0])))

# %% [markdown]
# ## Sections along a region, split into segments

# %%
frames = sections.section_frames(edges[0], STEP)
cuts = sections.cut_sections(mesh, frames, half_width=HALF_WIDTH)
print(len(frames), "frames; orthonormal:",
      np.allclose(np.einsum("fji,fjk->fik", frames[:, :3, :3], frames[:, :3, :3]), np.eye(3)))
print(cuts[len(cuts) // 5])
display(Image(filename=str(fig_cad.fig21_cad_sections(step=STEP)[0])))

# %% [markdown]
# ## The simulated sensor (Fig. 4) and a scan along the parting line
#
# Dropouts: points the camera cannot see (shadow), faces lit or seen at grazing angles, specular
# faces reflecting the laser away from the camera, and the ends of the fan that miss the part.

# %%
ljx = replace(sensor.LJX8080, noise=0.005, spike_rate=0.001)
poses = sensor.sensor_poses(sections.section_frames(parting, 1.0), sensor=ljx)
result = sensor.scan_mesh(part, poses, sensor=ljx, rng=2022)
print(result, result.scan)
print("dropouts:", result.dropout_counts())
display(Image(filename=str(fig_cad.fig04_sensor()[0])))

# %% [markdown]
# ## Scan line and spindle (Fig. 10)
# The laser plane runs `lead` mm ahead of the cutter along the path, so the next section is
# measured before the cutter gets there.

# %%
display(Image(filename=str(fig_cad.fig10_spindle(lead=20.0)[0])))
