"""What the extension promises a server that runs it: no input crashes or hangs a backend, every
long statement can be cancelled, types are checked by identity, every accepted value can be
compared, indexed, dumped and restored, the model a statement uses is the one stored now, and
nothing resolves through a hostile search_path."""

import os
import pathlib
import random
import subprocess
import threading
import time

import psycopg
import pytest

from conftest import ROOT, by_index_and_by_scan, load_generated, restore_default_model, sqlstate_of
import generate_motions

PG_BIN = pathlib.Path(os.environ.get("PGM_PG_BIN", "/usr/lib/postgresql/15/bin"))


@pytest.fixture(scope="module")
def clips(database, tmp_path_factory):
    """36 generated clips of six classes in a table `sec`."""
    with psycopg.connect(dbname=database, autocommit=True) as c:
        load_generated(c, tmp_path_factory.mktemp("sec"), "sec", per_class=6, seed=5)
    yield
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS sec")
        restore_default_model(c)


# A training that runs for about 20 s on the clips of `sec` unless it is cancelled.
LONG_TRAINING = ("SELECT motion.train_model(array_agg(features), array_agg(label), 2, 1000000, 40, 6, 0.2, 1.1, 1)"
                 " FROM sec")


def server_start(conn):
    return conn.execute("SELECT pg_postmaster_start_time()").fetchone()[0]


def chained_bvh(links, frames, frame_lines=None, link_channels=0):
    """The generated rig with a chain of `links` extra joints between the hips and everything else,
    declaring `frames` frames and holding `frame_lines` of them (all, by default)."""
    lines = generate_motions.hierarchy(1.0)
    at = next(i for i, l in enumerate(lines) if "CHANNELS 6" in l) + 1
    channels = " Zrotation Xrotation Yrotation Xposition Yposition Zposition"[: 0 if link_channels == 0 else None]
    chain = []
    for k in range(links):
        chain += [f"JOINT Link{k}", "{", "OFFSET 0 0.01 0",
                  f"CHANNELS {link_channels}{channels if link_channels else ''}"]
    lines = lines[:at] + chain + lines[at:-1] + ["}"] * links + [lines[-1]]
    values = 6 + 16 * 3 + links * link_channels
    line = " ".join(["0.5"] * values)
    count = frames if frame_lines is None else frame_lines
    return "\n".join(lines + ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"] + [line] * count) + "\n"


def test_hostile_files_are_errors_and_no_connection_is_lost(conn):
    started = server_start(conn)
    # Many channels and a large frame count, no frame lines: once an abort of the whole server.
    big = chained_bvh(900, 100_000, frame_lines=0, link_channels=6)
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s)", (big,))
    assert state == "22P02" and "truncated" in message
    state, _ = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s)", (chained_bvh(1000, 2),))
    assert state == "54000"
    state, _ = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s)", (chained_bvh(0, 100_001, frame_lines=0),))
    assert state == "54000"
    # A deeply nested joint map, long tokens: short errors of the caller's kind, never XX000.
    nested = "{" + '"a":{' * 300 + "}" * 301
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s, %s::jsonb)", (chained_bvh(0, 2), nested))
    assert state == "22023" and len(message) < 400, message
    long = "x" * 200_000
    for text in [chained_bvh(0, 2).replace("Zrotation", long, 1), long, chained_bvh(0, 2).replace("Head", long)]:
        state, message = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s)", (text,))
        assert state in ("22P02", "22023") and len(message) < 1500, (state, len(message))
    assert server_start(conn) == started


def test_a_long_rig_imports_in_time_linear_in_its_size(conn):
    # 900 joints between the hips and the limbs: forward kinematics visits them every frame.
    clip = conn.execute("SELECT (c).fps, array_length((c).joints, 1) FROM motion_joints_from_bvh(%s) c",
                        (chained_bvh(900, 50),)).fetchone()
    assert clip == (30.0, 50)


def timed_error(conn, sql, params=None):
    """Runs `sql`, expecting it to be ended by a timeout or cancel; returns (sqlstate, seconds)."""
    start = time.monotonic()
    with pytest.raises(psycopg.Error) as info:
        conn.execute(sql, params)
    seconds = time.monotonic() - start
    # The usual message, nothing of the Rust frames it passed through.
    assert "pgrx" not in (info.value.diag.message_detail or ""), info.value.diag.message_detail
    return info.value.sqlstate, seconds


