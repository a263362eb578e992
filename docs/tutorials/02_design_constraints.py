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
# # Design constraints
#
# A mechanism has to fit where it goes: the motor's shaft is where it is, the pivots must sit on
# the mounting plate, a housing is in the way, rods come in a range of lengths. Each of these is
# a constraint object of `linkage_micp.constraints`, in the target's units. `synthesize` states
# them in the MICP and in the exact refinement, and verification checks them over the dense
# cycle, so a returned linkage never violates one.
#
# With `LINKAGE_MICP_TUTORIAL_QUICK=1` (the tests set it) the time limits are shorter.

# %%
import os
import tempfile

QUICK = os.environ.get("LINKAGE_MICP_TUTORIAL_QUICK") == "1"
TIME_LIMIT = 8 if QUICK else 30  # seconds per synthesis
os.chdir(tempfile.mkdtemp(prefix="linkage-tutorial-"))  # the files written below go to a scratch folder
print("time limit:", TIME_LIMIT, "s")

# %% [markdown]
# The target is the measured coupler curve of [the first tutorial](01_first_synthesis.py): a
# four-bar's curve in millimetres with half a millimetre of noise.

# %%
import numpy as np

import linkage_micp as lm

prototype = lm.four_bar().transformed(40.0, (1200.0, -300.0))
rng = np.random.default_rng(7)
target = lm.simulate(prototype, 12).end_effector_path + rng.normal(0.0, 0.5, (12, 2))

# %% [markdown]
# ## The constraints
#
# - the motor's shaft is at (1200, -300), give or take 5 mm (`FixedCentre`);
# - every node but the end effector, the crank centre and the crank's whole circle stay on the
#   plate (`BoundedRegion`, a convex polygon, vertices counter-clockwise);
# - no node, not even the end effector, enters the housing in the lower right, and the crank's
#   disk stays clear of it (`ForbiddenRegion`);
# - every rod, the crank included, is 30 to 200 mm long (`RodLengthLimits`).
#
# A quarter of the time goes to the incumbent engine, the rest to the MICP (`incumbent_time`).

# %%
from linkage_micp.constraints import BoundedRegion, FixedCentre, ForbiddenRegion, RodLengthLimits

plate = [(1100.0, -400.0), (1400.0, -400.0), (1400.0, -100.0), (1100.0, -100.0)]
housing = [(1250.0, -400.0), (1400.0, -400.0), (1400.0, -330.0), (1250.0, -330.0)]
rules = [
    FixedCentre(1200.0, -300.0, tol=5.0),
    BoundedRegion(plate),
    ForbiddenRegion(housing),
    RodLengthLimits(min_length=30.0, max_length=200.0),
]

result = lm.synthesize(target, max_nodes=4, time_limit=TIME_LIMIT, incumbent_time=TIME_LIMIT / 4,
                        constraints=rules)
print(result.summary())

# %% [markdown]
# Every candidate the pipeline considered was checked against the rules (one that breaks a rule
# is listed as `REJECTED` with the rule it broke). The returned linkage passes them all, over
# the dense cycle (3600 crank angles), which `verify` confirms on its own:

# %%
assert result.ok
check = lm.verify(result.linkage, target, constraints=rules)
print("valid:", check.valid, "| reasons:", check.reasons)
print("crank centre:", np.round(result.linkage.motor.center, 2))

# %% [markdown]
# Drawn with the plate (dashed green) and the housing (red): the axes `draw_linkage` returns are
# ordinary matplotlib axes, so the regions are two patches and wider limits.

# %%
from IPython.display import Image
from matplotlib.patches import Polygon

ax = lm.draw_linkage(result.linkage, target=target, title="on the plate, clear of the housing")
ax.add_patch(Polygon(plate, fill=False, edgecolor="#27ae60", linewidth=1.5, linestyle="--"))
ax.add_patch(Polygon(housing, facecolor="#e74c3c", alpha=0.2, edgecolor="#c0392b"))
ax.set_xlim(1080.0, 1420.0)
ax.set_ylim(-420.0, -80.0)
ax.figure.savefig("constrained.png", dpi=110)
Image(filename="constrained.png")

# %% [markdown]
# ## Counting nodes and rods
#
# `SizeLimits(nodes=..., rods=...)` takes an exact count or a `(low, high)` pair. Rods are the
# crank plus two per movable node. The incumbent engine fits only the topologies it admits and
# the MICP gets `low <= sum_i U_i <= high`. Asking for exactly five nodes on a curve a four-bar
# traces makes the pipeline return a five-node linkage (here with `micp=False`, the incumbent
# engine alone):

# %%
from linkage_micp.constraints import SizeLimits

five = lm.synthesize(target, max_nodes=5, micp=False, time_limit=TIME_LIMIT, constraints=[SizeLimits(nodes=5)])
assert five.ok and len(five.linkage.nodes) == 5
print(five.summary().splitlines()[0])
print([(node.id, node.kind) for node in five.linkage.nodes])

# %% [markdown]
# ## When the rules cannot all hold
#
# When the MICP proves that no linkage of its class meets the rules, `result.infeasible` is
# True and `result.conflict` names constraints that conflict, found by a deletion filter (see
# the [user guide](../user-guide.md#design-constraints)). On the command line the same rules
# are `--fix-center X,Y`, `--region POLYGON.csv`, `--forbid POLYGON.csv`, `--min-rod`,
# `--max-rod`, `--nodes`, `--rods`.
