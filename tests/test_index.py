"""The GiST index for ORDER BY features <~> q LIMIT k: the same answers as a sequential scan, for
queries drawn from the library and for new clips (of performers the library does not hold), through
inserts, updates, deletes, VACUUM, REINDEX, CREATE INDEX CONCURRENTLY, a build by inserts as well as
the sorted one, a retrain (also one whose tree rejects the matches) and a crash, for one scan
rescanned with other queries and for a cursor fetched across a model's activation; used by the
planner, also under WHERE filters."""

import subprocess

import psycopg
import pytest

from conftest import ROOT, load_generated, restore_default_model, store_rejecting_model

K = 10


@pytest.fixture(scope="module")
def library(database, tmp_path_factory):
    """Generated clips plus variations (time warp, noise, mirror; label kept): about 360 rows; and
    new clips, `idx_new`, of other generated performers, neither they nor variations of them in
    the library."""
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS idx")
        load_generated(c, tmp_path_factory.mktemp("idx"), "idx_src", per_class=10, seed=23)
        load_generated(c, tmp_path_factory.mktemp("idx_new"), "idx_new", per_class=3, seed=71)
        c.execute("CREATE TABLE idx (id bigserial PRIMARY KEY, label text, joints real[], fps real, features motion_features)")
        c.execute("CREATE TRIGGER fill BEFORE INSERT OR UPDATE ON idx FOR EACH ROW "
                  "EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
        c.execute("INSERT INTO idx (label, joints, fps) SELECT label, joints, fps FROM idx_src")
        c.execute("INSERT INTO idx (label, joints, fps) SELECT label, motion_variation(joints, v, v % 2 = 0), fps"
                  " FROM idx_src, generate_series(1, 5) v")
        c.execute("CREATE INDEX idx_features ON idx USING gist (features)")
        c.execute("ANALYZE idx")
    yield
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS idx_src, idx_new, idx")
        restore_default_model(c)


QUERY = ("SELECT id, features <~> (SELECT features FROM {source} WHERE id = %s) AS d FROM idx {where}"
         " ORDER BY d LIMIT %s")


def nearest(conn, qid, index, where="", k=K, source="idx_src"):
    conn.execute(f"SET enable_indexscan = {'on' if index else 'off'}")
    conn.execute(f"SET enable_bitmapscan = {'on' if index else 'off'}")
    try:
        return conn.execute(QUERY.format(where=where, source=source), (qid, k)).fetchall()
    finally:
        conn.execute("RESET enable_indexscan")
        conn.execute("RESET enable_bitmapscan")


def assert_same_answers(conn, queries, where="", source="idx_src"):
    for qid in queries:
        a, b = nearest(conn, qid, True, where, source=source), nearest(conn, qid, False, where, source=source)
        assert [d for _, d in a] == [d for _, d in b], qid
        # Ties aside, the same ids in the same order.
        by_score = lambda rows: sorted((d, i) for i, d in rows)  # noqa: E731
        cutoff = a[-1][1] if a else None
        assert [x for x in by_score(a) if x[0] != cutoff] == [x for x in by_score(b) if x[0] != cutoff], qid


def queries(conn, n=60):
    # Queries are the source clips (they stay put while the indexed table changes).
    return [r[0] for r in conn.execute("SELECT id FROM idx_src ORDER BY md5(id::text) LIMIT %s", (n,))]


def new_queries(conn, n=30):
    return [r[0] for r in conn.execute("SELECT id FROM idx_new ORDER BY md5(id::text) LIMIT %s", (n,))]


def assert_both_kinds_exact(conn, n=40):
    """Library-row queries and new clips alike: the index answers as the scan does."""
    assert_same_answers(conn, queries(conn, n))
    assert_same_answers(conn, new_queries(conn, n), source="idx_new")


def test_the_planner_uses_the_index_for_knn(conn, library):
    for source in ("idx_src", "idx_new"):
        plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + QUERY.format(where="", source=source) % (1, K)))
        assert "Index Scan using idx_features" in plan and "Order By: (features <~> $0)" in plan, plan


def test_index_answers_equal_a_sequential_scan(conn, library):
    assert_both_kinds_exact(conn, 60)