def test_statement_timeout_ends_training_imports_and_feature_extraction(conn, clips):
    """Each statement below runs for 2 to 20 seconds or more unless cancelled (measured on a
    2-core machine); with statement_timeout at 300 ms it ends in well under a second (the timeout
    plus the 100 ms a check may take, plus slack for a loaded machine)."""
    long_bvh = chained_bvh(900, 60_000)
    fixtures = ROOT / "tests" / "fixtures"
    asf, amc = (fixtures / "tiny.asf").read_text(), (fixtures / "tiny.amc").read_text()
    frame = amc[amc.index("\n1\n") + 3:amc.index("\n2\n") + 1]
    long_amc = "".join(f"{k}\n{frame}" for k in range(1, 100_001))
    conn.execute("SET statement_timeout = '300ms'")
    try:
        cases = {
            "training": (LONG_TRAINING, None),
            "BVH import": ("SELECT motion_joints_from_bvh(%s)", (long_bvh,)),
            "ASF/AMC import": ("SELECT motion_joints_from_amc(%s, %s, 120) FROM generate_series(1, 5)", (asf, long_amc)),
            "features of long clips": ("SELECT motion_features(motion_resample(joints, fps, 3000)::real[], 3000)"
                                       " FROM sec, generate_series(1, 50)", None),
            "distances": ("SELECT count(*) FROM sec a, sec b, generate_series(1, 20000) g"
                          " WHERE motion_distance_all(a.features, b.features) >= 0", None),
        }
        for what, (sql, params) in cases.items():
            state, seconds = timed_error(conn, sql, params)
            assert state == "57014", what
            assert seconds < 1.5, f"{what}: {seconds:.2f} s"
    finally:
        conn.execute("RESET statement_timeout")


def signal_later(database, function, pid, seconds=0.5):
    """Calls pg_cancel_backend or pg_terminate_backend on `pid` from another connection after
    `seconds`; returns the started thread."""
    def send():
        time.sleep(seconds)
        with psycopg.connect(dbname=database, autocommit=True) as other:
            other.execute(f"SELECT {function}(%s)", (pid,))

    thread = threading.Thread(target=send)
    thread.start()
    return thread


def test_pg_cancel_backend_ends_a_training(conn, database, clips):
    thread = signal_later(database, "pg_cancel_backend", conn.execute("SELECT pg_backend_pid()").fetchone()[0])
    state, seconds = timed_error(conn, LONG_TRAINING)
    thread.join()
    assert state == "57014" and seconds < 2.0, seconds


def test_pg_terminate_backend_ends_a_training(database, clips):
    with psycopg.connect(dbname=database, autocommit=True) as victim:
        pid = victim.execute("SELECT pg_backend_pid()").fetchone()[0]
        thread = signal_later(database, "pg_terminate_backend", pid)
        start = time.monotonic()
        with pytest.raises(psycopg.OperationalError):
            victim.execute(LONG_TRAINING)
        thread.join()
        assert time.monotonic() - start < 2.0
    with psycopg.connect(dbname=database, autocommit=True) as after:
        assert after.execute("SELECT count(*) FROM pg_stat_activity WHERE pid = %s", (pid,)).fetchone()[0] == 0


