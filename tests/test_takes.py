"""Long takes: motion_segments cuts a take into windows, the trigger keeps a segments table in step
with a takes table, and motion_search finds where a query clip's action happens, through the
index, with the answers a sequential scan gives."""

import numpy as np
import psycopg
import pytest

from conftest import by_index_and_by_scan, load_generated, sqlstate_of
from pg_motion import register
from pg_motion import join_clips

DURATIONS_AT_30 = [21, 30, 42, 60, 85, 120, 170, 240]  # 0.71 s to 8 s in steps of sqrt 2


@pytest.fixture(scope="module")
def clips(database, tmp_path_factory):
    """Generated clips (six classes, 30 fps) in table `take_clips`, joints as numpy arrays."""
    with psycopg.connect(dbname=database, autocommit=True) as c:
        load_generated(c, tmp_path_factory.mktemp("clips"), "take_clips", per_class=6, seed=23)
        register(c, arrays=True)
        rows = c.execute("SELECT id, label, fps, joints FROM take_clips ORDER BY id", binary=True).fetchall()
    return [dict(zip(("id", "label", "fps", "joints"), r)) for r in rows]


@pytest.fixture
def takes(conn):
    """A takes table, its segments table with a GiST index, and the trigger between them."""
    register(conn)
    conn.execute("DROP TABLE IF EXISTS t_segments, t_takes")
    conn.execute("CREATE TABLE t_takes (id bigint PRIMARY KEY, fps real NOT NULL, joints real[] NOT NULL)")
    conn.execute("CREATE TABLE t_segments (take_id bigint NOT NULL REFERENCES t_takes ON DELETE CASCADE,"
                 " start_frame integer NOT NULL, end_frame integer NOT NULL, features motion_features NOT NULL)")
    conn.execute("CREATE INDEX ON t_segments USING gist (features)")
    conn.execute("CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON t_takes FOR EACH ROW"
                 " EXECUTE FUNCTION motion_segments_trigger('t_segments', 'id', 'joints', 'fps')")
    yield conn
    conn.execute("DROP TABLE IF EXISTS t_segments, t_takes")


def names(conn):
    return conn.execute("SELECT motion_joint_names()").fetchone()[0]


def test_a_take_is_cut_into_windows_of_the_ladder_that_cover_it(conn, clips):
    take = np.concatenate([c["joints"] for c in clips[:6]])
    frames = len(take)
    register(conn)
    rows = conn.execute("SELECT start_frame, end_frame, motion_frame_count(features), motion_fps(features)"
                        " FROM motion_segments(%b, 30)", (take,)).fetchall()
    lengths = sorted({e - s for s, e, _, _ in rows})
    assert lengths == [d for d in DURATIONS_AT_30 if d <= frames]
    assert all(0 <= s < e <= frames and n == e - s and fps == 30 for s, e, n, fps in rows)
    covered = np.zeros(frames, bool)
    for s, e, _, _ in rows:
        covered[s:e] = True
    assert covered.all()
    # Windows of one duration start a third of it apart, the last one ends at the take's end.
    starts = [s for s, e, _, _ in rows if e - s == 30]
    assert starts[:3] == [0, 10, 20] and max(e for s, e, _, _ in rows if e - s == 30) == frames
    # The ladder is the caller's to choose.
    one = conn.execute("SELECT count(*), min(end_frame - start_frame), max(end_frame - start_frame)"
                       " FROM motion_segments(%b, 30, shortest_seconds => 1, longest_seconds => 1, hop => 0.5)",
                       (take,)).fetchone()
    assert one[1:] == (30, 30) and one[0] == (frames - 30) // 15 + 1 + ((frames - 30) % 15 > 0)


