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
# # 09 - From a scanned burred part to a robot program
#
# The paper ends with a robot cutting the burrs. Here a simulated burred part goes the whole way
# (issue 15): scan -> `deburr-lab inspect` (registration, nominal, 3D burrs, and the robot tool
# path `toolpath.csv`, checked against the part) -> `deburr-lab export` to KUKA KRL and
# URScript.
#
# The part is `featuretype.STL` with beads on three edges, a parting-line fin and a gate stub
# (`deburr_lab.inspect.simulate.plant_burrs`), scanned in the CAD frame, so `inspect` takes
# `--init identity`. Everything is written to `figures_dir()` (a scratch folder by default).

# %%
import dataclasses
import json

import numpy as np
from IPython.display import Image, display

from deburr_lab.cli import main
from deburr_lab.inspect import simulate
from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file, figures_dir
from deburr_lab.robot.path import read_toolpath_csv
from deburr_lab.viz.explorer import PathExplorer

SEED = 0
N_PROFILES = 320                    # profiles of the scan (0.5 mm apart over the part)
PLACEMENT = "end"      # flank (the default, Fig. 7b) puts its holder into this machined part: docs/robot.md
OUT = figures_dir() / "09-robot-program"
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## 1. The scan
# A 1,000-point laser line (0.16 mm pitch), noise as the WIDE sensor's; saved as an NPZ scan.

# %%
mesh = load_mesh(data_file("cad", "featuretype.STL"))
sensor = dataclasses.replace(simulate.WIDE, n_points=1000)
sim = simulate.simulate_scan(mesh, np.eye(4), burrs=(0.1, 0.3, 1.0), n_profiles=N_PROFILES,
                             sensor=sensor, rng=SEED)
scan_file = OUT / "part.npz"
np.savez(scan_file, x=sim.scan.x, z=np.where(sim.scan.valid, sim.scan.z, np.nan), y=sim.scan.y)
print(f"{sim.scan.z.shape[0]} profiles x {sim.scan.z.shape[1]} points; planted burrs:",
      [t.name for t in sim.truths])

# %% [markdown]
# ## 2. `deburr-lab inspect` with the tool path
# The path options of issue 15 are command-line options (defaults shown in `--help`).

# %%
inspect_dir = OUT / "inspect"
code = main(["inspect", str(scan_file), "--reference", str(data_file("cad", "featuretype.STL")),
             "--out", str(inspect_dir), "--init", "identity", "--seed", str(SEED),
             "--placement", PLACEMENT, "--tool-radius", "3", "--quiet"])
assert code == 0
summary = json.loads((inspect_dir / "toolpath.json").read_text())
print(json.dumps({k: summary.get(k) for k in ("n_burrs", "rows", "cut_rows", "path_mm",
                                              "burrs_skipped_gouge", "gouge", "coverage")},
                 indent=1))

# %%
display(Image(filename=str(inspect_dir / "toolpath_3d.png")))

# %%
display(Image(filename=str(inspect_dir / "toolpath_coverage.png")))

# %% [markdown]
# ## 3. Step along the path
# The explorer's path stepper: a slider over the rows of `toolpath.csv`, the pose in its section
# (left) and in 3D with the shank and holder (right). In JupyterLab, show `ex` to get the slider.

# %%
path = read_toolpath_csv(inspect_dir / "toolpath.csv")
ex = PathExplorer(path, mesh=mesh, window_size=(480, 400))
ex.widgets["row"].value = int(np.flatnonzero(path.is_cut)[len(np.flatnonzero(path.is_cut)) // 3])
(OUT / "path_row.png").write_bytes(ex.widgets["figure"].value)
display(Image(filename=str(OUT / "path_row.png")))

# %% [markdown]
# ## 4. Robot programs: KRL and URScript
# `--base` places the part in the robot's base frame (x, y, z mm, A, B, C deg); long programs are
# split with `--max-lines`.

# %%
for fmt, name in (("krl", "deburr.src"), ("urscript", "deburr.script")):
    code = main(["export", str(inspect_dir / "toolpath.csv"), "--format", fmt,
                 "--out", str(OUT / name), "--base", "800,0,400,0,0,0", "--max-lines", "2000"])
    assert code == 0
    print(f"--- {name} ---")
    print("\n".join((OUT / name).read_text().splitlines()[:14]))