def work(conn, qids, source):
    """Exact <~> evaluations and index entries bounded per query, as motion_similarity_counters()
    reports them."""
    counters = "SELECT evaluations, index_entries FROM motion_similarity_counters()"
    before = conn.execute(counters).fetchone()
    for qid in qids:
        nearest(conn, qid, True, source=source)
    after = conn.execute(counters).fetchone()
    return [(a - b) / len(qids) for a, b in zip(after, before)]


# One statement, one index scan rescanned for each outer row: new clips as whole-body, arms and
# legs queries in turn, each rescan bringing another query (and another part's model).
LATERAL = """
    SELECT q.n, t.id, t.d FROM (
        SELECT row_number() OVER (ORDER BY md5(id::text)) AS n, features FROM idx_new
        ORDER BY md5(id::text) LIMIT 12) q
    CROSS JOIN LATERAL (
        SELECT id, features <~> (CASE q.n %% 3 WHEN 0 THEN q.features
                                              WHEN 1 THEN motion_part(q.features, 'arms')
                                              ELSE motion_part(q.features, 'legs') END) AS d
        FROM idx ORDER BY d LIMIT %s) t
    ORDER BY q.n, t.d, t.id"""


def test_a_scan_rescanned_with_other_queries_answers_each_as_a_sequential_scan(conn, library):
    plan = conn.execute("EXPLAIN (ANALYZE, FORMAT JSON) " + LATERAL, (K,)).fetchone()[0][0]["Plan"]

    def scans(node):
        here = [node] if node.get("Index Name") == "idx_features" else []
        return here + [s for child in node.get("Plans", []) for s in scans(child)]

    assert [s["Actual Loops"] for s in scans(plan)] == [12], plan
    through_index = conn.execute(LATERAL, (K,)).fetchall()
    conn.execute("SET enable_indexscan = off")
    conn.execute("SET enable_bitmapscan = off")
    try:
        scanned = conn.execute(LATERAL, (K,)).fetchall()
    finally:
        conn.execute("RESET enable_indexscan")
        conn.execute("RESET enable_bitmapscan")
    assert len(through_index) == 12 * K
    assert [(n, d) for n, _, d in through_index] == [(n, d) for n, _, d in scanned]


def test_a_cursor_answers_under_the_model_it_began_with(conn, library):
    # Each fetch of a cursor is a statement of its own but runs under the cursor's snapshot: a
    # model activated between two fetches changes nothing the cursor still returns, through the
    # index as by a scan; the transaction's next statement ranks with the new model.
    qid, k = new_queries(conn, 1)[0], 30
    select = QUERY.format(where="", source="idx_new").replace("%s", "{}").format(int(qid), k)
    plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + select))
    assert "Index Scan using idx_features" in plan, plan
    before = nearest(conn, qid, True, source="idx_new", k=k)
    with conn.transaction(force_rollback=True):
        conn.execute("DECLARE ranked NO SCROLL CURSOR FOR " + select)
        first = conn.execute("FETCH 5 FROM ranked").fetchall()
        store_rejecting_model(conn, "idx", min_leaf=10)
        rest = conn.execute("FETCH ALL FROM ranked").fetchall()
        after = nearest(conn, qid, True, source="idx_new", k=k)
    assert [d for _, d in first + rest] == [d for _, d in before]
    assert [d for _, d in after] != [d for _, d in before]


def test_the_index_computes_few_exact_distances_for_new_clips_too(conn, library):
    total = conn.execute("SELECT count(*) FROM idx").fetchone()[0]
    for qids, source in ((queries(conn, 20), "idx_src"), (new_queries(conn, 20), "idx_new")):
        evaluations, entries = work(conn, qids, source)
        # A leaf's bound is the exact trajectory distance, so the rows the executor rechecks are
        # about the k it returns, whether the query is a row of the library or not.
        assert evaluations < 3 * K, (source, evaluations, total)
        assert K <= entries < total, (source, entries, total)