def test_a_window_is_the_clip_it_spans(conn, clips):
    register(conn)
    clip = clips[0]["joints"][:18]
    # A take shorter than every window is one window, with exactly the features of the clip.
    rows = conn.execute("SELECT start_frame, end_frame, features = motion_features(%b, 30)"
                        " FROM motion_segments(%b, 30)", (clip, clip)).fetchall()
    assert rows == [(0, 18, True)]
    # A window inside a take: its features differ from those of its frames alone only at its ends,
    # so the clip it spans is its nearest window.
    take = np.concatenate([c["joints"] for c in clips[:8]])
    s, e = conn.execute("SELECT start_frame, end_frame FROM motion_segments(%b, 30) WHERE end_frame - start_frame = 60"
                        " ORDER BY start_frame OFFSET 7 LIMIT 1", (take,)).fetchone()
    nearest = conn.execute("SELECT start_frame FROM motion_segments(%b, 30) WHERE end_frame - start_frame = 60"
                           " ORDER BY features <~> motion_features(%b, 30) LIMIT 1", (take, take[s:e])).fetchone()[0]
    assert nearest == s


def test_bad_takes_and_ladders_get_clear_errors(conn, clips):
    register(conn)
    take = clips[0]["joints"]
    assert sqlstate_of(conn, "SELECT * FROM motion_segments('{}'::real[], 30)")[0] == "22023"
    state, message = sqlstate_of(conn, "SELECT * FROM motion_segments(%b, 30)", (take[:1],))
    assert state == "22023" and "a take needs at least 2 frames" in message
    assert sqlstate_of(conn, "SELECT * FROM motion_segments(%b, 0)", (take,))[0] == "22023"
    bad = take.copy()
    bad[3, 4, 1] = np.nan
    assert sqlstate_of(conn, "SELECT * FROM motion_segments(%b, 30)", (bad,))[0] == "22000"
    for ladder in ["hop => 0", "hop => 2", "step => 1", "shortest_seconds => -1", "longest_seconds => 0.1",
                   "shortest_seconds => 0.01, longest_seconds => 3600, step => 1.1"]:
        assert sqlstate_of(conn, f"SELECT * FROM motion_segments(%b, 30, {ladder})", (take,))[0] == "22023", ladder
    assert conn.execute("SELECT count(*) FROM motion_segments(NULL::real[], 30)").fetchone()[0] == 0
    # What client libraries send works without casts.
    assert conn.execute("SELECT count(*) FROM motion_segments(%s, %s)", (take.astype(float).tolist(), 30.0)).fetchone()[0] > 0


def test_the_trigger_keeps_segments_in_step_with_takes(takes, clips):
    conn = takes
    take = np.concatenate([c["joints"] for c in clips[:4]])
    conn.execute("INSERT INTO t_takes VALUES (1, 30, %b), (2, 30, %b)", (take, take[:100]))
    count = lambda i: conn.execute("SELECT count(*) FROM t_segments WHERE take_id = %s", (i,)).fetchone()[0]
    expected = conn.execute("SELECT count(*) FROM motion_segments(%b, 30)", (take,)).fetchone()[0]
    assert count(1) == expected and count(2) > 0
    # A changed take is cut anew; a change elsewhere in the row leaves its segments alone.
    conn.execute("UPDATE t_takes SET joints = %b WHERE id = 1", (take[:200],))
    assert conn.execute("SELECT max(end_frame) FROM t_segments WHERE take_id = 1").fetchone()[0] == 200
    conn.execute("ALTER TABLE t_takes ADD COLUMN note text")
    ctids = conn.execute("SELECT array_agg(ctid::text ORDER BY ctid) FROM t_segments").fetchone()[0]
    conn.execute("UPDATE t_takes SET note = 'checked'")
    assert conn.execute("SELECT array_agg(ctid::text ORDER BY ctid) FROM t_segments").fetchone()[0] == ctids
    conn.execute("DELETE FROM t_takes WHERE id = 2")
    assert count(2) == 0
    # A bad take is rejected with nothing of it left behind.
    state, _ = sqlstate_of(conn, "INSERT INTO t_takes (id, fps, joints) VALUES (3, 30, %b)", (take[:1],))
    assert state == "22023" and count(3) == 0
    assert conn.execute("SELECT count(*) FROM t_takes WHERE id = 3").fetchone()[0] == 0
    # Used wrongly, the trigger says how to use it.
    conn.execute("CREATE TRIGGER wrong AFTER INSERT ON t_takes FOR EACH ROW EXECUTE FUNCTION motion_segments_trigger('t_segments')")
    state, message = sqlstate_of(conn, "INSERT INTO t_takes (id, fps, joints) VALUES (4, 30, %b)", (take,))
    assert state == "22023" and "4 to 8 arguments" in message
    conn.execute("DROP TRIGGER wrong ON t_takes")


