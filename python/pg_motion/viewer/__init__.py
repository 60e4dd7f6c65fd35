"""The pg_motion viewer: a page in the browser that shows a library's clips, a query and its
top-k playing side by side, and long-take hits on their timelines (`pg-motion-view`, or
`bash tools/view.sh` in a checkout). docs/viewer.md says what it does and does not do.

The web server's libraries are imported only when it starts: `catalog` and `wire` need psycopg
and numpy alone (pg_motion.animate uses the catalog)."""


def create_app(*args, **kwargs):
    """The viewer as an ASGI application; see server.create_app."""
    from .server import create_app as create

    return create(*args, **kwargs)


def main(argv=None):
    """`pg-motion-view`; see server.main."""
    from .server import main as run

    return run(argv)
