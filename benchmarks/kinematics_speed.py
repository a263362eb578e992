"""Forward-kinematics speed: 10,000 crank angles of Jansen's 7-node linkage (goal: well under 10 ms).

    .venv/bin/python benchmarks/kinematics_speed.py [--repeat 50]

Writes ``benchmarks/results/kinematics_speed/full.{md,json}`` (other ``--repeat``/``--angles``
name their own variant). It takes ``--workers``/``--scheduler`` as every benchmark does, but
only ``--workers 1``: its one measurement is a timed loop, which concurrent runs would slow.
"""

from __future__ import annotations

import argparse
import sys
import time

from _common import (add_runner_arguments, command, finish_machine, machine, machine_line, option_suffix, serial_only,
                     table, write_results)
from linkage_micp.kinematics import simulate
from linkage_micp.references import jansen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50)
    parser.add_argument("--angles", type=int, default=10_000)
    add_runner_arguments(parser, default=1)
    args = parser.parse_args()
    serial_only(parser, args, "its one measurement is a timed loop of simulate(), which runs beside it would slow")
    info = machine()
    linkage = jansen()
    simulate(linkage, args.angles)  # warm-up
    times = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        simulate(linkage, args.angles)
        times.append(time.perf_counter() - start)
    times.sort()
    info = finish_machine(info)
    row = {"angles": args.angles, "runs": args.repeat, "median_ms": 1e3 * times[len(times) // 2],
           "best_ms": 1e3 * times[0]}
    lines = [f"# Forward kinematics: simulate(jansen(), {args.angles})", "", machine_line(info), "",
             f"Command: `{command('kinematics_speed.py', sys.argv[1:])}`", "",
             *table(list(row), [list(row.values())])]
    write_results("kinematics_speed", "full" + option_suffix(repeat=(args.repeat, 50), angles=(args.angles, 10_000)),
                  lines, {"machine": info, "rows": [row], "times_s": times})


if __name__ == "__main__":
    main()