def test_the_segments_table_is_found_beside_the_takes_table(conn, clips):
    register(conn)
    conn.execute("DROP SCHEMA IF EXISTS studio CASCADE")
    conn.execute("CREATE SCHEMA studio")
    try:
        conn.execute("CREATE TABLE studio.takes (id bigint PRIMARY KEY, fps real, joints real[])")
        conn.execute("CREATE TABLE studio.segs (take_id bigint, start_frame int, end_frame int, features motion_features)")
        conn.execute("CREATE TRIGGER cut AFTER INSERT ON studio.takes FOR EACH ROW"
                     " EXECUTE FUNCTION motion_segments_trigger('segs', 'id', 'joints', 'fps', '1', '2', '2', '0.5')")
        conn.execute("INSERT INTO studio.takes VALUES (7, 30, %b)", (clips[0]["joints"],))
        frames = len(clips[0]["joints"])
        lengths = conn.execute("SELECT array_agg(DISTINCT end_frame - start_frame) FROM studio.segs WHERE take_id = 7").fetchone()[0]
        assert lengths == [d for d in (30, 60) if d <= frames], "the trigger's ladder: 1 s and 2 s"
        hits = conn.execute("SELECT count(*) FROM motion_search('studio.segs', (SELECT features FROM take_clips LIMIT 1), 2)").fetchone()[0]
        assert hits >= 1
    finally:
        conn.execute("DROP SCHEMA studio CASCADE")


def evaluated(conn, sql, counter="evaluations"):
    """The rows of `sql` and how much of `counter` (motion_similarity_counters) it took."""
    count = f"SELECT {counter} FROM motion_similarity_counters()"
    before = conn.execute(count).fetchone()[0]
    rows = conn.execute(sql).fetchall()
    return rows, conn.execute(count).fetchone()[0] - before


def arranged(clips, skip):
    """The clips but `skip`, ordered so that no two neighbours share a class."""
    rest = [c for c in clips if c["id"] not in skip]
    out = []
    while rest:
        pick = next((i for i, c in enumerate(rest) if not out or c["label"] != out[-1]["label"]), 0)
        out.append(rest.pop(pick))
    return out


def test_search_finds_where_the_action_happens_through_the_index(takes, clips):
    conn = takes
    query_clips = {}
    for c in clips:
        query_clips.setdefault(c["label"], c)
    queries = list(query_clips.values())
    placed = arranged(clips, {q["id"] for q in queries})
    half = len(placed) // 2
    where = []
    for take_id, group in [(1, placed[:half]), (2, placed[half:])]:
        joints, spans = join_clips([c["joints"] for c in group], names(conn))
        conn.execute("INSERT INTO t_takes VALUES (%s, 30, %b)", (take_id, joints))
        where += [(take_id, s, e, c["label"]) for c, (s, e) in zip(group, spans)]
    conn.execute("ANALYZE t_segments")
    correct = 0
    for q in queries:
        sql = ("SELECT take_id, start_frame, end_frame, score FROM motion_search('t_segments',"
               f" (SELECT features FROM take_clips WHERE id = {q['id']}), 5)")
        # The search's query can be answered by the index: with sequential scans off it reads
        # index entries (a small table is scanned otherwise; bench/takes_scale.py measures a big one).
        conn.execute("SET enable_seqscan = off")
        hits, entries = evaluated(conn, sql, "index_entries")
        conn.execute("RESET enable_seqscan")
        assert entries > 0, "answered through the index"
        assert by_index_and_by_scan(conn, sql) == (hits, hits)
        assert len(hits) == 5 and [h[3] for h in hits] == sorted(h[3] for h in hits)
        for a in hits:
            for b in hits:
                assert a is b or a[0] != b[0] or a[2] <= b[1] or b[2] <= a[1], "hits do not overlap"
        take, s, e, _ = hits[0]
        overlap = [lab for t, cs, ce, lab in where if t == take and min(e, ce) - max(s, cs) >= 0.5 * (ce - cs)]
        correct += q["label"] in overlap
    assert correct >= len(queries) - 1, f"the best hit lies on the query's action for {correct} of {len(queries)}"
    # Filtered by take; frame rates may differ, durations are compared in seconds.
    q = queries[0]["id"]
    hits = conn.execute(f"SELECT take_id FROM motion_search('t_segments', (SELECT features FROM take_clips WHERE id = {q}),"
                        " 3, takes => '{2}')").fetchall()
    assert hits == [(2,)] * 3
    fast = conn.execute(f"SELECT count(*) FROM motion_search('t_segments', (SELECT motion_features(motion_resample(joints, fps, 60), 60)"
                        f" FROM take_clips WHERE id = {q}), 3)").fetchone()[0]
    assert fast == 3


