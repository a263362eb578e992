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
# # Several answers
#
# Designers want to choose. `synthesize(..., solutions=k)` returns up to `k` verified linkages
# of distinct topologies (isomorphic topologies counted once), best first by the exact
# objective: the error (`sum_sq` in normalized units) plus `w` per node.
#
# With `LINKAGE_MICP_TUTORIAL_QUICK=1` (the tests set it) the time limit is shorter.

# %%
import os
import tempfile

QUICK = os.environ.get("LINKAGE_MICP_TUTORIAL_QUICK") == "1"
TIME_LIMIT = 12 if QUICK else 20  # seconds for the synthesis
os.chdir(tempfile.mkdtemp(prefix="linkage-tutorial-"))  # the files written below go to a scratch folder
print("time limit:", TIME_LIMIT, "s")

# %% [markdown]
# The target is the bundled demo curve: ten samples, in millimetres, of a five-node linkage's
# coupler curve.

# %%
from importlib.resources import files

import linkage_micp as lm

target = lm.load_target(files("linkage_micp") / "data" / "demo_target.csv")
print(target.shape, "| box", target.min(axis=0).round(1), "to", target.max(axis=0).round(1))

# %% [markdown]
# Three answers of up to five nodes, from the incumbent engine alone (`micp=False`): it fits
# every canonical topology and keeps going after the first exact fit, refining every
# alternative. With the MICP on (the default), every further round cuts the topologies already
# returned (no-good cuts, `linkage_micp.cuts`) and searches for the best remaining one; at five
# nodes that takes longer (building this target's five-node MICP alone took 12 s when this page
# was written).

# %%
several = lm.synthesize(target, max_nodes=5, micp=False, time_limit=TIME_LIMIT, solutions=3)
print(several.summary())

# %% [markdown]
# Each answer is a candidate report: the linkage, its verification and its objective, and
# which engine produced it.

# %%
import math

for rank, answer in enumerate(several.solutions, 1):
    print(f"#{rank}: {answer.nodes} nodes, rms_rel {answer.verification.error.rms_rel:.2e}, "
          f"transmission angle >= {math.degrees(answer.verification.transmission_angle):.1f} deg, from {answer.source}")

topologies = {lm.canonical_form(lm.Topology.of(a.linkage)) for a in several.solutions}
assert len(topologies) == len(several.solutions) >= 2

# %% [markdown]
# Side by side: `draw_linkage` draws on any matplotlib axes.

# %%
from IPython.display import Image
from matplotlib.figure import Figure

fig = Figure(figsize=(4.6 * len(several.solutions), 5.4), layout="constrained")
for rank, (ax, answer) in enumerate(zip(fig.subplots(1, len(several.solutions)), several.solutions), 1):
    lm.draw_linkage(answer.linkage, ax=ax, target=target,
                    title=f"#{rank}: {answer.nodes} nodes, rms_rel {answer.verification.error.rms_rel:.1e}")
fig.savefig("answers.png", dpi=100)
Image(filename="answers.png")

# %% [markdown]
# `several.save("out")` writes each answer to its own folder, `out/1/`, `out/2/`, ... (linkage,
# verification, figure, animation), with the report of the whole run at the top; on the command
# line: `linkage-micp synth target.csv --max-nodes 5 --solutions 3 --out out/`.
