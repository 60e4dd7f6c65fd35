"""Scaling out on Citus: on a local cluster (a coordinator and two workers) a distributed library
answers every documented query exactly as one server does, every node ranks with the coordinator's
model, retraining reaches all of them, and a cluster whose nodes could rank with different models
refuses to rank.

Needs Citus installed into this PostgreSQL (../shared/tools/build_citus.sh builds it; tools/setup.sh
runs it when the script is there) and ../shared/tools/citus_cluster.sh to run the nodes; skips
otherwise."""

import os
import pathlib
import subprocess

import numpy as np
import psycopg
import psycopg.sql
import pytest

from conftest import load_generated, real_array_literal, restore_default_model, sqlstate_of
from pg_motion import register
import citus_cluster as citus
from citus_cluster import CLUSTER_SCRIPT, PORTS, drop_database, fresh_database, start_cluster, stop_cluster
from citus_cluster import node as citus_node

PG_CONFIG = os.environ.get("PG_CONFIG", "/usr/lib/postgresql/15/bin/pg_config")
DB = "pg_motion_citus_test"


def _citus_missing():
    libdir = subprocess.run([PG_CONFIG, "--pkglibdir"], capture_output=True, text=True).stdout.strip()
    if not (pathlib.Path(libdir) / "citus.so").exists():
        return f"Citus is not installed in {libdir} (build it with ../shared/tools/build_citus.sh)"
    if not CLUSTER_SCRIPT.exists():
        return f"no script to run a local Citus cluster at {CLUSTER_SCRIPT}"
    return None


pytestmark = [pytest.mark.citus, pytest.mark.skipif(_citus_missing() is not None, reason=_citus_missing() or "")]


def node(port, dbname=DB):
    return citus_node(port, dbname)


@pytest.fixture(scope="module")
def cluster():
    """The local Citus cluster, started for these tests (and stopped after, if it was not running)."""
    was_running = start_cluster()
    yield
    if not was_running:
        stop_cluster()


def copy_rows(source, target, query, table):
    with source.cursor().copy(f"COPY ({query}) TO STDOUT (FORMAT binary)") as out:
        with target.cursor().copy(f"COPY {table} FROM STDIN (FORMAT binary)") as into:
            for block in out:
                into.write(block)


@pytest.fixture(scope="module")
def library(cluster, database, tmp_path_factory):
    """The same library on one server (`cl_lib`) and distributed on the cluster (`cl_lib`, by id,
    GiST-indexed on both, models shared), and new clips of other generated performers as queries."""
    fresh_database(DB, scale_out=False)
    with psycopg.connect(dbname=database, autocommit=True) as one, node(PORTS[0]) as cc:
        load_generated(one, tmp_path_factory.mktemp("cl_lib"), "cl_lib", per_class=8, seed=31)
        load_generated(one, tmp_path_factory.mktemp("cl_new"), "cl_new", per_class=2, seed=83)
        cc.execute("CALL motion_scale_out()")
        cc.execute("CREATE TABLE cl_lib (id bigint PRIMARY KEY, label text, fps real, joints real[],"
                   " features motion_features)")
        cc.execute("SELECT create_distributed_table('cl_lib', 'id', shard_count => 4)")
        copy_rows(one, cc, "SELECT id, label, fps, joints, features FROM cl_lib", "cl_lib")
        for c in (one, cc):
            c.execute("CREATE INDEX cl_lib_features ON cl_lib USING gist (features)")
            c.execute("ANALYZE cl_lib")
        queries = [r[0] for r in one.execute("SELECT features::text FROM cl_new ORDER BY id")]
    yield queries
    drop_database(DB)


@pytest.fixture
def one(database):
    with psycopg.connect(dbname=database, autocommit=True) as c:
        yield c


@pytest.fixture
def cc(library):
    with node(PORTS[0]) as c:
        yield c


def each_node(c, sql):
    """`sql`'s one value on every node, by node id."""
    rows = c.execute("SELECT nodeid, success, result FROM run_command_on_all_nodes(%s) ORDER BY nodeid",
                     (sql,)).fetchall()
    assert all(ok for _, ok, _ in rows), rows
    return [r for _, _, r in rows]


