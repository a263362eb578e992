"""Enumerated topologies: the counts, validity, canonical form, no duplicates, no gaps."""

from itertools import combinations

import numpy as np
import pytest

from linkage_micp.enumeration import (decode, encode, enumerate_topologies, irredundant_up_to, redundant,
                                      rigid_extensions, search_topologies, topologies_up_to, write_table)
from linkage_micp.errors import OptionsError
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import Linkage
from linkage_micp.topology import Topology, are_isomorphic, canonical_form, random_topology, validate_topology


@pytest.mark.parametrize(("n_nodes", "count"), [(3, 1), (4, 2), (5, 8), (6, 39)])
def test_counts(n_nodes, count):
    assert len(enumerate_topologies(n_nodes)) == count


@pytest.mark.parametrize("n_nodes", [3, 4, 5, 6])
def test_every_topology_is_valid_and_canonical(n_nodes):
    for t in enumerate_topologies(n_nodes):
        assert t.size == n_nodes
        assert validate_topology(t) == []
        assert canonical_form(t) == t
        assert t.kinds[0] == "motor" and t.end_effector == n_nodes - 1 and t.kinds[-1] == "movable"


@pytest.mark.parametrize("n_nodes", [5, 6])
def test_no_two_are_isomorphic(n_nodes):
    """networkx VF2 (kinds and the end-effector mark matched) finds no duplicate pair."""
    for a, b in combinations(enumerate_topologies(n_nodes), 2):
        assert not are_isomorphic(a, b)


def test_random_valid_topologies_are_all_listed():
    listed = set(enumerate_topologies(6))
    rng = np.random.default_rng(0)
    for _ in range(200):
        assert canonical_form(random_topology(6, rng)) in listed


def test_four_node_topologies_are_coupler_point_and_rocker_point():
    parents = sorted(t.parents for t in enumerate_topologies(4))
    assert parents == [(None, None, (0, 1), (0, 2)), (None, None, (0, 1), (1, 2))]


def test_up_to_concatenates_smallest_first():
    up_to = topologies_up_to(5)
    assert up_to == enumerate_topologies(3) + enumerate_topologies(4) + enumerate_topologies(5)
    assert [t.size for t in up_to] == sorted(t.size for t in up_to)


def test_results_are_cached_but_callers_get_their_own_list():
    first = enumerate_topologies(5)
    first.clear()
    assert len(enumerate_topologies(5)) == 8


@pytest.mark.parametrize("bad", [2, 9, 4.5, True])
def test_bad_sizes_raise(bad):
    with pytest.raises(OptionsError, match="n_nodes"):
        enumerate_topologies(bad)
    with pytest.raises(OptionsError, match="n_nodes"):
        topologies_up_to(bad)


@pytest.mark.parametrize(("n_nodes", "count"), [(4, 0), (5, 4), (6, 18), (7, 120)])
def test_redundant_counts(n_nodes, count):
    assert sum(map(redundant, enumerate_topologies(n_nodes))) == count
    assert irredundant_up_to(n_nodes) == [t for t in topologies_up_to(n_nodes) if not redundant(t)]


def test_a_redundant_node_left_out_moves_no_other_node():
    """Node 3 is a rigid point of the coupler (0, 2) and the end effector hangs on (2, 3), a point
    of the same coupler: hung on (0, 2) directly it traces the same path, node 3 left out."""
    kinds = ("motor", "fixed", "movable", "movable", "movable")
    topology = Topology(kinds, (None, None, (0, 1), (0, 2), (2, 3)), 4)
    reduced = Topology(kinds[:4], (None, None, (0, 1), (0, 2)), 3)
    assert redundant(topology) and not redundant(reduced)
    assert rigid_extensions(topology) == {3: 2, 4: 2}
    pose = np.array([[0.3, 0.0], [1.2, -0.4], [1.0, 0.6], [0.9, 1.3], [1.6, 1.1]])
    full = Linkage.from_pose([0.0, 0.0], 1, pose, topology.kinds, topology.parents, end_effector=4)
    small = Linkage.from_pose([0.0, 0.0], 1, pose[[0, 1, 2, 4]], reduced.kinds, reduced.parents, end_effector=3)
    np.testing.assert_allclose(simulate(full, 90).end_effector_path, simulate(small, 90).end_effector_path,
                               atol=1e-9)


@pytest.mark.parametrize("n_nodes", [3, 4, 5, 6, 7, pytest.param(8, marks=pytest.mark.slow)])
def test_the_shipped_table_is_the_search_in_its_order(n_nodes):
    assert tuple(enumerate_topologies(n_nodes)) == search_topologies(n_nodes)


def test_encode_and_decode_are_inverse_and_write_table_writes_every_size(tmp_path, monkeypatch):
    for t in topologies_up_to(6):
        assert decode(encode(t)) == t
    assert encode(enumerate_topologies(4)[0]) == "M F 01 02"
    with pytest.raises(OptionsError, match="last node"):
        encode(Topology(("motor", "fixed", "movable", "movable"), (None, None, (0, 1), (0, 2)), 2))
    import linkage_micp.enumeration as enumeration
    monkeypatch.setattr(enumeration, "search_topologies", lambda k: tuple(enumerate_topologies(min(k, 5))))
    import json
    written = json.loads(write_table(tmp_path / "t.json").read_text())["topologies"]
    assert sorted(written, key=int) == [str(k) for k in range(3, 9)]
    assert written["4"] == ["M F 01 02", "M F 01 12"]
