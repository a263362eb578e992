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
# # Reading a certificate
#
# Besides a verified linkage, `synthesize` reports what it proved: a **lower bound** on the
# objective over a stated class of linkages (from the class bounds of the small linkages and from
# the MICP), and the **gap** between that bound and the
# verified answer. This page shows how to read them, and what they do and do not say.
#
# With `LINKAGE_MICP_TUTORIAL_QUICK=1` (the tests set it) the time limits are shorter.

# %%
import os
import tempfile

QUICK = os.environ.get("LINKAGE_MICP_TUTORIAL_QUICK") == "1"
TIME_LIMIT = 30 if QUICK else 60  # seconds per synthesis (an exact fit stops much sooner)
os.chdir(tempfile.mkdtemp(prefix="linkage-tutorial-"))  # the files written below go to a scratch folder
print("time limit:", TIME_LIMIT, "s")

# %% [markdown]
# ## A proof of optimality
#
# Ten samples of a four-bar's coupler curve, in millimetres. The incumbent engine fits it
# exactly; the class bounds then prove that nothing with fewer nodes does better, and the MICP
# is not needed.

# %%
import textwrap

import linkage_micp as lm

target = lm.simulate(lm.four_bar().transformed(40.0, (1200.0, -300.0)), 10).end_effector_path
result = lm.synthesize(target, max_nodes=4, time_limit=TIME_LIMIT)
print("verified objective:", result.best.objective)
print("bound:             ", result.bound)
print("gap:               ", result.gap)
print("MICP:              ", result.micp_skipped)
assert result.gap <= 1e-6

# %% [markdown]
# Both numbers are in the MICP's own terms: `sum_sq` in normalized units (the target's bounding
# box centred, larger side 1) plus `w` per node (`w = 1e-4` by default). The verified answer has
# an error of about zero and four nodes, so its objective is `4w`. The bound says **every**
# linkage of the class scores at least `4w`: a linkage of four nodes or more pays `4w` in nodes
# alone, and every three-node linkage (its end effector on a rod from a fixed pivot, so on a
# circle) misses the curve by a squared error of at least `w`, proven by a branch-and-bound over
# the circles (`linkage_micp.bounds.class_bound`; its record is `result.class_bound`). Only the error that matters is
# proven: the search stops once every circle misses by `w`. `bound_statement` spells out the class:

# %%
print(textwrap.fill(result.bound_statement, 100))

# %% [markdown]
# ## The MICP's own proof
#
# The MICP proves the same by itself. `exact_rms_rel=0` has the search go on after an exact
# answer, and `class_boxes=0` leaves the class bounds out:

# %%
by_micp = lm.synthesize(target, max_nodes=4, time_limit=TIME_LIMIT, exact_rms_rel=0.0, class_boxes=0)
print("MICP bound:", by_micp.bound, "| gap:", by_micp.gap)
print(textwrap.fill(by_micp.bound_statement, 100))

# %% [markdown]
# Read it clause by clause:
#
# - **at most K nodes**, positions in the box `|x|, |y| <= B` (normalized), rods at least
#   `Lmin`: the search space;
# - **angles between ... deg at every movable node at all T samples**: the SO(2) sectors keep
#   the relaxation away from singular poses; the bound covers linkages whose joint angles stay
#   in that range at the samples, not linkages that pass closer to a dead point;
# - **every rod's length constant to within ...**: the relaxation lets rods stretch that much
#   between samples, so it contains every true linkage of the class;
# - **the target's proven best circle fit**: the anchor cuts, a fact proved separately (an end
#   effector hung from a fixed node moves on a circle);
# - **a bound of the relaxation, so also of the exact problem over that class**.
#
# The MICP rounds behind it, each one branch-and-bound run:

# %%
for r in by_micp.rounds:
    print(f"round {r.round}: {r.status}, objective {r.objective}, bound {r.bound}, gap {r.gap:.3g}, "
          f"{r.nodes} B&B nodes, start accepted: {r.start_accepted}")