TOP10 = citus.TOP10.format(t="cl_lib")


def top10(c, q):
    """The ten nearest, compared as the benchmark compares them (ties in any order)."""
    return citus.answers(c, "cl_lib", q)


def test_a_cluster_refuses_to_rank_until_its_nodes_share_the_models(cluster, walk_fixture):
    name = DB + "_unshared"
    fresh_database(name, scale_out=False)
    try:
        with node(PORTS[0], name) as c:
            c.execute("CREATE TABLE t (id bigint PRIMARY KEY, features motion_features)")
            c.execute("SELECT create_distributed_table('t', 'id')")
            c.execute("INSERT INTO t SELECT g, motion_features(%s::real[], %s) FROM generate_series(1, 8) g",
                      (real_array_literal(walk_fixture["joints"]), walk_fixture["fps"]))
            code, message = sqlstate_of(c, "SELECT id FROM t ORDER BY features <~> (SELECT features FROM t"
                                           " WHERE id = 1 LIMIT 1) LIMIT 3")
            assert code == "55000" and "not shared by the nodes" in message and "motion_scale_out" in message
            c.execute("CALL motion_scale_out()")
            assert len(c.execute("SELECT id FROM t ORDER BY features <~> (SELECT features FROM t"
                                 " WHERE id = 1 LIMIT 1) LIMIT 3").fetchall()) == 3
            assert each_node(c, "SELECT count(*) FROM pg_dist_partition WHERE logicalrelid IN"
                                " ('motion.models'::regclass, 'motion.model_nodes'::regclass)"
                                " AND repmodel = 't'") == ["2"] * len(PORTS)
            # Once more does nothing.
            c.execute("CALL motion_scale_out()")
    finally:
        drop_database(name)


def test_scale_out_outside_a_cluster_is_refused(one):
    code, message = sqlstate_of(one, "CALL motion_scale_out()")
    assert code == "55000" and "Citus is not installed" in message


def plans_off(c, *kinds):
    """Turns plan kinds off on the coordinator and, for the shards' queries, on the workers."""
    c.execute("SET citus.propagate_set_commands = 'local'")
    c.execute("BEGIN")
    for kind in kinds:
        c.execute(f"SET LOCAL enable_{kind} = off")


def test_top_ten_are_the_single_servers_through_the_index_and_by_scan(one, cc, library):
    # Citus explains a shard's plan for constants only.
    literal = psycopg.sql.Literal(library[0]).as_string(cc)
    for off, read in ((("seqscan",), "Index Scan using cl_lib_features"), (("indexscan", "bitmapscan"), "Seq Scan")):
        plans_off(cc, *off)
        plan = "\n".join(r[0] for r in cc.execute("EXPLAIN " + TOP10.replace("%s", literal)))
        assert read in plan, plan
        for q in library:
            assert top10(cc, q) == top10(one, q)
        cc.execute("COMMIT")


def test_the_documented_query_forms_work_distributed(one, cc, library):
    row_query = ("SELECT id FROM cl_lib ORDER BY features <~> (SELECT features FROM cl_lib WHERE id = 5 LIMIT 1),"
                 " id LIMIT 10")
    assert cc.execute(row_query).fetchall() == one.execute(row_query).fetchall()
    filtered = ("SELECT id FROM cl_lib WHERE label = 'walk' ORDER BY features <~> %s::motion_features, id LIMIT 5")
    radius = "SELECT id FROM cl_lib WHERE motion_within(features, %s::motion_features, 1.0) ORDER BY id"
    explain = ("SELECT motion_explain((SELECT features FROM cl_lib WHERE id = 3 LIMIT 1), %s::motion_features)")
    for q in library[:4]:
        for sql in (filtered, radius, explain):
            assert cc.execute(sql, (q,)).fetchall() == one.execute(sql, (q,)).fetchall(), sql
    assert one.execute(radius, (library[0],)).fetchall(), "the radius query should find rows"