def test_filters_still_return_k_rows(conn, library):
    # A filter that keeps most rows: the planner still takes the index.
    plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + QUERY.format(where="WHERE label <> 'wave'", source="idx_src") % (1, K)))
    assert "idx_features" in plan, plan
    assert_same_answers(conn, queries(conn, 20), "WHERE label <> 'wave'")
    # A selective one, through the index (forced): the scan goes on until k rows pass.
    kicks = conn.execute("SELECT count(*) FROM idx WHERE label = 'kick'").fetchone()[0]
    assert kicks >= K
    conn.execute("SET enable_seqscan = off")
    try:
        plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + QUERY.format(where="WHERE label = 'kick'", source="idx_src") % (1, K)))
        assert "idx_features" in plan, plan
        for qid in queries(conn, 20):
            rows = nearest(conn, qid, True, "WHERE label = 'kick'")
            assert len(rows) == K
        # Asking for more than qualify gives every qualifying row.
        assert len(nearest(conn, 1, True, "WHERE label = 'kick'", k=kicks + 50)) == kicks
    finally:
        conn.execute("RESET enable_seqscan")
    assert_same_answers(conn, queries(conn, 20), "WHERE label = 'kick'")


def test_answers_stay_exact_through_updates_deletes_and_vacuum(conn, library):
    conn.execute("DELETE FROM idx WHERE id % 7 = 3")
    conn.execute("UPDATE idx SET joints = motion_variation(joints, id, false) WHERE id % 11 = 5")
    conn.execute("INSERT INTO idx (label, joints, fps) SELECT label, motion_variation(joints, 99, true), fps FROM idx_src LIMIT 30")
    assert_both_kinds_exact(conn)
    conn.execute("VACUUM idx")
    assert_both_kinds_exact(conn)


def test_answers_stay_exact_after_reindex_and_a_concurrent_build(conn, library):
    conn.execute("REINDEX INDEX idx_features")
    assert_both_kinds_exact(conn, 30)
    conn.execute("DROP INDEX idx_features")
    conn.execute("CREATE INDEX CONCURRENTLY idx_features ON idx USING gist (features)")
    assert conn.execute("SELECT indisvalid FROM pg_index WHERE indexrelid = 'idx_features'::regclass").fetchone()[0]
    assert_both_kinds_exact(conn, 30)


def test_a_sorted_build_is_smaller_than_a_build_by_inserts_and_answers_alike(conn, library):
    # CREATE INDEX sorts the rows (the class's sort support) and packs them into full pages;
    # buffering = on makes Postgres insert them instead, through penalty and picksplit (by way of
    # buffers), as it builds an index whose class has no sort support, which leaves pages about
    # half full.
    size = "SELECT pg_relation_size('idx_features')"
    conn.execute("REINDEX INDEX idx_features")
    sorted_pages = conn.execute(size).fetchone()[0] // 8192
    conn.execute("DROP INDEX idx_features")
    conn.execute("CREATE INDEX idx_features ON idx USING gist (features) WITH (buffering = on)")
    try:
        inserted_pages = conn.execute(size).fetchone()[0] // 8192
        assert sorted_pages < 0.8 * inserted_pages, (sorted_pages, inserted_pages)
        assert_both_kinds_exact(conn, 30)
    finally:
        conn.execute("DROP INDEX idx_features")
        conn.execute("CREATE INDEX idx_features ON idx USING gist (features)")
    assert conn.execute(size).fetchone()[0] // 8192 == sorted_pages


def test_a_build_that_spills_to_disk_orders_the_rows_as_one_in_memory(conn, library):
    # More keys than maintenance_work_mem holds: the sort writes sorted runs to disk and merges them
    # by the full comparison alone (PostgreSQL drops the abbreviated keys there), which must lay the
    # rows out as the sort in memory does, or pages would mix motions and a scan bound more boxes.
    conn.execute("CREATE TABLE idx_spill AS SELECT i.features FROM idx i, generate_series(1, 8)")
    conn.execute("ANALYZE idx_spill")
    qids = new_queries(conn, 20)
    top = "SELECT features <~> (SELECT features FROM idx_new WHERE id = %s) AS d FROM idx_spill ORDER BY d LIMIT 10"

    def build(memory):
        notices = []

        def keep(diagnostic):
            notices.append(diagnostic.message_primary or "")
        conn.add_notice_handler(keep)
        conn.execute(f"SET maintenance_work_mem = '{memory}'")
        conn.execute("SET trace_sort = on")
        conn.execute("SET client_min_messages = log")
        try:
            conn.execute("CREATE INDEX idx_spill_features ON idx_spill USING gist (features)")
        finally:
            for setting in ("maintenance_work_mem", "trace_sort", "client_min_messages"):
                conn.execute(f"RESET {setting}")
            conn.remove_notice_handler(keep)
        before = conn.execute("SELECT index_entries FROM motion_similarity_counters()").fetchone()[0]
        answers = [[d for (d,) in conn.execute(top, (q,))] for q in qids]
        entries = conn.execute("SELECT index_entries FROM motion_similarity_counters()").fetchone()[0] - before
        conn.execute("DROP INDEX idx_spill_features")
        # trace_sort's last line of a sort: "internal sort of worker -1 ended, ..." or "external ...".
        sorts = [n.split(" of worker")[0] for n in notices if " of worker " in n and " ended" in n]
        return sorts, entries, answers

    try:
        in_memory = build("256MB")
        spilled = build("1MB")
    finally:
        conn.execute("DROP TABLE idx_spill")
    assert in_memory[0] == ["internal sort"] and spilled[0] == ["external sort"], (in_memory[0], spilled[0])
    # The same tree, so every query bounds the same entries; and the same answers.
    assert spilled[1] == in_memory[1] > 0
    assert spilled[2] == in_memory[2]