def test_how_long_a_window_lasts_is_answered_by_the_index_as_by_the_rows(takes, clips):
    """`~@` through the index (its leaves know each window's duration and answer without the row)
    gives the rows a scan gives, at a range's very ends too."""
    conn = takes
    joints, _ = join_clips([c["joints"] for c in clips[:12]], names(conn))
    conn.execute("INSERT INTO t_takes VALUES (1, 30, %b)", (joints,))
    total = conn.execute("SELECT count(*) FROM t_segments").fetchone()[0]
    # Every duration of the ladder at 30 fps, exactly (frames over frame rate), and around them.
    exact = [n / 30 for n in DURATIONS_AT_30]
    ranges = [(1.0, 1.0), (exact[0], exact[0]), (exact[0], 1.0), (1.0, 2.0), (2.0000001, 3.0),
              (0.0, 100.0), (5.0, 4.0), (exact[-1], exact[-1]), (exact[-1] + 1e-9, 100.0)]
    sql = ("SELECT start_frame, end_frame FROM t_segments WHERE features ~@ ARRAY[%s, %s]::float8[]"
           " ORDER BY 1, 2")
    counts = []
    for lo, hi in ranges:
        for bitmap in ("on", "off"):
            conn.execute(f"SET enable_bitmapscan = {bitmap}")
            conn.execute("SET enable_seqscan = off")
            plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + sql, (lo, hi)))
            conn.execute("RESET enable_seqscan")
            assert "t_segments_features_idx" in plan, plan
            by_index, by_scan = by_index_and_by_scan(conn, sql, (lo, hi))
            conn.execute("RESET enable_bitmapscan")
            assert by_index == by_scan, (lo, hi, bitmap)
            assert all(lo <= (e - s) / 30 <= hi for s, e in by_scan), (lo, hi)
        counts.append(len(by_scan))
    assert counts[0] > 0 and counts[5] == total and counts[6] == 0, counts
    assert counts[7] > 0 and counts[8] == 0, counts


def test_search_edge_cases_are_documented_results(takes, clips):
    conn = takes
    joints = np.concatenate([c["joints"] for c in clips[:5]])
    conn.execute("INSERT INTO t_takes VALUES (1, 30, %b)", (joints,))
    query = f"(SELECT features FROM take_clips WHERE id = {clips[0]['id']})"
    # A query far longer than every window: no rows and a NOTICE saying why.
    notices = []
    conn.add_notice_handler(lambda d: notices.append(d.message_primary))
    long = np.concatenate([joints] * 6)
    assert conn.execute("SELECT * FROM motion_search('t_segments', motion_features(%b, 30))", (long,)).fetchall() == []
    assert any("no segment of public.t_segments lasts" in n for n in notices), notices
    # A takes filter that keeps nothing says so, rather than blaming the durations.
    notices.clear()
    assert conn.execute(f"SELECT count(*) FROM motion_search('t_segments', {query}, takes => '{{9}}')").fetchone()[0] == 0
    assert any("belongs to the 1 take id(s) asked for" in n for n in notices), notices
    assert conn.execute("SELECT count(*) FROM motion_search('t_segments', NULL)").fetchone()[0] == 0
    for bad in ["k => 0", "k => 100000", "k => 2147483647", "k => NULL", "length_ratio => 0.5"]:
        assert sqlstate_of(conn, f"SELECT * FROM motion_search('t_segments', {query}, {bad})")[0] == "22023", bad
    assert sqlstate_of(conn, f"SELECT * FROM motion_search('no_such_table', {query})")[0] == "42P01"
    # More hits asked for than the take holds: every non-overlapping window there is.
    hits = conn.execute(f"SELECT start_frame, end_frame FROM motion_search('t_segments', {query}, 1000)").fetchall()
    assert 0 < len(hits) < 1000


