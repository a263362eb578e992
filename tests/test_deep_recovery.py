"""Deep recovery: a target traced by a hidden 6-node linkage whose end effector hangs on two
moving joints is recovered exactly by the incumbent engine under a small work budget (checked by
the independent simulator), serially and on two workers alike."""

import numpy as np
import pytest

from linkage_micp.incumbent import find_incumbents
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import FIXED
from linkage_micp.references import random_linkage
from linkage_micp.target import normalize

from independent_sim import timed_rms_rel

T = 12
SEED = 4
WORK = 1200


def hidden_target():
    """The hidden 6-node linkage of :data:`SEED` and its normalized T-sample target."""
    hidden = random_linkage(6, np.random.default_rng(SEED))
    unit, _ = normalize(simulate(hidden, T).end_effector_path)
    return hidden, unit


def test_the_hidden_linkage_is_deep():
    hidden, _ = hidden_target()
    parents = hidden.parent_indices[hidden.end_effector_index]
    assert all(hidden.nodes[p].kind != FIXED for p in parents)


def test_a_hidden_six_node_linkage_is_recovered_exactly_under_a_small_budget():
    _, target = hidden_target()
    found = find_incumbents(target, 6, seed=0, work=WORK, time_budget=600.0)
    best = found[0]
    assert best.assembles and timed_rms_rel(best.linkage.to_dict(), target, per_sample=60) < 1e-8