def test_a_retrain_from_a_distributed_table_reaches_every_node(one, cc, library):
    try:
        for c in (one, cc):
            c.execute("CALL motion_retrain('cl_lib', 'features', 'label', pairs => 600, seed => 3, activate => true)")
        active = one.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0]
        assert each_node(cc, "SELECT model_id FROM motion.models WHERE is_active AND part IS NULL") == [str(active)] * len(PORTS)
        assert each_node(cc, "SELECT count(*) FROM motion.model_nodes WHERE model_id = (SELECT model_id"
                             " FROM motion.models WHERE is_active AND part IS NULL)") == [
            str(one.execute("SELECT count(*) FROM motion.model_nodes WHERE model_id = %s", (active,)).fetchone()[0])
        ] * len(PORTS)
        # The same rows and seed give the same tree, hence the same answers.
        for q in library[:4]:
            assert top10(cc, q) == top10(one, q)
        fit = "SELECT labelled_rows, classes, queries_used, precision_at_10, same_class_accepted," \
              " other_class_rejected FROM motion_model_fit('cl_lib', 'features', 'label', 20)"
        assert cc.execute(fit).fetchone() == one.execute(fit).fetchone()
        # Activating the default model again reaches every node too, and a statement sees it.
        cc.execute("SELECT motion.activate_model(1)")
        assert each_node(cc, "SELECT model_id FROM motion.models WHERE is_active AND part IS NULL") == ["1"] * len(PORTS)
    finally:
        restore_default_model(one)
        cc.execute("DELETE FROM motion.models WHERE model_id > 1")
        cc.execute("SELECT motion.activate_model(1)")
    for q in library[:2]:
        assert top10(cc, q) == top10(one, q)


