"""Concurrent trigger ingest, top-10 queries through the index and retrains, for a bounded time,
on one database, and the check of what they left: every row inserted is there once with its
features, one model is active, and the index returns what a sequential scan returns. The tests run
it for a few seconds (tests/test_load_and_crash.py); bench/load.py runs it for a minute."""

import pathlib
import sys
import tempfile
import threading
import time

import psycopg

from conftest import by_index_and_by_scan

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

LIBRARY = "load_library"
SOURCE = "load_source"


def prepare(dbname, source_table=None):
    """A source of clips and an empty library with the ingest trigger and a GiST index."""
    with psycopg.connect(dbname=dbname, autocommit=True) as c:
        c.execute(f"DROP TABLE IF EXISTS {LIBRARY}, {SOURCE}")
        if source_table:
            c.execute(f"CREATE TABLE {SOURCE} AS SELECT row_number() OVER (ORDER BY id) AS id, label, fps, joints"
                      f" FROM {source_table}")
        else:
            import generate_motions
            import load_motions
            folder = pathlib.Path(tempfile.mkdtemp(prefix="pgm-load-"))
            generate_motions.generate(folder, per_class=8, seed=31)
            with open(folder / "log", "w") as log:
                load_motions.load(c, [folder], table=f"{SOURCE}_raw", labels=[folder / "labels.tsv"], out=log)
            c.execute(f"CREATE TABLE {SOURCE} AS SELECT row_number() OVER (ORDER BY id) AS id, label, fps, joints"
                      f" FROM {SOURCE}_raw")
            c.execute(f"DROP TABLE {SOURCE}_raw")
        c.execute(f"CREATE TABLE {LIBRARY} (id bigserial PRIMARY KEY, name text UNIQUE NOT NULL, label text,"
                  " fps real, joints real[], features motion_features)")
        c.execute(f"CREATE TRIGGER fill BEFORE INSERT OR UPDATE ON {LIBRARY} FOR EACH ROW"
                  " EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
        # Enough rows that retraining has classes to learn from from the first second.
        c.execute(f"INSERT INTO {LIBRARY} (name, label, fps, joints) SELECT 'seed ' || id, label, fps, joints FROM {SOURCE}")
        c.execute(f"CREATE INDEX {LIBRARY}_features ON {LIBRARY} USING gist (features)")
        return c.execute(f"SELECT count(*) FROM {SOURCE}").fetchone()[0]


def run(dbname, seconds=60.0, ingesters=2, queriers=2, retrainers=1, source_table=None):
    with psycopg.connect(dbname=dbname, autocommit=True) as c:
        was_active = c.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()
    sources = prepare(dbname, source_table)
    deadline = time.monotonic() + seconds
    counts = {"ingest": 0, "query": 0, "retrain": 0}
    inserted = []
    errors = []
    lock = threading.Lock()

    def worker(kind, index):
        try:
            with psycopg.connect(dbname=dbname, autocommit=True) as c:
                k = 0
                while time.monotonic() < deadline:
                    k += 1
                    if kind == "ingest":
                        name = f"ingest {index}-{k}"
                        c.execute(f"INSERT INTO {LIBRARY} (name, label, fps, joints)"
                                  f" SELECT %s, label, fps, motion_variation(joints, %s) FROM {SOURCE} WHERE id = %s",
                                  (name, k, 1 + (k * 7 + index) % sources))
                        with lock:
                            inserted.append(name)
                    elif kind == "query":
                        rows = c.execute(f"SELECT id FROM {LIBRARY} ORDER BY features <~>"
                                         f" (SELECT features FROM {LIBRARY} WHERE name = %s) LIMIT 10",
                                         (f"seed {1 + (k * 11 + index) % sources}",)).fetchall()
                        assert len(rows) == 10
                    else:
                        c.execute(f"CALL motion_retrain('{LIBRARY}', 'features', 'label', pairs => 400,"
                                  f" min_leaf => 5, seed => %s, activate => true)", (k,))
                    with lock:
                        counts[kind] += 1
        except Exception as e:  # noqa: BLE001 - every failure is reported
            with lock:
                errors.append(f"{kind} {index}: {type(e).__name__}: {e}")

    threads = [threading.Thread(target=worker, args=(kind, i))
               for kind, n in (("ingest", ingesters), ("query", queriers), ("retrain", retrainers)) for i in range(n)]
    started = time.monotonic()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.monotonic() - started

    with psycopg.connect(dbname=dbname, autocommit=True) as c:
        names = [r[0] for r in c.execute(f"SELECT name FROM {LIBRARY} WHERE name LIKE 'ingest %'")]
        missing_features = c.execute(f"SELECT count(*) FROM {LIBRARY} WHERE features IS NULL").fetchone()[0]
        active = c.execute("SELECT count(*) FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0]
        mismatches = 0
        query = (f"SELECT id, features <~> q.f FROM {LIBRARY}, (SELECT features f FROM {LIBRARY} WHERE name = %s) q"
                 " ORDER BY 2, 1 LIMIT 10")
        for k in range(1, sources + 1, max(1, sources // 20)):
            by_index, by_scan = by_index_and_by_scan(c, query, (f"seed {k}",))
            mismatches += by_index != by_scan
        # Leave the models as they were: the one active before, none of the load's.
        if was_active:
            c.execute("SELECT motion.activate_model(%s)", was_active)
        c.execute("DELETE FROM motion.models WHERE source LIKE %s AND NOT is_active", (f"{LIBRARY} %",))
        c.execute(f"DROP TABLE {LIBRARY}, {SOURCE}")
    report = {
        "seconds": round(elapsed, 1),
        "workers": {"ingest": ingesters, "query": queriers, "retrain": retrainers},
        "transactions": counts,
        "per_second": {k: round(v / elapsed, 1) for k, v in counts.items()},
        "errors": errors,
        "rows_inserted": len(inserted),
        "rows_found": len(names),
        "rows_lost": len(set(inserted) - set(names)),
        "rows_duplicated": len(names) - len(set(names)),
        "rows_without_features": missing_features,
        "active_models": active,
        "index_mismatches": mismatches,
    }
    return report