def test_the_readme_tables_follow_a_take_whose_id_or_joints_change(conn, clips):
    """The README's takes and segments tables (a primary key over each window, a foreign key that
    cascades updates and deletes): a new id moves the take's segments, new joints cut it anew
    under its id, a delete takes its segments along; and the same without the foreign key."""
    register(conn)
    take = np.concatenate([c["joints"] for c in clips[:4]])
    for foreign_key in (True, False):
        conn.execute("DROP TABLE IF EXISTS r_segments, r_takes")
        conn.execute("CREATE TABLE r_takes (id bigint PRIMARY KEY, name text, fps real NOT NULL, joints real[] NOT NULL)")
        reference = "REFERENCES r_takes ON UPDATE CASCADE ON DELETE CASCADE" if foreign_key else ""
        conn.execute(f"CREATE TABLE r_segments (take_id bigint NOT NULL {reference}, start_frame integer NOT NULL,"
                     " end_frame integer NOT NULL, features motion_features NOT NULL,"
                     " PRIMARY KEY (take_id, start_frame, end_frame))")
        conn.execute("CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON r_takes FOR EACH ROW"
                     " EXECUTE FUNCTION motion_segments_trigger('r_segments', 'id', 'joints', 'fps')")
        conn.execute("INSERT INTO r_takes VALUES (1, 'a', 30, %b), (2, 'b', 30, %b)", (take, take[:90]))
        windows = lambda i: conn.execute("SELECT array_agg(ARRAY[start_frame, end_frame] ORDER BY start_frame, end_frame)"
                                         " FROM r_segments WHERE take_id = %s", (i,)).fetchone()[0]
        first = windows(1)
        conn.execute("UPDATE r_takes SET id = 7 WHERE id = 1")
        assert windows(7) == first and windows(1) is None, foreign_key
        conn.execute("UPDATE r_takes SET id = 8, joints = joints[1:120] WHERE id = 7")
        assert windows(7) is None and max(e for _, e in windows(8)) == 120, foreign_key
        conn.execute("DELETE FROM r_takes WHERE id = 8")
        assert conn.execute("SELECT array_agg(DISTINCT take_id) FROM r_segments").fetchone()[0] == [2], foreign_key
    conn.execute("DROP TABLE r_segments, r_takes")


def test_a_quoted_segments_table_name_with_a_dot_is_one_name(conn, clips):
    register(conn)
    conn.execute("DROP SCHEMA IF EXISTS studio CASCADE")
    conn.execute("CREATE SCHEMA studio")
    conn.execute("CREATE TABLE studio.takes (id bigint PRIMARY KEY, fps real, joints real[])")
    conn.execute('CREATE TABLE studio."cut.segments" (take_id bigint, start_frame int, end_frame int, features motion_features)')
    conn.execute("""CREATE TRIGGER cut AFTER INSERT ON studio.takes FOR EACH ROW
                    EXECUTE FUNCTION motion_segments_trigger('"cut.segments"', 'id', 'joints', 'fps')""")
    try:
        conn.execute("INSERT INTO studio.takes VALUES (1, 30, %b)", (clips[0]["joints"],))
        assert conn.execute('SELECT count(*) FROM studio."cut.segments"').fetchone()[0] > 0
        # A name the trigger cannot find is an error that names it, and nothing is stored.
        conn.execute("""CREATE TRIGGER lost AFTER INSERT ON studio.takes FOR EACH ROW
                        EXECUTE FUNCTION motion_segments_trigger('"cut"."segments"', 'id', 'joints', 'fps')""")
        state, message = sqlstate_of(conn, "INSERT INTO studio.takes VALUES (2, 30, %b)", (clips[0]["joints"],))
        assert state == "3F000" and 'schema "cut" does not exist' in message, message
    finally:
        conn.execute("DROP SCHEMA studio CASCADE")


