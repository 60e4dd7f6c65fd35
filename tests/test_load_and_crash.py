"""Concurrent ingest, queries and retrains lose nothing; a server killed during a bulk ingest or
an index build comes back with no partial rows and exact index answers."""

import subprocess
import threading
import time

import psycopg
import pytest

from conftest import ROOT, by_index_and_by_scan, load_generated, restore_default_model
import concurrency


def crash():
    subprocess.run(["bash", str(ROOT / "tools" / "cluster.sh"), "crash"], check=True, capture_output=True)


@pytest.fixture(scope="module")
def source(database, tmp_path_factory):
    with psycopg.connect(dbname=database, autocommit=True) as c:
        load_generated(c, tmp_path_factory.mktemp("crash"), "crash_src", per_class=6, seed=41)
    yield "crash_src"
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS crash_src, crash_lib, crash_big, load_library, load_source")
        restore_default_model(c)


def test_concurrent_ingest_queries_and_retrains_lose_nothing(database, source):
    report = concurrency.run(database, seconds=8, ingesters=2, queriers=2, retrainers=1, source_table=source)
    assert report["errors"] == []
    assert all(report["transactions"][k] > 0 for k in ("ingest", "query", "retrain")), report
    assert report["rows_found"] == report["rows_inserted"] > 0
    assert report["rows_lost"] == report["rows_duplicated"] == report["rows_without_features"] == 0
    assert report["active_models"] == 1
    assert report["index_mismatches"] == 0


def run_until_crash(database, sql, started_when):
    """Runs `sql` in a thread and kills the server once `started_when` (a query) says it runs."""
    outcome = {}

    def work():
        try:
            with psycopg.connect(dbname=database, autocommit=True) as c:
                c.execute(sql)
            outcome["finished"] = True
        except psycopg.Error as e:
            outcome["error"] = e

    thread = threading.Thread(target=work)
    thread.start()
    with psycopg.connect(dbname=database, autocommit=True) as watcher:
        for _ in range(200):
            if watcher.execute(started_when).fetchone()[0]:
                break
            time.sleep(0.02)
        time.sleep(0.3)
    crash()
    thread.join()
    return outcome


def test_a_crash_during_a_bulk_ingest_leaves_no_partial_rows(database, source):
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS crash_lib")
        c.execute("CREATE TABLE crash_lib (id bigserial PRIMARY KEY, label text, fps real, joints real[],"
                  " features motion_features)")
        c.execute("CREATE TRIGGER fill BEFORE INSERT ON crash_lib FOR EACH ROW"
                  " EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
        c.execute("CREATE INDEX ON crash_lib USING gist (features)")
        c.execute("INSERT INTO crash_lib (label, fps, joints) SELECT label, fps, joints FROM crash_src")
        before = c.execute("SELECT count(*) FROM crash_lib").fetchone()[0]
    outcome = run_until_crash(
        database,
        "INSERT INTO crash_lib (label, fps, joints) SELECT label, fps, motion_variation(joints, g)"
        " FROM crash_src, generate_series(1, 400) g",
        "SELECT count(*) > 0 FROM pg_stat_activity WHERE query LIKE 'INSERT INTO crash_lib%generate_series%'")
    assert "error" in outcome, "the ingest was still running when the server went down"
    with psycopg.connect(dbname=database, autocommit=True) as c:
        assert c.execute("SELECT count(*) FROM crash_lib").fetchone()[0] == before
        assert c.execute("SELECT count(*) FROM crash_lib WHERE features IS NULL").fetchone()[0] == 0
        by_index, by_scan = by_index_and_by_scan(
            c, "SELECT id FROM crash_lib ORDER BY features <~> (SELECT features FROM crash_src WHERE id = 3), id LIMIT 10")
        assert by_index == by_scan


def test_a_crash_during_an_index_build_leaves_no_index_and_a_rebuild_is_exact(database, source):
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS crash_big")
        c.execute("CREATE TABLE crash_big (id bigserial PRIMARY KEY, features motion_features)")
        c.execute("ALTER TABLE crash_big ALTER COLUMN features SET STORAGE main")
        c.execute("INSERT INTO crash_big (features) SELECT features FROM crash_src, generate_series(1, 2500)")
    outcome = run_until_crash(
        database, "CREATE INDEX crash_big_features ON crash_big USING gist (features)",
        "SELECT count(*) > 0 FROM pg_stat_progress_create_index")
    assert "error" in outcome, "the build had finished before the server went down"
    with psycopg.connect(dbname=database, autocommit=True) as c:
        assert c.execute("SELECT count(*) FROM pg_class WHERE relname = 'crash_big_features'").fetchone()[0] == 0
        c.execute("CREATE INDEX crash_big_features ON crash_big USING gist (features)")
        query = ("SELECT id, features <~> q.f FROM crash_big, (SELECT features f FROM crash_src WHERE id = %s) q"
                 " ORDER BY 2, 1 LIMIT 10")
        for qid in (1, 9, 17, 30):
            by_index, by_scan = by_index_and_by_scan(c, query, (qid,))
            assert by_index == by_scan, qid