def test_answers_stay_exact_after_a_retrain(conn, library):
    conn.execute("CALL motion_retrain('idx', 'features', 'label', pairs => 800, min_leaf => 10, seed => 3, activate => true)")
    assert_both_kinds_exact(conn, 60)
    # A retrain never touches the index: its keys hold no model.
    plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + QUERY.format(where="", source="idx_src") % (1, K)))
    assert "idx_features" in plan


def test_answers_stay_exact_when_the_tree_rejects_the_matches(conn, library):
    # A tree learnt on the library, then made to reject every pair: every leaf calls its pairs
    # dissimilar. The answers are then rejected pairs, ranked by their trajectories behind a
    # penalty of how sure their leaf is, which the index's trajectory bound knows nothing of.
    store_rejecting_model(conn, "idx", min_leaf=10)
    qids = new_queries(conn, 30)
    answers = [nearest(conn, qid, True, source="idx_new") for qid in qids]
    assert len(qids) >= 15 and all(len(rows) == K for rows in answers)
    similar = conn.execute("SELECT bool_or(motion_similar(n.features, q.features)) FROM idx_new n, idx_new q"
                           " WHERE q.id = ANY(%s)", (qids,)).fetchone()[0]
    assert similar is False
    assert_both_kinds_exact(conn, 30)
    restore_default_model(conn)


def test_answers_stay_exact_after_a_crash(database, library):
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("INSERT INTO idx (label, joints, fps) SELECT label, motion_variation(joints, 7, false), fps FROM idx_src LIMIT 40")
    # The last inserts live only in the WAL when the server dies.
    subprocess.run(["bash", str(ROOT / "tools" / "cluster.sh"), "crash"], check=True, capture_output=True)
    with psycopg.connect(dbname=database, autocommit=True) as c:
        assert c.execute("SELECT count(*) FROM idx").fetchone()[0] > 0
        assert_both_kinds_exact(c)


def within(conn, qid, radius, index):
    conn.execute(f"SET enable_indexscan = {'on' if index else 'off'}")
    conn.execute(f"SET enable_bitmapscan = {'on' if index else 'off'}")
    try:
        sql = ("SELECT id FROM idx WHERE motion_within(features, (SELECT features FROM idx_src WHERE id = %s), %s)"
               " ORDER BY id")
        plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + sql % (qid, radius)))
        return [r[0] for r in conn.execute(sql, (qid, radius))], plan
    finally:
        conn.execute("RESET enable_indexscan")
        conn.execute("RESET enable_bitmapscan")


def test_a_radius_query_uses_the_index_and_matches_the_operator(conn, library):
    for qid in queries(conn, 15):
        for radius in (0.05, 0.15, 0.3, 1.5):
            through_index, plan = within(conn, qid, radius, True)
            assert "idx_features" in plan, plan
            scanned, plan = within(conn, qid, radius, False)
            assert "idx_features" not in plan
            assert through_index == scanned, (qid, radius)
            exact = [r[0] for r in conn.execute(
                "SELECT id FROM idx WHERE features <~> (SELECT features FROM idx_src WHERE id = %s) < %s ORDER BY id",
                (qid, radius))]
            assert through_index == exact
    # The operator form, with an explicit radius value.
    n = conn.execute("SELECT count(*) FROM idx WHERE features <~| ROW((SELECT features FROM idx_src LIMIT 1), 1.5)::motion_radius").fetchone()[0]
    assert n > 0
