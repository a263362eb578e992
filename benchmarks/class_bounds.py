"""Class bounds (issue #13) on the five-node target and two gallery shapes, and serial = dask.

Runs :func:`linkage_micp.bounds.class_bound` with the box and minimum rod length that
``synthesis.size_micp_options`` gives the five-node start at K = 5, on: the four-bar topology of
``compact_five_node`` (T = 10) in the MICP's angle class (``|sin| >= sin(2 pi / M)``) with the
cutoff ``w = 1e-4``; the class K <= 4 with 5 degree transmission angles on the same target and on
the gallery's heart and ellipse. Prints one JSON line per run.

Usage::

    python benchmarks/class_bounds.py [SECONDS per run, default 120]
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from linkage_micp.bounds import class_bound
from linkage_micp.enumeration import enumerate_topologies
from linkage_micp.kinematics import simulate
from linkage_micp.references import compact_five_node
from linkage_micp.synthesis import size_micp_options
from linkage_micp.target import load_target, normalize

TARGETS = Path(__file__).parent / "targets"


def main(argv: list[str]) -> None:
    limit = float(argv[0]) if argv else 120.0
    five = simulate(compact_five_node(), 10).end_effector_path
    options = size_micp_options(normalize(five)[1], compact_five_node(), max_nodes=5)
    micp_sin, five_degrees = math.sin(2 * math.pi / options.sectors), math.sin(math.radians(5))
    runs = [("five_node four-bar, MICP angles, cutoff 1e-4", five, enumerate_topologies(4)[0], 1e-4, micp_sin),
            ("five_node K<=4, 5 deg", five, 4, None, five_degrees),
            ("heart K<=4, 5 deg", load_target(TARGETS / "heart.csv"), 4, None, five_degrees),
            ("ellipse K<=4, 5 deg", load_target(TARGETS / "ellipse.csv"), 4, None, five_degrees)]
    for name, target, topologies, cutoff, min_sin in runs:
        result = class_bound(target, topologies, box=options.box, min_length=options.min_length, min_sin=min_sin,
                             cutoff=cutoff, time_limit=limit)
        record = result.to_dict()
        print(json.dumps({"run": name, **{k: record[k] for k in ("lower_bound", "lower_bound_rms_rel", "best_sum_sq",
                                                                 "best_rms_rel", "complete", "boxes", "seconds")}}),
              flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
