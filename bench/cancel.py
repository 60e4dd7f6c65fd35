#!/usr/bin/env python3
"""How soon statement_timeout ends pg_motion's long statements: training with a million pairs, a
60,000-frame BVH with a 900-joint chain, five 100,000-frame AMC imports, and feature extraction
of clips resampled to 3,000 fps. Each would run for seconds to minutes; the report gives the
SQLSTATE and the milliseconds from the start of the statement to the error.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/cancel.py [--timeout-ms 300]

Writes bench/results/cancel.md.
"""

import argparse
import pathlib
import sys
import tempfile
import time

import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tools"))
from conftest import load_generated  # noqa: E402
from test_security import LONG_TRAINING, chained_bvh  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--timeout-ms", type=int, default=300)
    args = p.parse_args()
    fixtures = ROOT / "tests" / "fixtures"
    asf, amc = (fixtures / "tiny.asf").read_text(), (fixtures / "tiny.amc").read_text()
    frame = amc[amc.index("\n1\n") + 3:amc.index("\n2\n") + 1]
    long_amc = "".join(f"{k}\n{frame}" for k in range(1, 100_001))
    cases = {
        "training, 1,000,000 pairs": (LONG_TRAINING, None),
        "BVH import, 60,000 frames, 900-joint chain": ("SELECT motion_joints_from_bvh(%s)", (chained_bvh(900, 60_000),)),
        "ASF/AMC import, 5 x 100,000 frames": ("SELECT motion_joints_from_amc(%s, %s, 120) FROM generate_series(1, 5)",
                                               (asf, long_amc)),
        "features of 36 x 50 clips at 3,000 fps": ("SELECT motion_features(motion_resample(joints, fps, 3000)::real[], 3000)"
                                                   " FROM sec, generate_series(1, 50)", None),
    }
    rows = []
    with psycopg.connect(autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS sec")
        load_generated(c, pathlib.Path(tempfile.mkdtemp(prefix="pgm-cancel-")), "sec", per_class=6, seed=5)
        try:
            c.execute(f"SET statement_timeout = '{args.timeout_ms}ms'")
            for what, (sql, params) in cases.items():
                start = time.monotonic()
                state = "finished"
                try:
                    c.execute(sql, params).fetchall()
                except psycopg.Error as e:
                    state = e.sqlstate
                rows.append((what, state, 1000 * (time.monotonic() - start)))
            c.execute("RESET statement_timeout")
        finally:
            c.execute("DROP TABLE sec")
    lines = ["# Cancellation", "",
             f"`.venv/bin/python bench/cancel.py --timeout-ms {args.timeout_ms}`: statement_timeout {args.timeout_ms} ms;"
             " milliseconds from the start of each statement to its error.", "",
             "| statement | SQLSTATE | ms |", "|---|---|---|"]
    lines += [f"| {w} | {s} | {ms:.0f} |" for w, s, ms in rows]
    (ROOT / "bench" / "results" / "cancel.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
