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
# # 06 - The bicycle-fork case study: flash on the parting line -> scan -> burrs -> 3D path (Figs. 11, 12)
#
# The paper tests its method on die-cast bicycle forks (Sec. 3). We build a fork-blade-like
# casting in code (`deburr_lab.fork`): a tapered, gently curved loft of superellipse sections
# (`|u/a|^p + |v/b|^p = 1`, p = 3.5) joined to a crown block, with a thin flash fin planted along
# its parting line (`deburr_lab.mesh_burrs`), heights and widths varying along the path and a
# clean stretch without flash. A simulated Keyence LJ-X8080 (`deburr_lab.sensor`) looks along the
# outward normal at the parting line, one laser line per section; `deburr_lab.sweep` fits every
# section (RANSAC, tracking the previous section's model), finds the burr, places the cutter and
# chains the poses into a 3D path in the part frame, with the laser-to-cutter lead of Fig. 10.
# Everything is scored against the planted truth.

# %%
import json

from IPython.display import Image, display

from deburr_lab import sweep
from deburr_lab.figures import fig_fork
from deburr_lab.studies.edge import run_edge_case

PARAMS = dict(step=1.0, window=(-4.0, 4.0), model="cad", lead=20.0, radius=3.0, rng=2022)

# %% [markdown]
# ## The run
# Sections every 1 mm of parting line, the profile cut to +/- 4 mm around the parting line (the
# scan centred on the burr, Fig. 4). Over that window a 4th-order polynomial matches the
# superellipse section to 1.5 um, and the model selection on the CAD section picks it too (the
# paper's own worked model, Sec. 2.2 step 3).

# %%
run = fig_fork.fork_run(**PARAMS)
print(run)
print(json.dumps(run.summary(), indent=1))

# %% [markdown]
# The model from the CAD sections (paper step 1), on five sections of the nominal casting:

# %%
from deburr_lab.cad.sections import cut_sections

cad = cut_sections(run.case.nominal, run.case.frames[::60], half_width=5.0, split=False)
print(sweep.cad_models(cad, window=PARAMS["window"]))

# %% [markdown]
# ## Fig. 11: one cross-section - contour information and cutter trajectory

# %%
for path in fig_fork.fig11_fork_section(**PARAMS):
    display(Image(filename=str(path)))

# %% [markdown]
# ## Fig. 12: before and after (simulated removal along the path)
# The removal is a model, stated in `sweep.removal_residual`: the flank cutter (a cylinder of
# radius r along the path) removes everything inside it between consecutive engaged sections;
# a fin keeps the cusp below the cylinder beside the contact, `(|x_fin - x_cut| + w/2)^2 / 2r`.

# %%
for path in fig_fork.fig12_fork_before_after(**PARAMS):
    display(Image(filename=str(path)))

# %% [markdown]
# ## 3D burr map: detected height along the parting line, and against the truth

# %%
for path in fig_fork.fig14_fork_burr_map(**PARAMS):
    display(Image(filename=str(path)))

# %% [markdown]
# ## The exported 3D path
# Columns `x, y, z` (cutter centre) and `i, j, k` (tool axis, along the parting line in flank
# mode), then the contact normal, the section, its arc length, `cut_step` (the scan index at
# which the cutter reaches the row: section + lead / step, Fig. 10), the burr and engaged flags.

# %%
from deburr_lab.paths import figures_dir

csv = run.result.to_csv(figures_dir() / "fork_path.csv")
print(csv.read_text().splitlines()[0])
print("\n".join(csv.read_text().splitlines()[100:103]))
print(f"lead {run.result.lead:g} mm = {run.result.lead_steps} sections")

# %% [markdown]
# ## Real CAD meshes: a bead planted along a machined edge
# Two bundled meshes (`data/cad`, inch files converted to mm at load): the longest straight
# convex right-angle edge is found with `sections.sharp_edges`, a bead with an arc top (every
# top point at the planted height from the edge, the corner model's distance) is planted along
# it, scanned, and swept with the two-line corner model (paper Fig. 13).

# %%
for name in ("featuretype.STL", "angle_block.STL"):
    edge = run_edge_case(name, step=2.0, rng=5, progress=False)
    s = edge.summary()
    print(f"{name}: edge {s['edge']} ({s['edge_length_mm']:.1f} mm, {s['angle_deg']:.1f} deg): "
          f"{s['found']}/{s['planted_sections']} sections with the bead found, height error "
          f"median {100 * s['height_rel_err_median']:.2f} %, max {100 * s['height_rel_err_max']:.2f} %; "
          f"failed sections: {sorted(set(e for e in edge.result.errors if e))}")

# %% [markdown]
# ## A gate stub on the crown (paper Fig. 2c)
# A 3 mm high, 8 mm wide cylinder stub on the crown's free face, swept with a bow-shaped gate
# region (`sections.gate_region`), the flat face modelled by a line.

# %%
from deburr_lab.studies import fork

gate = fork.run_gate_case(rng=3, progress=False)
print(gate)
print(gate.summary())
