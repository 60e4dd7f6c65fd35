"""A local Citus cluster for the scale-out tests and bench/citus.py: a coordinator and two workers
run by ../shared/tools/citus_cluster.sh (PGM_CITUS_TOOLS names another folder), and databases on
it with Citus and pg_motion."""

import os
import pathlib
import subprocess

import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent
TOOLS = pathlib.Path(os.environ.get("PGM_CITUS_TOOLS", ROOT.parent / "shared" / "tools"))
CLUSTER_SCRIPT = TOOLS / "citus_cluster.sh"
SOCKET = os.environ.get("CITUS_DIR", "/tmp/citus-cluster")
PORTS = [int(p) for p in os.environ.get("CITUS_PORTS", "55501 55502 55503").split()]


def node(port, dbname):
    """A connection to one node of the local Citus cluster."""
    return psycopg.connect(host=SOCKET, port=port, user="postgres", dbname=dbname, autocommit=True)


def start_cluster():
    """Starts the local Citus cluster; returns whether it was already running."""
    status = subprocess.run(["bash", str(CLUSTER_SCRIPT), "status"], capture_output=True, text=True).stdout
    was_running = all(f"{p} up" in status for p in PORTS)
    # The nodes' own defaults, not the private server's PG* settings; no Rust backtraces in errors.
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("PG") and k not in ("RUST_BACKTRACE", "RUST_LIB_BACKTRACE")}
    subprocess.run(["bash", str(CLUSTER_SCRIPT), "start"], check=True, capture_output=True, env=env)
    return was_running


def stop_cluster():
    subprocess.run(["bash", str(CLUSTER_SCRIPT), "stop"], check=True, capture_output=True)


def fresh_database(name, scale_out=True):
    """A database `name` on every node with Citus, the workers added to the coordinator, pg_motion
    created there (which creates it on the workers) and, if asked, its models shared."""
    for port in PORTS:
        with node(port, "postgres") as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
            c.execute(f'CREATE DATABASE "{name}"')
        with node(port, name) as c:
            c.execute("CREATE EXTENSION citus")
    with node(PORTS[0], name) as c:
        c.execute("SELECT citus_set_coordinator_host('127.0.0.1', %s)", (PORTS[0],))
        for port in PORTS[1:]:
            c.execute("SELECT citus_add_node('127.0.0.1', %s)", (port,))
        c.execute("CREATE EXTENSION pg_motion")
        if scale_out:
            c.execute("CALL motion_scale_out()")


def drop_database(name):
    for port in PORTS:
        with node(port, "postgres") as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

# The top ten of a query, as the tests and the benchmark compare one server with the cluster.
TOP10 = "SELECT id, features <~> %s::motion_features FROM {t} ORDER BY features <~> %s::motion_features LIMIT 10"


def answers(c, table, q):
    """Top ten as (scores, ids by score); ids tied at the tenth score may differ, so not kept."""
    # Never as a prepared statement: a plan cached in the index phase would outlive the scan
    # phase's settings.
    rows = c.execute(TOP10.format(t=table), (q, q), prepare=False).fetchall()
    last = rows[-1][1] if rows else None
    by_score = {}
    for i, d in rows:
        by_score.setdefault(d, set()).add(i if d != last else None)
    return [d for _, d in rows], by_score