def test_a_ladder_that_cannot_be_stored_is_refused_before_the_take_is_read(conn, clips):
    register(conn)
    take = np.concatenate([c["joints"] for c in clips[:3]])
    take[5, 3, 1] = np.nan
    # Windows longer than a value may be: refused from the take's length alone (54000), before
    # its values are read (which would find the NaN, 22000). (A ladder too fine for a take is
    # refused the same way: src/method/segments.rs tests it on a take of a million frames.)
    state, message = sqlstate_of(conn, "SELECT count(*) FROM motion_segments(%b, 120, 1200, 1200)", (np.concatenate([take] * 600),))
    assert state == "54000" and "a motion_features value may hold" in message, message
    state, _ = sqlstate_of(conn, "SELECT count(*) FROM motion_segments(%b, 30)", (take,))
    assert state == "22000"


def test_the_hits_of_a_large_k_never_overlap(takes, clips):
    conn = takes
    joints = np.concatenate([c["joints"] for c in clips[:12]])
    conn.execute("INSERT INTO t_takes VALUES (1, 30, %b), (2, 30, %b)", (joints, joints[::-1].copy()))
    query = f"(SELECT features FROM take_clips WHERE id = {clips[3]['id']})"
    hits = conn.execute(f"SELECT take_id, start_frame, end_frame, score FROM motion_search('t_segments', {query}, 10000,"
                        " length_ratio => 100)").fetchall()
    assert len(hits) > 20
    assert [h[3] for h in hits] == sorted(h[3] for h in hits)
    for take in (1, 2):
        spans = sorted((s, e) for t, s, e, _ in hits if t == take)
        assert all(e1 <= s2 for (_, e1), (s2, _) in zip(spans, spans[1:])), take
    # Every window left out overlaps a better hit of its take.
    windows = conn.execute("SELECT take_id, start_frame, end_frame FROM t_segments").fetchall()
    kept = {(t, s, e) for t, s, e, _ in hits}
    for t, s, e in windows:
        if (t, s, e) not in kept:
            assert any(ht == t and hs < e and s < he for ht, hs, he, _ in hits), (t, s, e)


def test_clips_of_other_units_are_not_joined_into_one_take(conn, clips):
    """One take is measured by one body scale: clips in centimetres beside clips in metres would
    leave the metres' windows hardly moving, so join_clips refuses them and says why."""
    a, b = clips[0]["joints"], clips[1]["joints"]
    joints, spans = join_clips([a, b * 1.5], names(conn))
    assert len(spans) == 2 and len(joints) == spans[1][1]
    with pytest.raises(ValueError, match="one unit of length") as refused:
        join_clips([a, b, a * 100], names(conn))
    assert "clip 0's legs" in str(refused.value) or "clip 1's legs" in str(refused.value)
    assert "clip 2's" in str(refused.value)


def test_a_search_reads_the_rows_its_hits_take(takes, clips):
    """A search stops reading soon after its k-th hit: the rows past it in score order are
    others' windows, and a batch read in one go would compare each of them exactly (where the
    windows the tree accepts run out, all those whose trajectory bound lies below their score)."""
    conn = takes
    joints = np.concatenate([c["joints"] for c in clips[:18]])
    conn.execute("INSERT INTO t_takes VALUES (1, 30, %b), (2, 30, %b)", (joints, joints[::-1].copy()))
    query = clips[4]
    seconds = len(query["joints"]) / query["fps"]
    fitting = conn.execute("SELECT count(*) FROM t_segments WHERE (end_frame - start_frame) / 30.0"
                           " BETWEEN %s AND %s", (seconds / 2, seconds * 2)).fetchone()[0]
    assert fitting > 256, "more windows of a fitting length than a search ever read at once"
    search = f"SELECT * FROM motion_search('t_segments', (SELECT features FROM take_clips WHERE id = {query['id']}), %s)"
    conn.execute("SET enable_seqscan = off")
    every, _ = evaluated(conn, search % 10000)
    for k in (1, 3, 10):
        hits, evaluations = evaluated(conn, search % k)
        assert hits == every[:k], "the hits of a smaller k are the first of a larger one"
        if k < 10:
            # The first hits lie on the query's own clip, each among a few overlapping windows.
            assert evaluations <= 10 * k, f"k = {k}: {evaluations} rows compared exactly"
    conn.execute("RESET enable_seqscan")


