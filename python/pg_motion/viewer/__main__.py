"""`python -m pg_motion.viewer`: the same as `pg-motion-view`."""

from .server import main

main()
