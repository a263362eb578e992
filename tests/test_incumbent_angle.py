"""A minimum transmission angle in the incumbent engine: far pivots (``ANGLE_BOX``) are reached.

The instance is a four-bar whose rocker hangs from a pivot 40 crank radii away (transmission
angle 63 degrees over the cycle): the answer a plain multi-start fit without a box finds, and one
the default box of 5 excludes. Budgets are counted in work (starts fitted), never in seconds.
"""

import math

import numpy as np

from linkage_micp.enumeration import topologies_up_to
from linkage_micp.incumbent import find_incumbents
from linkage_micp.incumbent.fit import ANGLE_BOX
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.linkage import Linkage
from linkage_micp.synthesis import REFINE_MARGIN, synthesize
from linkage_micp.target import normalize
from linkage_micp.verify import verify

T = 12
ANGLE = math.radians(30.0)


def far_pivot_four_bar() -> Linkage:
    """Crank of radius 0.3 about the origin, rocker pivot at (0, 40), coupler point (0.6, 0.5)."""
    topology = topologies_up_to(4)[1]
    pose = [[0.3, 0.0], [0.0, 40.0], [1.0, 0.0], [0.6, 0.5]]
    return Linkage.from_pose((0.0, 0.0), 1, pose, topology.kinds, topology.parents,
                             end_effector=topology.end_effector)


def best_under_angle(box: float) -> tuple[float, float]:
    """rms_rel and dense-cycle ``|sin|`` of the engine's best candidate at 30 degrees (96 starts)."""
    unit, _ = normalize(simulate(far_pivot_four_bar(), T).end_effector_path)
    found = find_incumbents(unit, 4, time_budget=1e6, seed=0, work=96, required_sin=math.sin(ANGLE),
                            min_sin=math.sin(ANGLE + REFINE_MARGIN), substeps=3, box=box)
    return found[0].rms_rel, found[0].min_sin_angle


def test_hidden_linkage_clears_the_angle_far_outside_the_default_box():
    linkage = far_pivot_four_bar()
    target = simulate(linkage, T).end_effector_path
    _, norm = normalize(target)
    error = trajectory_error(norm.linkage_to_unit(linkage), normalize(target)[0])
    assert error.rms_rel < 1e-12 and error.min_sin_angle > math.sin(math.radians(60.0))
    assert np.max(np.abs(norm.linkage_to_unit(linkage).nodes[1].position)) > 5.0


def test_engine_meets_the_angle_and_recovers_the_far_pivot_answer():
    rms_rel, min_sin = best_under_angle(ANGLE_BOX)
    assert min_sin >= math.sin(ANGLE)
    assert rms_rel < 1e-9


def test_default_box_misses_the_far_pivot_answer():
    rms_rel, _ = best_under_angle(5.0)
    assert rms_rel > 1e-4


def test_pipeline_under_an_angle_returns_the_far_pivot_answer_verified():
    linkage = far_pivot_four_bar()
    target = 7.0 * simulate(linkage, T).end_effector_path + (3.0, -2.0)
    result = synthesize(target, max_nodes=4, min_transmission_angle=ANGLE, time_limit=1e6, micp=False,
                        incumbent_work=96)
    verdict = verify(result.linkage, target, min_transmission_angle=ANGLE)
    assert verdict.valid and verdict.error.rms_rel < 1e-6
