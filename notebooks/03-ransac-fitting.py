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
# # 03 - Robust fitting of the boundary contour (RANSAC, paper Sec. 2.2 and Fig. 13)
#
# The sensor scans with the burr at the centre of the line (Fig. 4). RANSAC fits the nominal
# boundary so that the burr does not pull the curve (Fig. 6): random minimal samples, inliers
# within a threshold of the orthogonal distance, keep the best model, stop after
# `t_max = log(1 - P) / log(1 - r**n)` hypotheses. `deburr_lab.ransac` adds MSAC scoring, a
# least-squares refit of each new best model (local optimisation), degeneracy checks and compiled
# loops (numba) for line, polynomial and circle. A processed edge is two lines: fit one, remove its
# inliers, fit again, intersect (Fig. 13), with guards against ghost lines under the surface.

# %%
from IPython.display import Image, display

from deburr_lab import fit as ransac
from deburr_lab.figures import fig_ransac

P = 0.99          # wanted probability of one all-inlier sample
OUTLIERS = 0.3    # fraction of outlying points in the synthetic profiles

# %% [markdown]
# ## How many hypotheses? (Hartley & Zisserman, Table 4.3)

# %%
for n in (2, 3, 5, 8):
    print(f"sample size {n}:", [ransac.max_trials_for(P, 1 - e, n) for e in (0.05, 0.2, 0.3, 0.5)])

# %% [markdown]
# ## Fig. 4: contour scans with the burr at the centre

# %%
display(Image(filename=str(fig_ransac.fig04_scans()[0])))

# %% [markdown]
# ## Fig. 6: fitting a processed edge and a parting line, burr points marked

# %%
edge = fig_ransac.edge_profile(OUTLIERS)
corner = ransac.fit_corner(edge.points, probability=P, rng=0)
print(corner)
part = fig_ransac.parting_profile(OUTLIERS)
fit = ransac.ransac(part.points, "poly4", probability=P, rng=0)
print(fit)
display(Image(filename=str(fig_ransac.fig06_ransac(outlier_fraction=OUTLIERS)[0])))

# %% [markdown]
# ## Fig. 13: (a) contour, (b) first line, (c) second line, (d) cutter

# %%
display(Image(filename=str(fig_ransac.fig13_edge(outlier_fraction=OUTLIERS)[0])))

# %% [markdown]
# ## Real SICK profiles: groove walls, prism apex, lying cylinder (head/tail split)

# %%
display(Image(filename=str(fig_ransac.fig13_real()[0])))

# %% [markdown]
# ## Tracking consecutive sections
# The previous section's model is scored first and samples come from its inliers: a sweep of
# similar sections costs a couple of hypotheses each, with the cold-start result.

# %%
from deburr_lab.sim.synthetic import make_sweep

sweep = make_sweep("poly4", 50, drift=0.01, rng=3, outlier_fraction=OUTLIERS)
tracker = ransac.Tracker("poly4", threshold=0.015, rng=0)
tracked = [tracker.fit(s.points) for s in sweep]
print("hypotheses per section:", [r.iterations for r in tracked[:10]], "...",
      f"warm {tracker.n_warm}, cold {tracker.n_cold}")

# %% [markdown]
# ## Interactive: threshold, P and model (sliders work in JupyterLab; headless runs draw once)

# %%
import ipywidgets as widgets
import matplotlib.pyplot as plt


def show_fit(threshold_um=15.0, probability=0.99, model="poly4", family="parting"):
    prof = edge if family == "edge" else part
    pts = prof.points
    res = ransac.ransac(pts, model, threshold=threshold_um * 1e-3, probability=probability, rng=0)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1, color="0.7", label="outliers")
    if res.model is not None:
        ax.plot(pts[res.inliers, 0], pts[res.inliers, 1], ".", ms=1, color="C0", label="inliers")
        curve = fig_ransac._curve(res.model)
        ax.plot(curve[:, 0], curve[:, 1], color="C3", lw=1.2, label=model)
    ax.set_title(f"{res!r}", fontsize=7)
    ax.legend(fontsize=7, loc="lower center")
    plt.show()


show_fit()
widgets.interactive(show_fit, threshold_um=(3.0, 100.0, 1.0), probability=(0.5, 0.999, 0.001),
                    model=["line", "poly2", "poly4", "poly6", "circle", "ellipse"],
                    family=["parting", "edge"])
