"""Fixtures for the end-to-end tests: a fresh database with the extension, on the private cluster
that tools/cluster.sh runs (tools/test.sh starts it and exports PGHOST/PGPORT/PGUSER)."""

import json
import os
import pathlib

import sys

import psycopg
from psycopg.types.json import Jsonb
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "tests" / "fixtures"
SHARED_DATA = pathlib.Path(os.environ.get("PGM_SHARED_DATA", ROOT.parent / "shared" / "data"))
TEST_DB = os.environ.get("PGM_TEST_DB", "pg_motion_test")

sys.path.insert(0, str(ROOT / "tools"))
import generate_motions  # noqa: E402
import load_motions  # noqa: E402


def by_index_and_by_scan(conn, sql, params=None):
    """The rows of `sql` planned with the index (sequential scans off) and without it (index
    scans off), on one connection."""
    conn.execute("SET enable_seqscan = off")
    try:
        by_index = conn.execute(sql, params).fetchall()
    finally:
        conn.execute("RESET enable_seqscan")
    conn.execute("SET enable_indexscan = off")
    try:
        by_scan = conn.execute(sql, params).fetchall()
    finally:
        conn.execute("RESET enable_indexscan")
    return by_index, by_scan


def load_generated(conn, folder, table, per_class, seed):
    """Generated clips (tools/generate_motions.py) written to `folder` and loaded into a fresh
    `table` with tools/load_motions.py."""
    generate_motions.generate(folder, per_class=per_class, seed=seed)
    conn.execute(f"DROP TABLE IF EXISTS {table}")
    with open(folder / "log", "w") as log:
        return load_motions.load(conn, [folder], table=table, labels=[folder / "labels.tsv"], out=log)


def restore_default_model(conn):
    """Forgets the models a test trained and makes the default ones active again: model 1 and the
    parts' whose held-out check was not worse than their untrained ranking (as a fresh install does)."""
    conn.execute("DELETE FROM motion.models WHERE model_id > 1")
    conn.execute("SELECT motion.activate_model(m.model_id) FROM motion.models m WHERE m.model_id = 1"
                 " OR (m.model_id < 1 AND m.held_out_precision_at_10 >= m.compared_precision_at_10)")


def store_rejecting_model(conn, table, min_leaf):
    """Trains a tree on `table`'s labelled rows, makes every leaf call its pairs dissimilar, and
    stores it as the active model: a model that rejects every pair."""
    tree = conn.execute("SELECT motion.train_model(array_agg(features ORDER BY id), array_agg(label ORDER BY id),"
                        f" 2, 400, {int(min_leaf)}, 4, 0.2, 1.1, 5) FROM {table}").fetchone()[0]
    for node in tree["nodes"]:
        if node["joint"] is None:
            node["calls_similar"] = False
    conn.execute("SELECT motion.store_model(%s, 'every leaf rejects', '{}', true)", (Jsonb(tree),))


def _admin():
    return psycopg.connect(dbname="postgres", autocommit=True)


@pytest.fixture(scope="session")
def database():
    """A database made fresh for this test session, with the extension created in it."""
    with _admin() as admin:
        admin.execute(f'DROP DATABASE IF EXISTS "{TEST_DB}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{TEST_DB}"')
    with psycopg.connect(dbname=TEST_DB, autocommit=True) as c:
        c.execute("CREATE EXTENSION pg_motion")
    yield TEST_DB


@pytest.fixture
def conn(database):
    """A connection in autocommit mode; each test cleans up what it creates."""
    with psycopg.connect(dbname=database, autocommit=True) as c:
        yield c


@pytest.fixture(scope="session")
def walk_fixture():
    """The clip whose features `cargo test` computed (src/method/tests.rs)."""
    return json.loads((FIXTURES / "walk_clip.json").read_text())


def real_array_literal(frames):
    """A Postgres real[] literal from nested lists, written so float4in reads each value exactly."""
    def render(x):
        if isinstance(x, list):
            return "{" + ",".join(render(v) for v in x) + "}"
        return repr(float(x))
    return render(frames)


def sqlstate_of(conn, sql, params=None):
    """Runs `sql`, expecting an error; returns (sqlstate, message)."""
    with pytest.raises(psycopg.Error) as info:
        conn.execute(sql, params)
    return info.value.sqlstate, str(info.value)
