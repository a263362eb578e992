"""The compiled kernel of the incumbent engine's fits (linkage_micp.incumbent.kernel) against the
numpy kinematics core it compiles: paths, dyad sines and their derivatives on random topologies
of 3 to 8 nodes, timed and free timing, with and without the Jacobian, incl. rows that do not
assemble (NaN in the same places)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from linkage_micp.enumeration import topologies_up_to
from linkage_micp.incumbent.kernel import compiled_topology, kinematics
from linkage_micp.incumbent.starts import orientations, random_linkages
from linkage_micp.kinematics import crank_pin, dyad, dyad_derivative, rod, transmission_sine_derivative
from linkage_micp.linkage import FIXED, MOTOR

ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-12


def _rod(x, i, j):
    """Core rod length of nodes ``i``, ``j`` (``-1``: the centre) and its derivative ``(B, 1, P)``."""
    a, b = 2 + 2 * i, 2 + 2 * j
    length, unit = rod(x[:, a:a + 2], x[:, b:b + 2])
    d = np.zeros_like(x)
    d[:, a:a + 2] += unit
    d[:, b:b + 2] -= unit
    return length[:, None], d[:, None, :]


def _reference(topology, x, direction, orientation, angles, d_angles):
    """Every node's path, the sines, the rods (crank radius, then each movable node's two) and
    their derivatives from the numpy core, node by node."""
    count, size = x.shape
    theta = np.broadcast_to(direction[:, None] * angles, (count, np.shape(angles)[-1]))
    paths, d_paths, sines, d_sines = [], [], [], []
    rods = [_rod(x, topology.kinds.index(MOTOR), -1)]
    with np.errstate(all="ignore"):
        for i, kind in enumerate(topology.kinds):
            col = 2 + 2 * i
            d = np.zeros((*theta.shape, 2, size))
            if kind == MOTOR:
                centre = x[:, None, 0:2]
                path, rotation = crank_pin(centre, x[:, None, col:col + 2] - centre, theta)
                for k in range(2):
                    for j in range(2):
                        d[:, :, k, col + j] = rotation[k][j]
                        d[:, :, k, j] = (k == j) - rotation[k][j]
                if d_angles is not None:
                    arm = path - centre
                    d_theta = direction[:, None, None] * d_angles
                    d += np.stack([-arm[..., 1], arm[..., 0]], axis=-1)[..., None] * d_theta[:, :, None, :]
            elif kind == FIXED:
                path = np.broadcast_to(x[:, None, col:col + 2], (*theta.shape, 2))
                d[:, :, 0, col] = d[:, :, 1, col + 1] = 1.0
            else:
                p1, p2 = topology.parents[i]
                (r1, dr1), (r2, dr2) = _rod(x, i, p1), _rod(x, i, p2)
                rods += [(r1, dr1), (r2, dr2)]
                path, _, sin = dyad(paths[p1], paths[p2], r1, r2, orientation[:, i, None])
                d = dyad_derivative(path, paths[p1], paths[p2], r1, r2, d_paths[p1], d_paths[p2], dr1, dr2)
                sines.append(sin)
                d_sines.append(transmission_sine_derivative(path, paths[p1], paths[p2], r1, r2, sin, d,
                                                            d_paths[p1], d_paths[p2], dr1, dr2))
            paths.append(path)
            d_paths.append(d)
    lengths = np.concatenate([r for r, _ in rods], axis=1), np.concatenate([d for _, d in rods], axis=1)
    return np.stack(paths), np.stack(sines), lengths, np.stack(d_paths), np.stack(d_sines)


def _cases(size, seed):
    """Random starts of random topologies of ``size`` nodes: assembling linkages, the same
    perturbed (some rows and angles then fail to assemble), and random orientations."""
    rng = np.random.default_rng(seed)
    tops = [t for t in topologies_up_to(size) if t.size == size]
    for topology in (tops[j] for j in rng.choice(len(tops), size=min(3, len(tops)), replace=False)):
        centre, paths = random_linkages(topology, 12, 6, rng)
        x = np.concatenate([centre, paths[:, :, 0].reshape(len(centre), -1)], axis=1)
        x = x[np.all(np.isfinite(x), axis=1)]
        x = np.concatenate([x, x + rng.normal(scale=0.3, size=x.shape)])
        orientation = orientations(topology, x)
        orientation[len(x) // 2:] *= rng.choice([-1.0, 1.0], size=orientation[len(x) // 2:].shape)
        yield topology, x, rng.choice([-1.0, 1.0], size=len(x)), orientation, rng


def _close(actual, expected):
    """Equal to ``RTOL`` of the array's scale, NaN in the same places."""
    np.testing.assert_array_equal(np.isnan(actual), np.isnan(expected))
    finite = np.isfinite(expected)
    scale = np.maximum(np.abs(expected[finite]), 1.0)
    assert np.all(np.abs(actual[finite] - expected[finite]) <= RTOL * scale), np.max(np.abs(actual[finite] - expected[finite]) / scale)