def runs_of_hits(hits, gap_ratio):
    """The runs motion_search_runs promises, from motion_search's hits: each take's hits in order
    of start, a new run where the gap after the previous hit is more than gap_ratio times the
    shorter of the two."""
    runs = []
    for take in sorted({h[0] for h in hits}):
        for t, s, e, score in sorted(h for h in hits if h[0] == take):
            last = runs[-1] if runs and runs[-1][0] == take else None
            if last and s - last[2] <= gap_ratio * min(last[4], e - s):
                runs[-1] = [take, last[1], e, last[3] + 1, e - s, min(last[5], score), score]
            else:
                runs.append([take, s, e, 1, e - s, score, score])
    runs.sort(key=lambda r: (r[5], r[0], r[1]))
    return [(t, s, e, n, score) for t, s, e, n, _, score, _ in runs]


def test_repetitions_back_to_back_are_one_run(takes, clips):
    conn = takes
    by_label = {}
    for c in clips:
        by_label.setdefault(c["label"], []).append(c)
    labels = sorted(by_label)
    repeated = by_label[labels[0]]
    query = repeated[0]
    # Between the runs, the action least like the query's (by its clips' mean score).
    far = conn.execute("SELECT c.label FROM take_clips c, take_clips q WHERE q.id = %s AND c.label <> q.label"
                       " GROUP BY c.label ORDER BY avg(c.features <~> q.features) DESC LIMIT 1",
                       (query["id"],)).fetchone()[0]
    other = by_label[far]
    # Four repetitions back to back (a tenth of a second between them), another action, three more.
    group = repeated[1:5] + other[:2] + repeated[5:6] + other[2:3]
    seams = [3, 3, 3, 10, 10, 10, 10]
    joints, spans = join_clips([c["joints"] for c in group], names(conn), seams)
    conn.execute("INSERT INTO t_takes VALUES (1, 30, %b)", (joints,))
    sql = f"(SELECT features FROM take_clips WHERE id = {query['id']})"
    for gap_ratio in (0.0, 0.5, 2.0):
        hits = conn.execute(f"SELECT * FROM motion_search('t_segments', {sql}, 40)").fetchall()
        runs = conn.execute(f"SELECT * FROM motion_search_runs('t_segments', {sql}, 40, hits => 40,"
                            f" gap_ratio => {gap_ratio})").fetchall()
        assert runs == runs_of_hits(hits, gap_ratio), gap_ratio
    runs = conn.execute(f"SELECT * FROM motion_search_runs('t_segments', {sql}, 3)").fetchall()
    first, last = spans[0], spans[3]
    third = (first[1] - first[0]) / 3
    # One run holds the four repetitions whole (generated actions are alike enough for the default
    # tree to accept its neighbours' too, so it may hold more).
    assert any(s <= first[0] + third and e >= last[1] - third and n >= 4 for _, s, e, n, _ in runs), runs
    assert [r[4] for r in runs] == sorted(r[4] for r in runs)
    assert conn.execute("SELECT count(*) FROM motion_search_runs('t_segments', NULL)").fetchone()[0] == 0
    for bad in ["k => 0", "k => NULL", "k => 20000", "k => 5, hits => 4", "hits => 20000",
                "gap_ratio => -1", "gap_ratio => 'NaN'", "gap_ratio => NULL", "length_ratio => 0.5"]:
        assert sqlstate_of(conn, f"SELECT * FROM motion_search_runs('t_segments', {sql}, {bad})")[0] == "22023", bad
