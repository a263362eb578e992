"""Reference mechanisms: full-cycle assembly, rigid rods, a closed-form four-bar, valid topology."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from linkage_micp.errors import OptionsError
from linkage_micp.extract import set_start
from linkage_micp.incumbent import find_incumbents, fit_topology
from linkage_micp.kinematics import crank_angles, simulate, trajectory_error
from linkage_micp.linkage import Linkage
from linkage_micp.model import MICPOptions, build_model
from linkage_micp.references import (JANSEN_HOLY_NUMBERS, compact_five_node, four_bar, jansen, random_linkage,
                                     random_paths, watt_six_bar)
from linkage_micp.target import normalize
from linkage_micp.topology import Topology, validate_topology
from linkage_micp.verify import verify

REFERENCES = {"four_bar": four_bar, "jansen": jansen, "watt_six_bar": watt_six_bar}


def assert_rods_rigid(linkage: Linkage, steps: int, rtol: float = 1e-9) -> None:
    """Every rod, and the crank, keeps its length at every simulated angle."""
    sim = simulate(linkage, steps)
    assert sim.assembles, sim.failure
    pos = sim.positions
    for parent, child in linkage.rods:
        node = linkage.nodes[child]
        length = node.lengths[node.parents.index(linkage.nodes[parent].id)]
        measured = np.linalg.norm(pos[:, child] - pos[:, parent], axis=1)
        np.testing.assert_allclose(measured, length, rtol=rtol, err_msg=f"rod {parent}->{child}")
    crank = np.linalg.norm(pos[:, linkage.motor_index] - np.asarray(linkage.motor.center), axis=1)
    np.testing.assert_allclose(crank, linkage.motor.radius, rtol=rtol)


@pytest.mark.parametrize("name", REFERENCES)
def test_reference_assembles_over_the_full_cycle_with_rigid_rods(name):
    linkage = REFERENCES[name]()
    dense = simulate(linkage, 3600)
    assert dense.assembles, dense.failure
    assert dense.min_sin_angle > 0.1
    assert_rods_rigid(linkage, 1000)


@pytest.mark.parametrize("name, size", [("four_bar", 4), ("jansen", 7), ("watt_six_bar", 7)])
def test_reference_topology_is_valid(name, size):
    linkage = REFERENCES[name]()
    assert len(linkage.nodes) == size
    assert validate_topology(linkage) == []


def test_four_bar_is_a_grashof_crank_rocker():
    linkage = four_bar()
    rocker = linkage.node("rocker")
    ground = np.hypot(*(np.subtract(linkage.node("ground").position, linkage.motor.center)))
    links = sorted([linkage.motor.radius, ground, *rocker.lengths])
    assert links[0] + links[3] <= links[1] + links[2]
    assert links[0] == linkage.motor.radius


def test_four_bar_matches_freudenstein_closed_form():
    """Rocker angle from Freudenstein's equation, coupler point by rotating the coupler link."""
    linkage = four_bar()
    t = crank_angles(1000)
    sim = simulate(linkage, t)
    a, d = 1.0, 4.0              # crank, ground (pivots at (0, 0) and (d, 0))
    b, c = 3.5, 3.0              # coupler, rocker
    k1, k2, k3 = d / a, d / c, (a * a - b * b + c * c + d * d) / (2 * a * c)
    A = np.cos(t) - k1 - k2 * np.cos(t) + k3
    B = -2.0 * np.sin(t)
    C = k1 - (k2 + 1.0) * np.cos(t) + k3
    theta4 = 2.0 * np.arctan2(-B - np.sqrt(B * B - 4 * A * C), 2 * A)   # open branch: rocker pin above
    pin = np.stack([d + c * np.cos(theta4), c * np.sin(theta4)], axis=1)
    crank = np.stack([a * np.cos(t), a * np.sin(t)], axis=1)
    np.testing.assert_allclose(sim.path("rocker"), pin, rtol=0, atol=1e-9)

    e, f = 2.5, 2.0              # coupler point: e from the crank pin, f from the rocker pin
    alpha = math.acos((e * e + b * b - f * f) / (2 * e * b))      # left of crank pin -> rocker pin
    u = (pin - crank) / b
    rotated = np.stack([u[:, 0] * math.cos(alpha) - u[:, 1] * math.sin(alpha),
                        u[:, 0] * math.sin(alpha) + u[:, 1] * math.cos(alpha)], axis=1)
    np.testing.assert_allclose(sim.end_effector_path, crank + e * rotated, rtol=0, atol=1e-9)


def test_jansen_uses_the_holy_numbers_and_walks_flat():
    linkage = jansen()
    n = JANSEN_HOLY_NUMBERS
    assert linkage.motor.radius == n["m"] and linkage.node("pivot").position == (-n["a"], -n["l"])
    lengths = sorted(v for node in linkage.nodes if node.lengths for v in node.lengths)
    assert lengths == sorted(v for key, v in n.items() if key not in "alm")
    foot = simulate(linkage, 3600).end_effector_path
    stance = foot[np.argsort(foot[:, 1])[:1200]]        # the lowest third of the cycle
    assert np.ptp(stance[:, 1]) < 0.5                   # nearly straight ground contact ...
    assert np.ptp(stance[:, 0]) > 40                    # ... over a long stride
    assert np.ptp(foot[:, 1]) > 20                      # and a real lift in the swing phase