def test_the_ingest_trigger_fills_features_on_the_shards(one, cc):
    cc.execute("DROP TABLE IF EXISTS cl_ingest")
    cc.execute("CREATE TABLE cl_ingest (id bigint PRIMARY KEY, fps real, joints real[], features motion_features)")
    cc.execute("SELECT create_distributed_table('cl_ingest', 'id')")
    trigger = ("CREATE TRIGGER fill BEFORE INSERT OR UPDATE ON cl_ingest FOR EACH ROW"
               " EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
    # Citus refuses triggers on distributed tables unless told they touch only their own row,
    # which this one does.
    assert sqlstate_of(cc, trigger)[0] is not None
    cc.execute("SET citus.enable_unsafe_triggers = on")
    cc.execute(trigger)
    rows = one.execute("SELECT id, fps, joints, features::text FROM cl_lib ORDER BY id LIMIT 12").fetchall()
    with cc.cursor() as cur:
        cur.executemany("INSERT INTO cl_ingest (id, fps, joints) VALUES (%s, %s, %s)", [r[:3] for r in rows])
    got = cc.execute("SELECT id, features::text FROM cl_ingest ORDER BY id").fetchall()
    assert got == [(r[0], r[3]) for r in rows]
    # A bad clip is refused and leaves nothing behind.
    assert sqlstate_of(cc, "INSERT INTO cl_ingest (id, fps, joints) VALUES (999, -1, %s)", (rows[0][2],))[0] == "22023"
    assert cc.execute("SELECT count(*) FROM cl_ingest WHERE id = 999").fetchone()[0] == 0
    cc.execute("DROP TABLE cl_ingest")


def test_long_takes_are_searched_on_distributed_segments(one, cc, library):
    register(one, arrays=True)
    clips = one.execute("SELECT joints FROM cl_lib ORDER BY id LIMIT 9", binary=True).fetchall()
    take = np.concatenate([c[0] for c in clips])
    for c in (one, cc):
        register(c)
        c.execute("DROP TABLE IF EXISTS cl_segments, cl_takes")
        c.execute("CREATE TABLE cl_takes (id bigint PRIMARY KEY, fps real NOT NULL, joints real[] NOT NULL)")
        c.execute("CREATE TABLE cl_segments (take_id bigint NOT NULL, start_frame integer NOT NULL,"
                  " end_frame integer NOT NULL, features motion_features NOT NULL)")
    cc.execute("SELECT create_distributed_table('cl_takes', 'id')")
    cc.execute("SELECT create_distributed_table('cl_segments', 'take_id', colocate_with => 'cl_takes')")
    cut = ("INSERT INTO cl_segments SELECT t.id, s.start_frame, s.end_frame, s.features"
           " FROM cl_takes t, motion_segments(t.joints, t.fps) s")
    try:
        for c in (one, cc):
            c.execute("INSERT INTO cl_takes VALUES (1, 30, %b), (2, 30, %b)", (take, take[::-1].copy()))
            c.execute(cut)
            c.execute("CREATE INDEX ON cl_segments USING gist (features)")
        assert cc.execute("SELECT count(*) FROM cl_segments").fetchone() == \
            one.execute("SELECT count(*) FROM cl_segments").fetchone()
        search = "SELECT * FROM motion_search('cl_segments', %s::motion_features, k => 5)"
        for q in library[:3]:
            assert cc.execute(search, (q,)).fetchall() == one.execute(search, (q,)).fetchall()
        # The trigger that cuts takes works when the segments table is distributed by take,
        # co-located with the takes: a shard's trigger then writes the segments shard beside it.
        cc.execute("SET citus.enable_unsafe_triggers = on")
        for c in (one, cc):
            c.execute("CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON cl_takes FOR EACH ROW"
                      " EXECUTE FUNCTION motion_segments_trigger('cl_segments', 'id', 'joints', 'fps')")
            c.execute("INSERT INTO cl_takes VALUES (3, 30, %b)", (take[: len(take) // 2].copy(),))
        segments = "SELECT start_frame, end_frame, features::text FROM cl_segments WHERE take_id = 3 ORDER BY 1, 2"
        assert cc.execute(segments).fetchall() == one.execute(segments).fetchall() != []
        for q in library[:3]:
            assert cc.execute(search, (q,)).fetchall() == one.execute(search, (q,)).fetchall()
        cc.execute("DELETE FROM cl_takes WHERE id = 3")
        assert cc.execute(segments).fetchall() == []
    finally:
        for c in (one, cc):
            c.execute("DROP TABLE IF EXISTS cl_segments, cl_takes")


def test_the_bulk_loader_loads_into_a_distributed_table_and_resumes(cc, tmp_path):
    import load_motions
    import generate_motions
    generate_motions.generate(tmp_path, per_class=2, seed=5)
    cc.execute("DROP TABLE IF EXISTS cl_loaded")
    # Distributed by the content hash: the loader's ON CONFLICT needs a unique key that holds the
    # distribution column.
    cc.execute("CREATE TABLE cl_loaded (id bigserial, name text NOT NULL, label text, meta jsonb NOT NULL DEFAULT '{}',"
               " source_sha256 text PRIMARY KEY, fps real NOT NULL, joints real[] NOT NULL, features motion_features,"
               " loaded_at timestamptz NOT NULL DEFAULT now())")
    cc.execute("SELECT create_distributed_table('cl_loaded', 'source_sha256')")
    cc.execute("SET citus.enable_unsafe_triggers = on")
    cc.execute("CREATE TRIGGER motion_features_fill BEFORE INSERT OR UPDATE ON cl_loaded FOR EACH ROW"
               " EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
    with open(tmp_path / "log", "w") as log:
        first = load_motions.load(cc, [tmp_path], table="cl_loaded", labels=[tmp_path / "labels.tsv"], out=log)
        again = load_motions.load(cc, [tmp_path], table="cl_loaded", labels=[tmp_path / "labels.tsv"], out=log)
    assert cc.execute("SELECT count(*), count(features), count(DISTINCT label) FROM cl_loaded").fetchone() == (12, 12, 6)
    assert (first["loaded"], first["failed"]) == (12, [])
    assert (again["loaded"], again["already_loaded"]) == (0, 12)
    cc.execute("DROP TABLE cl_loaded")
