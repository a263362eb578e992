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
# # A block of your own
#
# The MICP is a plain Pyomo `ConcreteModel` built from the library's blocks, so a design rule
# the library does not have can be added as your own constraint, or as a reusable block written
# the way the library writes its own. Here: *every fixed pivot sits on the horizontal rail
# through the crank centre*, a common rule when the frame is a single bar.
#
# With `LINKAGE_MICP_TUTORIAL_QUICK=1` (the tests set it) the time limit is shorter.

# %%
import os

QUICK = os.environ.get("LINKAGE_MICP_TUTORIAL_QUICK") == "1"
TIME_LIMIT = 20 if QUICK else 60  # seconds for the solver
print("time limit:", TIME_LIMIT, "s")

# %% [markdown]
# ## The model
#
# `build_model` normalizes the target (bounding box centred at the origin, larger side 1) and
# assembles the MICP for at most `max_nodes` nodes. Six samples of a four-bar's coupler curve
# keep it small.

# %%
import linkage_micp as lm
from linkage_micp.model import MICPOptions, build_model, model_statistics

target = lm.simulate(lm.four_bar(), 6).end_effector_path
model = build_model(target, MICPOptions(max_nodes=4, box=2.5))
print(model_statistics(model))

# %% [markdown]
# The variables a rule needs are on one block, `model.mechanism` (see the
# [architecture](../architecture.md) page and `linkage_micp.blocks.mechanism`):
#
# - `model.mechanism.N[i, d, a]`: position of node `i` at sample `d`, axis `a` (0: x, 1: y);
# - `model.mechanism.F[i]`: 1 when node `i` is a fixed pivot (and `model.mechanism.U[i]` when it
#   is used);
# - `model.mechanism.c[a]`: the crank centre; `model.mechanism.r` and `.L[rod]`: the crank radius
#   and the rod lengths.
#
# The refinement model (`linkage_micp.refine.build_refine_model`) declares the same block under
# the same names, with the topology fixed, so a rule written against `model.mechanism` holds in
# both. All in normalized units (`model.mechanism.box` is `B`). A rule that should hold only for fixed nodes uses the binary as a
# big-M switch: positions lie in `[-B, B]`, so a difference of two is at most `2B`.

# %% [markdown]
# ## The block
#
# A custom block is a `BlockData` subclass declared with `declare_custom_block`; its `build`
# method creates the components. The constraint rule lives at module level, not in a closure,
# so the block clones and pickles with its model.

# %%
import pyomo.environ as pyo
from pyomo.core.base.block import BlockData, declare_custom_block


def _on_rail(block, i, sign):
    """|y_i - c_y| <= tol when node i is fixed (F_i = 1); relaxed by 2B otherwise."""
    mech = block.model().mechanism
    slack = 2 * mech.box * (1 - mech.F[i])
    return sign * (mech.N[i, 0, 1] - mech.c[1]) <= block.tol + slack


@declare_custom_block(name="GroundRail", rule="build")
class GroundRailData(BlockData):
    """Every fixed pivot within ``tol`` (normalized units) of the crank centre's height."""

    def build(self, *args, tol):
        self.tol = pyo.Param(initialize=tol, mutable=True)
        self.rail = pyo.Constraint(list(self.model().mechanism.nodes), [-1, 1], rule=_on_rail)


model.ground_rail = GroundRail(tol=0.005)
print(len(model.ground_rail.rail), "constraints")

# %% [markdown]
# ## A start, checked against every constraint, yours included
#
# `set_start` writes a known linkage onto the model's variables as a MIP start and says whether
# it satisfies every constraint. The reference four-bar has its ground pivot level with the
# crank centre; the same four-bar with the pivot raised breaks the rail (`constraint_violations`
# names what a start breaks, worst first):

# %%
from linkage_micp.extract import constraint_violations, extract_linkage, set_start

reference = lm.four_bar()
doc = reference.to_dict()
doc["nodes"] = [{**n, "position": [4.0, 0.5]} if n["kind"] == "fixed" else n for n in doc["nodes"]]
raised = lm.Linkage.from_dict(doc)
print("raised pivot is a valid start:", set_start(model, raised))
print("broken:", [(name, round(amount, 4)) for name, amount in constraint_violations(model)][:4])
print("reference is a valid start:", set_start(model, reference))

# %% [markdown]
# ## Solve and read the answer
#
# The last start written (the reference) is the one the solver gets. `solve` runs HiGHS in a
# watched child process and loads the incumbent into the model;
# `extract_linkage` turns it into a `Linkage` in the target's units.

# %%
from linkage_micp.solve import solve

answer = solve(model, solver="highs", time_limit=TIME_LIMIT, warmstart=True)
print(answer.status, "| objective", answer.objective, "| bound", answer.bound, "| gap", answer.gap)

# %%
assert answer.ok
found = extract_linkage(model)
centre_y = found.motor.center[1]
for node in found.nodes:
    if node.kind == "fixed":
        print(node.id, "at height", round(node.position[1], 6), "| crank centre at", round(centre_y, 6))
print("rms_rel", lm.trajectory_error(found, target).rms_rel, "| valid:", lm.verify(found, target).valid)

# %% [markdown]
# With the rule in the model, the bound is a bound over linkages that obey it: `optimal` here
# says no linkage of at most four nodes with its fixed pivots on the rail does better (within
# the relaxation's class, see [reading a certificate](05_reading_a_certificate.py)).
#
# The block is an ordinary Pyomo component: it survives `clone()` with the model.

# %%
copy = model.clone()
print(type(copy.ground_rail).__name__, len(copy.ground_rail.rail), pyo.value(copy.ground_rail.tol))