# %% [markdown]
# ## What the anchor cuts add
#
# Without the anchor cuts (`anchor_cuts="none"`, the relaxation as the paper has it), rods may
# shrink between samples in the relaxation, and a three-node "mechanism" then fits any curve at
# error zero: the bound can only say `3w`, i.e. it no longer rules out three nodes, and the
# search runs until its time is up without closing the gap.

# %%
plain = lm.synthesize(target, max_nodes=4, time_limit=TIME_LIMIT / 2, exact_rms_rel=0.0, class_boxes=0,
                      micp_options={"anchor_cuts": "none"})
print("bound with anchor cuts:   ", by_micp.bound)
print("bound without anchor cuts:", plain.bound, "| gap", round(plain.gap, 3))

# %% [markdown]
# ## A certificate with a gap
#
# A measured curve is not traced exactly by any linkage. Here: the same four-bar's curve with
# half a millimetre of noise, 60 seconds in all: 3 seconds for the incumbent engine, then the class bounds of
# the three- and four-node linkages (within half of what is left, `class_boxes` boxes each) and
# the rest for the MICP (the pipeline keeps about 10 seconds in reserve for refining and
# verifying the MICP's answers). `result.bound` is the larger of the two proofs.

# %%
import numpy as np

rng = np.random.default_rng(7)
noisy = target + rng.normal(0.0, 0.5, target.shape)
short = lm.synthesize(noisy, max_nodes=4, time_limit=60, incumbent_time=3.0)  # 60 s even when quick: the MICP needs its share
for r in short.rounds:
    print(f"round {r.round}: {r.status}, objective {r.objective}, bound {r.bound}, {r.wall_time:.1f} s")
print("verified objective:", short.best.objective, "| bound:", short.bound, "| gap:", round(short.gap, 3))
print(textwrap.fill(short.certificate.class_statement, 100))

# %% [markdown]
# The gap between the verified objective and the bound has two possible sources, and the
# rounds' statuses say which:
#
# - a round stopped by its time limit (`time_limit`) had not finished its search: a longer run
#   can raise the bound;
# - a round that ended `optimal` found the relaxation's optimum: the gap left is the
#   relaxation's own, whose rods may stretch by the stated tolerance between samples (half a
#   millimetre of noise is about what a 0.5 % stretch of rods 100 to 150 mm long absorbs).
#
# The MICP's part of `result.bound` is the first round's bound. Later rounds of the verify-and-cut loop search the
# class less the topologies returned or cut before them, so they cannot raise it; their bounds
# are lower bounds for every other topology.
#
# The verified linkage is real whatever the gap: it was re-simulated over the dense cycle. The
# gap says how much better a linkage of the class *might* be: the best one scores at least the
# bound, and at most the verified objective. Wall time only stops the search; a longer run can
# only raise the bound and lower the objective.
#
# The history of the first round, `(time, objective, bound)` per improvement of either, shows
# where the time went:

# %%
from IPython.display import Image
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

first = short.rounds[0]
history = np.array([[t, np.nan if o is None else o, np.nan if b is None else b] for t, o, b in first.history])
fig = Figure(figsize=(6.5, 3.2), layout="constrained")
FigureCanvasAgg(fig)
ax = fig.add_subplot()
ax.step(history[:, 0], history[:, 1], where="post", color="#1f6fb2", label="objective of the incumbent")
ax.step(history[:, 0], history[:, 2], where="post", color="#c0392b", label="bound")
ax.set_xlabel("seconds in the solver")
ax.set_yscale("log")
ax.set_ylabel("objective (normalized)")
ax.legend(fontsize=8)
fig.savefig("bounds.png", dpi=110)
Image(filename="bounds.png")

# %% [markdown]
# All of this is in `report.json` when the result is saved (`result.save(folder)`), and in
# `result.to_dict()`:

# %%
report = short.to_dict()
print({key: report[key] for key in ("ok", "best_objective", "bound", "gap")})
print(len(report["micp_rounds"]), "MICP round(s),", len(report["candidates"]), "candidates")