def test_watt_six_bar_has_two_loops_of_a_four_bar():
    linkage = watt_six_bar()
    kinds = [node.kind for node in linkage.nodes]
    assert kinds.count("fixed") == 2 and kinds.count("movable") == 4
    assert linkage.node("arm").parents == ("rocker", "ground")
    path = simulate(linkage, 720).end_effector_path
    assert np.ptp(path, axis=0).max() > 1.0


@settings(max_examples=40, deadline=None)
@given(n=st.integers(4, 8), seed=st.integers(0, 2**32 - 1))
def test_random_linkages_are_valid_assemble_and_keep_their_rods(n, seed):
    linkage = random_linkage(n, np.random.default_rng(seed))
    assert len(linkage.nodes) == n
    assert validate_topology(linkage) == []
    cycle = simulate(linkage, 720)
    assert cycle.assembles and cycle.min_sin_angle >= 0.1
    assert_rods_rigid(linkage, 720)
    assert_rods_rigid(linkage, 1000)


def test_random_linkage_is_reproducible_from_its_seed():
    first = random_linkage(6, np.random.default_rng(7))
    assert first == random_linkage(6, np.random.default_rng(7))
    assert first != random_linkage(6, np.random.default_rng(8))


def test_random_linkage_honours_a_stricter_margin():
    linkage = random_linkage(5, np.random.default_rng(3), min_sin=0.4)
    assert simulate(linkage, 720).min_sin_angle >= 0.4


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), batch=st.sampled_from([1, 3, 8]), direction=st.booleans())
def test_random_paths_in_bulk_are_linkages_that_keep_their_margins(seed, batch, direction):
    """Every linkage ``random_paths`` places is the linkage its pose at angle 0 describes: its
    simulation retraces the drawn paths, with the wanted margin and rod length."""
    rng = np.random.default_rng(seed)
    topology = Topology.of(jansen())
    angles = crank_angles(36)
    drawn = random_paths(topology, angles, 16, rng, min_sin=0.1, tries=8, batch=batch, min_rod=0.05,
                         random_direction=direction)
    assert drawn.paths.shape == (16, topology.size, 36, 2)
    assert set(np.unique(drawn.direction)) <= ({-1, 1} if direction else {1})
    for row in np.flatnonzero(~np.isnan(drawn.paths).any(axis=(1, 2, 3))):
        linkage = Linkage.from_pose(drawn.centre[row], int(drawn.direction[row]), drawn.paths[row, :, 0],
                                    topology.kinds, topology.parents, end_effector=topology.end_effector)
        assert linkage.motor.radius == pytest.approx(drawn.radius[row])
        sim = simulate(linkage, angles)
        np.testing.assert_allclose(sim.positions, drawn.paths[row].transpose(1, 0, 2), atol=1e-9)
        assert sim.min_sin_angle >= 0.1
        assert min(min(n.lengths) for n in linkage.nodes if n.lengths) >= 0.05


def test_the_incumbent_starts_keep_their_own_crank_radii_and_direction():
    """The incumbent engine draws from the same generator with its wider crank radii, turning +1."""
    from linkage_micp.incumbent.starts import START_RADIUS, random_linkages

    topology = Topology.of(four_bar())
    centre, paths = random_linkages(topology, 12, 256, np.random.default_rng(4), min_sin=0.2)
    radius = np.hypot(*(paths[:, 0, 0] - centre).T)
    assert START_RADIUS[0] <= radius.min() and radius.max() <= START_RADIUS[1]
    assert radius.min() < 0.15 and radius.max() > 0.5              # wider than random_linkage's [0.15, 0.5]
    turn = np.angle((paths[:, 0, 1, 0] - centre[:, 0]) + 1j * (paths[:, 0, 1, 1] - centre[:, 1]))
    start = np.angle((paths[:, 0, 0, 0] - centre[:, 0]) + 1j * (paths[:, 0, 0, 1] - centre[:, 1]))
    np.testing.assert_allclose(np.mod(turn - start, 2 * np.pi), 2 * np.pi / 12)
    placed = ~np.isnan(paths).any(axis=(1, 2, 3))
    assert placed.sum() > 128


@pytest.mark.parametrize("kwargs, match", [
    ({"n_nodes": 3}, "from 4 to 8"),
    ({"n_nodes": 9}, "from 4 to 8"),
    ({"n_nodes": 5, "min_sin": 1.5}, "min_sin"),
    ({"n_nodes": 8, "min_sin": 0.999, "max_tries": 2}, "lower min_sin or raise max_tries"),
])
def test_random_linkage_rejects_impossible_requests(kwargs, match):
    with pytest.raises(OptionsError, match=match):
        random_linkage(rng=np.random.default_rng(0), **kwargs)


def test_compact_five_node_is_a_compact_target_no_four_node_linkage_traces():
    linkage = compact_five_node()
    assert len(linkage.nodes) == 5 and validate_topology(linkage) == []
    assert_rods_rigid(linkage, 1000)
    target = simulate(linkage, 10).end_effector_path
    assert verify(linkage, target, min_transmission_angle=math.radians(15)).valid
    assert set_start(build_model(target, MICPOptions(max_nodes=5)), linkage)   # box, sectors, lengths
    unit, _ = normalize(target)
    fewer = find_incumbents(unit, 4, rounds=1, seed=0)
    assert {c.topology.size for c in fewer} == {3, 4}
    assert min(c.rms_rel for c in fewer) > 1e-2
    own = fit_topology(Topology.of(linkage), unit, n_starts=8, rng=np.random.default_rng(0))
    assert trajectory_error(own[0].linkage, unit).rms_rel < 1e-3   # its own topology fits (find_incumbents: 5e-16)
