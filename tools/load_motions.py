#!/usr/bin/env python3
"""The bulk loader's command (python/pg_motion/loader.py): a folder of mocap files into a table
whose motion_features column fills itself.

    python3 tools/load_motions.py FOLDER [FOLDER ...] [--table motions]
        [--labels clips.tsv | --label-pattern REGEX] [--fps 30] [--batch 200] [--batch-mb 2] [--workers 2]

Runs from the checkout without installing the Python package; `pip install ./python` installs the
same command as `pg-motion-load`.
"""

import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "python"))

from pg_motion.loader import load, main  # noqa: E402,F401  (tests and benchmarks import load)

if __name__ == "__main__":
    main()
