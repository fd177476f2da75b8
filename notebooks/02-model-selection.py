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
# # 02 - Model selection: R^2, residual plots and the lowest adequate order (paper Fig. 3)
#
# The paper fits each cross-section segment with the lowest-order model whose coefficient of
# determination is high and whose residual plot passes four criteria: residuals (1) close to 0,
# (2) randomly and evenly spread, (3) without a consistent pattern, (4) without predictable
# information. `deburr_lab.selection` turns the four criteria into statistics (t-test,
# spread ratio + Levene, runs test, Durbin-Watson, Ljung-Box, an F-test of the residuals on a
# Legendre basis), judged by effect size so that 3,200-point profiles do not reject harmless
# structure, and adds a noise-scale rule for flat faces, where R^2 is near 0 even for the right
# line.

# %%
import numpy as np
from IPython.display import Image, display

from deburr_lab import selection
from deburr_lab.figures import fig_selection
from deburr_lab.sim.synthetic import make_profile

SEED = 7
X0, Z0 = 700.0, 50.0          # robot coordinates, mm

# %% [markdown]
# ## One seeded profile with a known model
# A fourth-order polynomial (the paper's worked example), 3,200 points, 5 um noise, near x = 700
# mm. `exhaustive=True` fits every candidate so the table shows why each lower order fails.

# %%
prof = make_profile("poly4", rng=SEED, x_offset=X0, z_offset=Z0)
sel = selection.select_model(prof.points, exhaustive=True)
print(sel)
print(f"estimated noise {1e3 * sel.noise:.2f} um (planted 5 um along z)")
print(sel.format_table())

# %% [markdown]
# The residual tests of the accepted model, as a result object:

# %%
sel.tests

# %% [markdown]
# ## The paper's rule and the flat face
# With `rule="paper"` a flat face gets no model: SS_tot is only noise, so R^2 ~ 0 for the right
# line. The default rule also accepts a residual scale at the sensor noise.

# %%
flat = make_profile("line", rng=SEED, params={"phi": np.pi / 2, "rho": Z0}, x_offset=X0)
for rule in ("paper", "default"):
    s = selection.select_model(flat.points, rule=rule, candidates=("line", "poly2", "circle"))
    print(f"{rule:8s} -> {s.name} accepted={s.accepted}  R^2 of the line = {s.table[0]['r2']:.3f}")

# %% [markdown]
# ## How often the planted family wins
# A small sweep (the test suite runs 200 profiles with `-m slow`).

# %%
hits = {}
for family in ("line", "poly2", "poly3", "poly4", "circle", "ellipse"):
    names = [selection.select_model(make_profile(family, rng=s, x_offset=X0).points).name
             for s in range(4)]
    hits[family] = names
hits

# %% [markdown]
# ## Segments
# A corner profile is split where the chord direction turns; each segment gets its own model.

# %%
corner = make_profile("corner", rng=SEED, x_offset=X0, z_offset=Z0)
for a, b in selection.split_segments(corner.points):
    s = selection.select_model(corner.points[a:b])
    print(f"points {a:4d}-{b:4d}: {s.name} accepted={s.accepted}")

# %% [markdown]
# A real profile: StripGroove row 275 splits at the groove's shadow gaps into the block top,
# the groove bottom and the right-hand face. Real faces are not ideal: the block top has small
# steps (no candidate is adequate; the lowest-BIC one is returned with `accepted=False`), and the
# groove bottom curls up near the walls, so over its full width a higher order wins (the middle,
# x 7-12.5 mm, is a line: see the tests).

# %%
from deburr_lab.io.sick import load_sick

row = load_sick("StripGroove").profile(275).points
for a, b in selection.split_segments(row):
    s = selection.select_model(row[a:b], candidates=fig_selection.ARC_CANDIDATES)
    print(f"x {row[a, 0]:6.2f} .. {row[b - 1, 0]:6.2f} mm: {s.name:6s} accepted={s.accepted} "
          f"noise={1e3 * s.noise:.1f} um")

# %% [markdown]
# ## Fig. 3 on synthetic profiles
# (a) a line on a slightly curved face leaves a trend; (b) a line on a face whose noise grows
# along x leaves a fan (rejected by the spread test although R^2 = 0.9999); (c) a line on an arc
# is unsuitable (U-shaped residuals); the circle on the same arc leaves random residuals.

# %%
path, = fig_selection.fig03_residuals()
display(Image(filename=str(path)))

# %% [markdown]
# ## Fig. 3 on real SICK profiles
# StripGroove's block top is bowed (a line leaves a trend); the plane under AnalyzeHeightMap's
# cylinder is not flat to the noise either; on the cylinder arc the circle leaves a systematic
# wave of ~2 noise, and the selector accepts a polynomial instead (the arc is not a perfect
# circle in this sensor's coordinates).

# %%
path, = fig_selection.fig03_residuals_real()
display(Image(filename=str(path)))

# %%
arc = fig_selection.real_cases()[-1]["points"]
print(selection.select_model(arc, candidates=fig_selection.ARC_CANDIDATES,
                             exhaustive=True).format_table())