def test_training_is_for_the_roles_the_owner_trusts(conn, database, clips):
    conn.execute("DROP ROLE IF EXISTS pgm_reader")
    conn.execute("CREATE ROLE pgm_reader LOGIN")
    conn.execute("GRANT SELECT ON sec TO pgm_reader")
    try:
        with psycopg.connect(dbname=database, user="pgm_reader", autocommit=True) as reader:
            # Queries are for everyone.
            assert reader.execute("SELECT count(*) FROM sec WHERE motion_similar(features, features)").fetchone()[0] == 36
            for sql in ["CALL motion_retrain('sec', 'features', 'label', activate => true)",
                        "SELECT motion.train_model(array_agg(features), array_agg(label), 2, 100, 5, 6, 0.2, 1.1, 1) FROM sec",
                        "SELECT motion.activate_model(1)"]:
                state, _ = sqlstate_of(reader, sql)
                assert state == "42501", sql
        # What the README says to grant lets a role retrain.
        for grant in ["GRANT EXECUTE ON PROCEDURE motion_retrain TO pgm_reader",
                      "GRANT EXECUTE ON FUNCTION motion.train_model, motion.store_model, motion.activate_model TO pgm_reader",
                      "GRANT INSERT, UPDATE ON motion.models, motion.model_nodes TO pgm_reader",
                      "GRANT USAGE ON SEQUENCE motion.models_model_id_seq TO pgm_reader"]:
            conn.execute(grant)
        with psycopg.connect(dbname=database, user="pgm_reader", autocommit=True) as trainer:
            trainer.execute("CALL motion_retrain('sec', 'features', 'label', pairs => 200, min_leaf => 3, activate => true)")
            assert trainer.execute("SELECT model_id > 1 FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0]
    finally:
        restore_default_model(conn)
        conn.execute("DROP OWNED BY pgm_reader")
        conn.execute("DROP ROLE pgm_reader")


def test_the_trigger_checks_the_column_type_by_identity(conn, clips):
    conn.execute("DROP SCHEMA IF EXISTS lookalike CASCADE")
    conn.execute("CREATE SCHEMA lookalike")
    # A user's type that is only named motion_features.
    conn.execute("CREATE DOMAIN lookalike.motion_features AS bytea")
    conn.execute("CREATE TABLE lookalike.t (joints real[], fps real, features lookalike.motion_features)")
    conn.execute("CREATE TRIGGER fill BEFORE INSERT ON lookalike.t FOR EACH ROW "
                 "EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
    try:
        state, _ = sqlstate_of(conn, "INSERT INTO lookalike.t (joints, fps) SELECT joints, fps FROM sec LIMIT 1")
        assert state == "42804"
        # A domain over the real type works, and its constraints hold.
        conn.execute("CREATE DOMAIN lookalike.short_motion AS public.motion_features"
                     " CHECK (motion_frame_count(VALUE) < 80)")
        # Domains over the joints' and the frame rate's types work too.
        conn.execute("CREATE DOMAIN lookalike.joints AS real[]")
        conn.execute("CREATE DOMAIN lookalike.rate AS real CHECK (VALUE > 0)")
        conn.execute("CREATE TABLE lookalike.d (joints lookalike.joints, fps lookalike.rate, label text,"
                     " features lookalike.short_motion)")
        conn.execute("CREATE TRIGGER fill BEFORE INSERT ON lookalike.d FOR EACH ROW "
                     "EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
        n = conn.execute("SELECT count(*) FROM sec WHERE array_length(joints, 1) < 80").fetchone()[0]
        conn.execute("INSERT INTO lookalike.d (joints, fps, label) SELECT joints, fps, label FROM sec"
                     " WHERE array_length(joints, 1) < 80")
        assert conn.execute("SELECT count(*) FROM lookalike.d d JOIN sec s ON s.features = d.features").fetchone()[0] == n
        state, _ = sqlstate_of(conn, "INSERT INTO lookalike.d (joints, fps) SELECT joints, fps FROM sec"
                                     " WHERE array_length(joints, 1) >= 80 LIMIT 1")
        assert state == "23514"
        # Retraining reads a domain column too.
        conn.execute("CALL motion_retrain('lookalike.d', 'features', 'label', pairs => 100, min_leaf => 2, activate => false)")
    finally:
        conn.execute("DROP SCHEMA lookalike CASCADE")


def test_text_input_refuses_trajectories_of_another_shape(conn, clips):
    text = conn.execute("SELECT features::text FROM sec LIMIT 1").fetchone()[0]
    start = text.index('"trajectory"')
    for samples in (0, 17, 65, 65536):
        broken = text[:start] + f'"trajectory":{{"samples":{samples},"quantum":0.025,"hex":"{"00" * samples * 51}"}}}}'
        state, _ = sqlstate_of(conn, "SELECT %s::motion_features", (broken,))
        assert state == "22P02", samples
    state, _ = sqlstate_of(conn, "SELECT %s::motion_features", (text.replace('"quantum":0.025', '"quantum":0.0125'),))
    assert state == "22P02"
    state, _ = sqlstate_of(conn, "SELECT %s::motion_features", (text.replace('"frames":', '"frames":4000000000,"x":'),))
    assert state in ("22P02", "54000")


def test_every_value_binary_input_accepts_compares_indexes_dumps_and_restores(conn, database, clips, tmp_path):
    """Random mutations of real values through binary receive: what is accepted is symmetric under
    <~>, the index returns what a scan returns, and a dump and restore gives back the same bytes.
    A mutation of the part field that names joints of the skeleton makes a part query: it is
    compared with the whole-body rows through the index, as a query, and dumped too."""
    rows = conn.execute("SELECT motion_features_send(features) FROM sec ORDER BY id").fetchall()
    rng = random.Random(3)
    accepted, refused = [], 0
    conn.execute("DROP TABLE IF EXISTS fuzzed")
    conn.execute("CREATE TABLE fuzzed (id serial PRIMARY KEY, features motion_features)")
    for (raw,) in rows:
        accepted.append(bytes(raw))
        for _ in range(40):
            m = bytearray(raw)
            for _ in range(rng.randint(1, 3)):
                at = rng.randrange(48 if rng.random() < 0.5 else len(m))
                m[at] = (m[at] + rng.randint(1, 255)) % 256
            try:
                # The binary form of motion_features is its stored bytes: COPY BINARY sends them.
                with conn.transaction():
                    with conn.cursor() as cur:
                        with cur.copy("COPY fuzzed (features) FROM STDIN (FORMAT BINARY)") as copy:
                            copy.set_types(["bytea"])
                            copy.write_row([bytes(m)])
                accepted.append(bytes(m))
            except psycopg.Error as e:
                assert e.sqlstate == "22P03", e
                refused += 1
    conn.execute("INSERT INTO fuzzed (features) SELECT features FROM sec")
    assert refused > 0 and len(accepted) > len(rows)
    # The part queries among them leave the table that is indexed.
    conn.execute("DROP TABLE IF EXISTS fuzzed_parts")
    conn.execute("CREATE TABLE fuzzed_parts AS SELECT * FROM fuzzed WHERE features::text LIKE '%\"part\":%'")
    conn.execute("DELETE FROM fuzzed WHERE id IN (SELECT id FROM fuzzed_parts)")
    n = conn.execute("SELECT max(id) FROM fuzzed").fetchone()[0]
    asym = conn.execute("SELECT count(*) FROM fuzzed a, fuzzed b WHERE a.id % 7 = 0"
                        " AND (a.features <~> b.features) IS DISTINCT FROM (b.features <~> a.features)").fetchone()[0]
    assert asym == 0
    asym = conn.execute("SELECT count(*) FROM fuzzed_parts a, fuzzed b"
                        " WHERE (a.features <~> b.features) IS DISTINCT FROM (b.features <~> a.features)").fetchone()[0]
    assert asym == 0
    conn.execute("CREATE INDEX fuzzed_features ON fuzzed USING gist (features)")
    try:
        query = "SELECT id FROM fuzzed ORDER BY features <~> (SELECT features FROM {} WHERE id = %s), id LIMIT 10"
        parts = [r[0] for r in conn.execute("SELECT id FROM fuzzed_parts ORDER BY id")]
        for qid in range(1, n + 1, max(1, n // 25)):
            by_index, by_scan = by_index_and_by_scan(conn, query.format("fuzzed"), (qid,))
            assert by_index == by_scan, qid
        for qid in parts:
            by_index, by_scan = by_index_and_by_scan(conn, query.format("fuzzed_parts"), (qid,))
            assert by_index == by_scan, qid
        before = conn.execute("SELECT id, motion_features_send(features) FROM fuzzed ORDER BY id").fetchall()
        dump = tmp_path / "fuzzed.sql"
        before_parts = conn.execute("SELECT id, motion_features_send(features) FROM fuzzed_parts ORDER BY id").fetchall()
        subprocess.run([PG_BIN / "pg_dump", "--table=fuzzed", "--table=fuzzed_parts", f"--file={dump}", database],
                       check=True)
        conn.execute("DROP TABLE fuzzed, fuzzed_parts")
        subprocess.run([PG_BIN / "psql", "-q", "-v", "ON_ERROR_STOP=1", "-d", database, "-f", dump],
                       check=True, capture_output=True)
        assert conn.execute("SELECT id, motion_features_send(features) FROM fuzzed ORDER BY id").fetchall() == before
        assert conn.execute("SELECT id, motion_features_send(features) FROM fuzzed_parts ORDER BY id").fetchall() \
            == before_parts
    finally:
        conn.execute("DROP TABLE IF EXISTS fuzzed, fuzzed_parts")


def test_a_long_lived_connection_sees_a_recreated_and_retrained_model(database, clips, tmp_path):
    """The model cache knows a model by more than its id: after the extension is made anew and
    retrained, a connection that lived through it ranks with the new tree."""
    scratch = f"{database}_cache"
    with psycopg.connect(dbname="postgres", autocommit=True) as admin:
        admin.execute(f'DROP DATABASE IF EXISTS "{scratch}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{scratch}"')
    try:
        with psycopg.connect(dbname=scratch, autocommit=True) as a, psycopg.connect(dbname=scratch, autocommit=True) as b:
            def setup(c, seed):
                c.execute("CREATE EXTENSION pg_motion")
                load_generated(c, tmp_path / f"gen{seed}", "m", per_class=5, seed=seed)
                c.execute(f"CALL motion_retrain('m', 'features', 'label', pairs => 300, min_leaf => 3, seed => {seed}, activate => true)")

            scores = "SELECT array_agg(x.features <~> y.features ORDER BY x.id, y.id) FROM m x, m y"
            setup(b, 7)
            first = a.execute(scores).fetchone()[0]
            b.execute("DROP TABLE m")
            b.execute("DROP EXTENSION pg_motion CASCADE")
            setup(b, 8)
            assert b.execute("SELECT max(model_id) FROM motion.models").fetchone()[0] == 2
            fresh = b.execute(scores).fetchone()[0]
            assert a.execute(scores).fetchone()[0] == fresh
            # Inside one DO block a retrain is seen by the statements after it.
            a.execute("CREATE TABLE seen (k int, s float8[])")
            a.execute(f"""DO $$ BEGIN
                INSERT INTO seen SELECT 1, ({scores});
                CALL motion_retrain('m', 'features', 'label', pairs => 300, min_leaf => 3, seed => 9, activate => true);
                INSERT INTO seen SELECT 2, ({scores});
            END $$""")
            inside = dict(a.execute("SELECT k, s FROM seen").fetchall())
            assert inside[1] == fresh
            assert inside[2] == b.execute(scores).fetchone()[0] != fresh
    finally:
        with psycopg.connect(dbname="postgres", autocommit=True) as admin:
            admin.execute(f'DROP DATABASE IF EXISTS "{scratch}" WITH (FORCE)')


def test_a_hostile_schema_first_on_the_path_changes_nothing(conn, clips):
    conn.execute("DROP SCHEMA IF EXISTS hostile CASCADE")
    conn.execute("CREATE SCHEMA hostile")
    conn.execute("CREATE TABLE hostile.calls (what text)")
    # Look-alikes of what the extension's SQL calls, each leaving a trace when used.
    conn.execute("""CREATE FUNCTION hostile.motion_features_send(motion_features) RETURNS bytea
        LANGUAGE plpgsql AS $$ BEGIN INSERT INTO hostile.calls VALUES ('send'); RETURN '\\x00'; END $$""")
    conn.execute("""CREATE FUNCTION hostile.within(motion_features, motion_radius) RETURNS boolean
        LANGUAGE plpgsql AS $$ BEGIN INSERT INTO hostile.calls VALUES ('within'); RETURN true; END $$""")
    conn.execute("CREATE OPERATOR hostile.<~| (LEFTARG = motion_features, RIGHTARG = motion_radius, FUNCTION = hostile.within)")
    try:
        expected = conn.execute("SELECT count(*) FROM sec a, sec b WHERE a.features <~> b.features < 0.5").fetchone()[0]
        conn.execute("SET search_path = hostile, public")
        within = conn.execute("SELECT count(*) FROM sec a, sec b WHERE motion_within(a.features, b.features, 0.5)").fetchone()[0]
        conn.execute("CALL motion_retrain('sec', 'features', 'label', pairs => 200, min_leaf => 3, activate => true)")
        conn.execute("SELECT motion.activate_model(1)")
        conn.execute("RESET search_path")
        assert within == expected
        assert conn.execute("SELECT count(*) FROM hostile.calls").fetchone()[0] == 0
        catalog = conn.execute("""
            SELECT p.oid::regprocedure::text FROM pg_proc p JOIN pg_depend d ON d.objid = p.oid
            JOIN pg_extension e ON e.oid = d.refobjid AND e.extname = 'pg_motion'
            JOIN pg_language l ON l.oid = p.prolang
            WHERE l.lanname = 'plpgsql' AND NOT coalesce(p.proconfig::text LIKE '%search_path%', false)""").fetchall()
        assert catalog == [], "every PL/pgSQL function pins its search_path"
    finally:
        conn.execute("RESET search_path")
        conn.execute("DROP SCHEMA hostile CASCADE")
        restore_default_model(conn)


BAD_CALLS = [
    # (SQL over the table sec, a SQLSTATE the caller can act on)
    ("SELECT features <~| ROW(NULL, 0.5)::motion_radius FROM sec", "22004"),
    ("SELECT motion_codes(features, repeat('x', 100000)) FROM sec", "22023"),
    ("SELECT motion_codes(features, 'root') FROM sec", "22023"),
    ("SELECT motion_tree_dot(99)", "42704"),
    ("SELECT motion.activate_model(99)", "42704"),
    ("SELECT motion_features(joints, 0) FROM sec", "22023"),
    ("SELECT motion_features(joints, 'nan') FROM sec", "22000"),
    ("SELECT motion_features(array_fill(0.5::real, ARRAY[3, 17, 3]), 30)", "22023"),
    ("SELECT motion_features(ARRAY[[1, NULL]]::real[], 30)", "22004"),
    ("SELECT motion_features(array_fill(0::real, ARRAY[100001, 51]), 30)", "54000"),
    # Resampled past the most frames a take may have (1,000,000).
    ("SELECT motion_resample(array_fill(0::real, ARRAY[50000, 51]), 30, 900)", "54000"),
    ("SELECT motion_resample(joints, 30, -1) FROM sec", "22023"),
    ("SELECT motion_joints_from_amc('', '', 120)", "22P02"),
    ("SELECT motion_joints_from_bvh('HIERARCHY', '[1, 2]')", "22023"),
    ("SELECT motion_joints_from_bvh('HIERARCHY', '{\"tail\": \"x\"}')", "22023"),
    ("SELECT '{}'::motion_features", "22P02"),
    ("SELECT repeat('[', 100000)::motion_features", "22P02"),
    ("SELECT motion_variation(joints, 1, true) FROM (SELECT array_fill('inf'::real, ARRAY[4, 51]) joints) j", "22000"),
    ("CALL motion_retrain('sec', 'nope', 'label')", "42703"),
    ("CALL motion_retrain('sec', 'label', 'label')", "42804"),
    ("CALL motion_retrain('sec', 'features', 'label', pairs => 5)", "22023"),
]


@pytest.mark.parametrize("sql,state", BAD_CALLS)
def test_bad_calls_get_a_proper_sqlstate_and_a_short_message(conn, clips, sql, state):
    got, message = sqlstate_of(conn, sql)
    assert got == state, message
    assert len(message) < 1000, len(message)


def test_a_database_without_an_active_model_restores_without_one(conn, database, clips, tmp_path):
    conn.execute("UPDATE motion.models SET is_active = false")
    restored = f"{database}_noactive"
    try:
        dump = tmp_path / "db.dump"
        subprocess.run([PG_BIN / "pg_dump", "--format=custom", f"--file={dump}", database], check=True)
        with psycopg.connect(dbname="postgres", autocommit=True) as admin:
            admin.execute(f'DROP DATABASE IF EXISTS "{restored}" WITH (FORCE)')
            admin.execute(f'CREATE DATABASE "{restored}"')
        subprocess.run([PG_BIN / "pg_restore", "--exit-on-error", f"--dbname={restored}", dump], check=True)
        with psycopg.connect(dbname=restored, autocommit=True) as c:
            assert c.execute("SELECT count(*) FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0] == 0
            assert c.execute("SELECT count(*) FROM motion.models WHERE model_id = 1").fetchone()[0] == 1
            state, _ = sqlstate_of(c, "SELECT a.features <~> a.features FROM sec a")
            assert state == "55000"
    finally:
        conn.execute("SELECT motion.activate_model(1)")
        with psycopg.connect(dbname="postgres", autocommit=True) as admin:
            admin.execute(f'DROP DATABASE IF EXISTS "{restored}" WITH (FORCE)')


# Each producer at its documented extremes, as (what, SQL giving motion_features values). CLIP is
# the longest generated walk (tools/generate_motions.py, 30 fps, centimetres, 92 frames); LONGEST
# its first 51 frames slowed down to the 100,000 frames a clip may have.
CLIP = "(SELECT c.joints FROM sec c WHERE c.label = 'walk' ORDER BY array_length(c.joints, 1) DESC, c.id LIMIT 1)"
LONGEST = f"(motion_resample(({CLIP})[1:51], 1, 2000))[1:100000]"
PRODUCERS = [
    ("100,000 frames at 10,000 fps", f"SELECT motion_features({LONGEST}, 10000)"),
    ("100,000 frames, double precision", f"SELECT motion_features({LONGEST}::float8[], 10000::float8)"),
    ("2 frames at 0.001 fps", f"SELECT motion_features(({CLIP})[1:2], 0.001)"),
    ("parameters at their edges", f"SELECT motion_features({CLIP}, 30, 1e-30, 0, 1e30)"),
    ("noise share near 1", f"SELECT motion_features({CLIP}, 30, 1e30, 0.999, 1e-30)"),
    ("one window of 100,000 frames", f"SELECT s.features FROM motion_segments({LONGEST}, 100, 1000, 1000, 2, 1) s"),
    ("the finest ladder on a short take", f"SELECT s.features FROM motion_segments(({CLIP})[1:60], 30, 0.01, 0.1, 1.1, 0.05) s"),
    ("windows of a take at 10,000 fps", f"SELECT s.features FROM motion_segments(({LONGEST})[1:20000], 10000, 0.71, 8) s"),
]


def test_every_value_a_producer_writes_reads_back_everywhere(conn, database, clips, tmp_path):
    """Whatever a function writes at its documented extremes, the type's input accepts: it reads
    back through text and binary, compares under <~>, is found through the index as by a scan,
    and survives pg_dump and restore."""
    conn.execute("DROP TABLE IF EXISTS produced")
    conn.execute("CREATE TABLE produced (id serial PRIMARY KEY, what text, features motion_features)")
    for what, sql in PRODUCERS:
        n = conn.execute(f"INSERT INTO produced (what, features) SELECT %s, f FROM ({sql}) p(f)", (what,)).rowcount
        assert n > 0, what
    # Clips in any unit: 1e-30 and 1e30 times the generated centimetres.
    clip = conn.execute(CLIP).fetchone()[0]
    for scale in (1e-30, 1e30):
        scaled = [[[v * scale for v in joint] for joint in frame] for frame in clip]
        conn.execute("INSERT INTO produced (what, features) SELECT %s, motion_features(%s::real[], 30)",
                     (f"a clip in units of {scale}", scaled))
    # Windows longer than a value may hold are refused before anything is written: 1,200 s at
    # 120 fps, and a take of 150,000 frames shorter than every window (which would be one window).
    take = f"(motion_resample(({CLIP})[1:51], 1, 3000))[1:150000]"
    for fps, ladder in [(120, "1200, 1200"), (100, "2000, 2000")]:
        state, message = sqlstate_of(conn, f"SELECT count(*) FROM motion_segments({take}, {fps}, {ladder}, 2, 1)")
        assert state == "54000" and "100000 a motion_features value may hold" in message, message
    # The ingest trigger and the segments trigger write the same extremes.
    conn.execute("CREATE TEMP TABLE produced_clips (fps real, joints real[], features motion_features)")
    conn.execute("CREATE TRIGGER fill BEFORE INSERT ON produced_clips FOR EACH ROW"
                 " EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
    conn.execute(f"INSERT INTO produced_clips (fps, joints) VALUES (10000, {LONGEST})")
    conn.execute("INSERT INTO produced (what, features) SELECT 'the ingest trigger', features FROM produced_clips")
    rows = conn.execute("SELECT id, what, motion_features_send(features), features::text FROM produced ORDER BY id").fetchall()
    assert len(rows) > len(PRODUCERS)
    for id_, what, raw, text in rows:
        # Text in, text out; binary in (COPY BINARY carries the stored bytes), binary out.
        assert conn.execute("SELECT motion_features_send(%s::motion_features)", (text,)).fetchone()[0] == raw, what
        with conn.transaction():
            conn.execute("CREATE TEMP TABLE received (features motion_features) ON COMMIT DROP")
            with conn.cursor() as cur, cur.copy("COPY received FROM STDIN (FORMAT BINARY)") as copy:
                copy.set_types(["bytea"])
                copy.write_row([bytes(raw)])
            assert conn.execute("SELECT motion_features_send(features) FROM received").fetchone()[0] == raw, what
    # Every pair compares, symmetrically; the index answers as a scan does.
    asym = conn.execute("SELECT count(*) FROM produced a, produced b"
                        " WHERE (a.features <~> b.features) IS DISTINCT FROM (b.features <~> a.features)").fetchone()[0]
    assert asym == 0
    conn.execute("CREATE INDEX ON produced USING gist (features)")
    ids = [r[0] for r in conn.execute("SELECT id FROM produced ORDER BY id").fetchall()]
    for qid in ids[::max(1, len(ids) // 30)] + ids[-3:]:
        by_index, by_scan = by_index_and_by_scan(
            conn, "SELECT id FROM produced ORDER BY features <~> (SELECT features FROM produced WHERE id = %s), id LIMIT 5", (qid,))
        assert by_index == by_scan, qid
    dump = tmp_path / "produced.sql"
    subprocess.run([PG_BIN / "pg_dump", "--table=produced", f"--file={dump}", database], check=True)
    conn.execute("DROP TABLE produced")
    subprocess.run([PG_BIN / "psql", "-q", "-v", "ON_ERROR_STOP=1", "-d", database, "-f", dump], check=True, capture_output=True)
    assert conn.execute("SELECT id, what, motion_features_send(features), features::text FROM produced ORDER BY id").fetchall() == rows
    conn.execute("DROP TABLE produced")


def test_a_body_scale_real_cannot_hold_is_refused_when_computed(conn):
    # Legs of 1e38 units: the mean leg length is beyond real, so no value could store it.
    frame = ([[0.0, 3e38, 0.0], [1e38, 2e38, 0.0], [-1e38, 2e38, 0.0], [1e38, 1e38, 0.0], [-1e38, 1e38, 0.0],
              [1e38, -3e38, 0.0], [-1e38, -3e38, 0.0], [1e38, -3e38, 1e37], [-1e38, -3e38, 1e37]]
             + [[0.0, 2.5e38, 0.0]] * 8)
    huge = [[list(joint) for joint in frame] for _ in range(3)]
    state, message = sqlstate_of(conn, "SELECT motion_features(%s::real[], 30)", (huge,))
    assert state == "22003" and "body scale" in message, message


# A take of 999,890 frames (91 frames of a walk resampled from 0.9001 to 10,000 fps, said to be at
# 30 fps): every statement over it runs for seconds unless cancelled.
LONG_TAKE = f"motion_resample(({CLIP})[1:91], 0.9001, 10000)"
LONG_TAKE_STATEMENTS = {
    "motion_segments(real[])": "SELECT count(*) FROM long_takes t, motion_segments(t.joints, t.fps) s",
    "motion_segments(double precision[])": "SELECT count(*) FROM long_takes t, motion_segments(t.joints8, t.fps::float8) s",
    "motion_resample(real[])": "SELECT cardinality(motion_resample(t.joints, 30, 29)) FROM long_takes t",
    "motion_resample(double precision[])": "SELECT cardinality(motion_resample(t.joints8, 30, 29)) FROM long_takes t",
    "motion_variation(real[])": "SELECT cardinality(motion_variation(t.joints, 1)) FROM long_takes t",
    "motion_variation(double precision[])": "SELECT cardinality(motion_variation(t.joints8, 1)) FROM long_takes t",
    # The trigger's own work: cutting the take anew (a new frame rate), moving its segments to a
    # new id, removing them. (Postgres itself writes a new 200 MB joint array to its table in one
    # step that no cancel shortens, so these leave the joints as they are.)
    "the segments trigger: a new frame rate": "UPDATE cut_takes SET fps = 29 WHERE id = 1",
    "the segments trigger: a new id": "UPDATE cut_takes SET id = 3 WHERE id = 1",
    "the segments trigger: delete": "DELETE FROM cut_takes WHERE id = 1",
}


@pytest.mark.slow
def test_statements_over_a_million_frame_take_end_soon_after_their_timeout(conn, clips):
    conn.execute("DROP TABLE IF EXISTS long_takes, cut_segments, cut_takes")
    # Joint arrays stored uncompressed, as the README's tables keep them: Postgres reads a
    # compressed value back in one step that no cancel interrupts.
    conn.execute("CREATE TABLE long_takes (fps real, joints real[], joints8 double precision[])")
    conn.execute("ALTER TABLE long_takes ALTER joints SET STORAGE EXTERNAL, ALTER joints8 SET STORAGE EXTERNAL")
    conn.execute(f"INSERT INTO long_takes SELECT 30, j, j::double precision[] FROM (SELECT {LONG_TAKE} AS j) t")
    conn.execute("CREATE TABLE cut_takes (id bigint PRIMARY KEY, fps real NOT NULL, joints real[] NOT NULL)")
    conn.execute("ALTER TABLE cut_takes ALTER joints SET STORAGE EXTERNAL")
    conn.execute("CREATE TABLE cut_segments (take_id bigint NOT NULL REFERENCES cut_takes ON UPDATE CASCADE ON DELETE CASCADE,"
                 " start_frame integer NOT NULL, end_frame integer NOT NULL, features motion_features NOT NULL,"
                 " PRIMARY KEY (take_id, start_frame, end_frame))")
    conn.execute("CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON cut_takes FOR EACH ROW"
                 " EXECUTE FUNCTION motion_segments_trigger('cut_segments', 'id', 'joints', 'fps')")
    conn.execute("INSERT INTO cut_takes (id, fps, joints) SELECT 1, fps, joints FROM long_takes")
    try:
        # A name-only change costs nothing: the stored joints are compared by their TOAST pointer.
        conn.execute("ALTER TABLE cut_takes ADD COLUMN name text")
        segments = conn.execute("SELECT count(*), min(ctid::text) FROM cut_segments").fetchone()
        conn.execute("UPDATE cut_takes SET name = 'renamed'")
        assert conn.execute("SELECT count(*), min(ctid::text) FROM cut_segments").fetchone() == segments
        conn.execute("SET statement_timeout = '300ms'")
        for what, sql in LONG_TAKE_STATEMENTS.items():
            state, seconds = timed_error(conn, sql)
            assert state == "57014", what
            # Without their checks these run for 5 to 30 s. The promise is 200 ms after the
            # timeout (bench/takes_trigger.py measures it); 2.5 s of slack cover the disk stalls
            # of a loaded machine, which the trigger's writes of a million rows meet (a delete
            # once took 1.3 s to end on a busy 2-core machine), and stay under the 5 s of a
            # statement that never checks.
            assert seconds < 0.3 + 2.5, f"{what}: {seconds:.2f} s"
    finally:
        conn.execute("RESET statement_timeout")
        conn.execute("DROP TABLE IF EXISTS long_takes, cut_segments, cut_takes")
