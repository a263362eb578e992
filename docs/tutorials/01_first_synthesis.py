# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # First synthesis
#
# From a target curve to a verified linkage: write the curve as a CSV, run `synthesize`, read
# what it found, check it independently, draw it and save it. Every output on this page was
# produced by the code above it when the site was built.
#
# The tests run this notebook too, with `LINKAGE_MICP_TUTORIAL_QUICK=1` set: that only
# shortens the time limits, as the next cell shows.

# %%
import os
import tempfile

QUICK = os.environ.get("LINKAGE_MICP_TUTORIAL_QUICK") == "1"
TIME_LIMIT = 15 if QUICK else 40  # seconds for the whole synthesis
os.chdir(tempfile.mkdtemp(prefix="linkage-tutorial-"))  # the files written below go to a scratch folder
print("time limit:", TIME_LIMIT, "s")

# %% [markdown]
# ## The target
#
# A target is `T` points in your units: row `d` is where the end effector should be at crank
# angle `2*pi*d/T` over one turn of the motor. Here it is a coupler curve measured on a
# prototype four-bar, in millimetres, with half a millimetre of measurement noise (seeded, so
# the page is the same at every build).

# %%
import numpy as np

import linkage_micp as lm

prototype = lm.four_bar().transformed(40.0, (1200.0, -300.0))  # 40 mm per unit, far from the origin
rng = np.random.default_rng(7)
measured = lm.simulate(prototype, 12).end_effector_path + rng.normal(0.0, 0.5, (12, 2))
lm.save_target("target.csv", measured)
print(open("target.csv").read())

# %% [markdown]
# `load_target` reads the CSV back (header `x,y`) and checks it: finite, at least three rows,
# not all on one point.

# %%
target = lm.load_target("target.csv")
target.shape

# %% [markdown]
# ## Synthesize
#
# `max_nodes` bounds the nodes (motor + fixed + movable; a four-bar with a coupler point has 4).
# The pipeline fits every topology up to that size (the incumbent engine), then the MICP tries to
# prove that answer best or find a better topology, and every candidate is re-simulated over
# the dense cycle before it is returned.

# %%
result = lm.synthesize(target, max_nodes=4, time_limit=TIME_LIMIT)
print(result.summary())

# %% [markdown]
# `result.ok` is True only for a linkage that assembles over the whole cycle and keeps every
# transmission angle at least 5 degrees. Its error is measured by re-simulation, in the units of
# the target: `rms_rel` divides the RMS error by the larger side of the target's bounding box.

# %%
assert result.ok
error = result.verification.error
print(f"RMS error {error.rms:.3f} mm = {100 * error.rms_rel:.2f} % of the curve's size")

# %% [markdown]
# ## The linkage
#
# The answer is a `Linkage`: the motor (crank centre, radius, phase) and nodes listed so that
# each movable node comes after its two parents. Its JSON form is the interchange format
# `linkage-micp/1`.

# %%
linkage = result.linkage
doc = linkage.to_dict()  # linkage.to_json() and linkage.save(path) write the same document
print(doc["format"], "| end effector:", doc["end_effector"])
print("motor:", doc["motor"])
for node in doc["nodes"]:
    print(node)

# %% [markdown]
# Nothing has to be taken on trust: simulate it yourself and compare with the target.

# %%
again = lm.trajectory_error(linkage, target)
check = lm.verify(linkage, target)
print("assembles:", again.assembles, "| rms", round(again.rms, 3), "mm | valid:", check.valid)

# %% [markdown]
# ## Draw and save
#
# `save_figure` draws the mechanism at crank angle 0, its path over one cycle and each target
# point joined to where the end effector is at that point's time.

# %%
from IPython.display import Image

Image(filename=lm.save_figure(linkage, "first.png", target=target, title="first synthesis"))

# %% [markdown]
# `result.save` writes the linkage, a JSON report (the summary's numbers, the MICP rounds and
# every candidate), the figure and an animation of one cycle.

# %%
for kind, path in result.save("first").items():
    print(f"{kind:>10}: {path}")