@pytest.mark.parametrize("size", [3, 4, 5, 6, 7, 8])
@pytest.mark.parametrize("timing", ["timed", "free"])
def test_the_kernel_is_the_core(size, timing):
    assembles = []
    for topology, x, direction, orientation, rng in _cases(size, 10 * size + (timing == "free")):
        grid = 10
        if timing == "timed":
            angles, d_angles = np.linspace(0.0, 2 * np.pi, grid, endpoint=False), None
        else:
            angles = rng.uniform(0.0, 2 * np.pi, size=(len(x), grid))
            d_angles = rng.normal(size=(len(x), grid, x.shape[1]))
        paths, sines, (lengths, d_lengths), d_paths, d_sines = _reference(topology, x, direction, orientation,
                                                                          angles, d_angles)
        assembles.append(np.isfinite(paths).all(axis=(0, 2, 3)))
        plain = kinematics(topology, x, direction, orientation, angles, False, False, d_angles)
        assert plain.d_paths is None and plain.d_sines is None and plain.d_lengths is None
        for actual, expected in ((plain.paths, paths), (plain.sines, sines), (plain.lengths, lengths)):
            _close(actual, expected)
        full = kinematics(topology, x, direction, orientation, angles, True, True, d_angles)
        for actual, expected in ((full.paths, paths), (full.d_paths, d_paths), (full.d_sines, d_sines),
                                 (full.lengths, lengths), (full.d_lengths, d_lengths)):
            _close(actual, expected)
        assert kinematics(topology, x, direction, orientation, angles, True, False, d_angles).d_sines is None
    assembles = np.concatenate(assembles)
    assert assembles.any() and not assembles.all()


def test_the_kernel_reads_the_topology():
    topology = next(t for t in topologies_up_to(5) if t.size == 5)
    kinds, parents = compiled_topology(topology)
    assert [int(k) for k in kinds] == [{MOTOR: 0, FIXED: 1}.get(k, 2) for k in topology.kinds]
    assert [tuple(p) for p in parents] == [p or (-1, -1) for p in topology.parents]


def test_the_compiled_code_is_cached_and_two_processes_may_compile_it_at_once(tmp_path):
    """Two processes started at once on an empty cache (Dask workers) both compile and write the
    kernel and agree; a third loads it from the cache without compiling."""
    code = ("import numpy as np;"
            "from linkage_micp.enumeration import topologies_up_to;"
            "from linkage_micp.incumbent import kernel;"
            "top = [t for t in topologies_up_to(5) if t.size == 5][0];"
            "x = np.random.default_rng(0).normal(size=(3, 12));"
            "k = kernel.kinematics(top, x, np.ones(3), np.ones((3, 5)), np.linspace(0, 6, 8), True, True);"
            "print(repr(float(np.nansum(k.d_paths))), sum(kernel._forward.stats.cache_misses.values()))")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(tmp_path)}

    def started():
        return subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)

    runs = [started() for _ in range(2)]
    outs = [r.communicate()[0].split() for r in runs]
    assert all(r.returncode == 0 for r in runs) and outs[0][0] == outs[1][0]
    assert list(tmp_path.rglob("kernel._forward*.nbi"))
    again = started()
    value, misses = again.communicate()[0].split()
    assert again.returncode == 0 and value == outs[0][0] and misses == "0"


@pytest.mark.parametrize("bad", ["x", "direction", "orientation", "angles", "d_angles"])
def test_a_wrong_shape_is_an_error_naming_the_array(bad):
    from linkage_micp.errors import OptionsError

    topology = next(t for t in topologies_up_to(5) if t.size == 5)
    args = {"x": np.zeros((3, 12)), "direction": np.ones(3), "orientation": np.ones((3, 5)),
            "angles": np.zeros((3, 8)), "d_angles": np.zeros((3, 8, 12))}
    args[bad] = {"x": np.zeros((3, 10)), "direction": np.ones(2), "orientation": np.ones((3, 4)),
                 "angles": np.zeros((2, 8)), "d_angles": np.zeros((3, 7, 12))}[bad]
    with pytest.raises(OptionsError, match=bad):
        kinematics(topology, args["x"], args["direction"], args["orientation"], args["angles"], True, True,
                   args["d_angles"])
