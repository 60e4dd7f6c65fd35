"""The per-joint distance, the learnt tree in its tables, retraining, and the cascaded <~>
operator with its explanation, end to end."""

import os
import pathlib
import re
import subprocess
import threading

import psycopg
import pytest

from conftest import load_generated, restore_default_model, sqlstate_of, store_rejecting_model


@pytest.fixture(scope="module")
def motions(database, tmp_path_factory):
    """36 generated clips of six classes in a table `sim`."""
    with psycopg.connect(dbname=database, autocommit=True) as c:
        load_generated(c, tmp_path_factory.mktemp("sim"), "sim", per_class=6, seed=11)
        ids = [r[0] for r in c.execute("SELECT id FROM sim ORDER BY id")]
    yield ids
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE sim")
        restore_default_model(c)


def test_a_default_model_is_installed_and_active(conn):
    row = conn.execute("SELECT model_id, tree_leaves, source FROM motion.models WHERE is_active AND part IS NULL").fetchone()
    assert row[0] == 1 and row[1] >= 2 and "default model" in row[2]
    order = conn.execute("SELECT motion_tree_order()").fetchone()[0]
    assert sorted(order) == sorted(["lhip", "rhip", "lknee", "rknee", "lankle", "rankle", "ltoe", "rtoe", "chest",
                                    "head", "lshoulder", "rshoulder", "lelbow", "relbow", "lwrist", "rwrist"])


def test_the_operator_is_symmetric_and_every_clip_is_its_own_nearest_neighbour(conn, motions):
    rows = conn.execute("SELECT a.id, b.id, a.features <~> b.features, b.features <~> a.features"
                        " FROM sim a, sim b").fetchall()
    assert len(rows) == len(motions) ** 2
    for a, b, ab, ba in rows:
        assert ab == ba, (a, b)
        assert ab >= 0
        if a == b:
            assert ab == 0
    for i in motions:
        nearest = conn.execute("SELECT id FROM sim ORDER BY features <~> (SELECT features FROM sim WHERE id = %s), id LIMIT 1",
                               (i,)).fetchone()[0]
        assert nearest == i


def test_similar_motions_come_first(conn, motions):
    # Over the generated classes, the nearest other clip is usually of the same class.
    hits = conn.execute("""
        SELECT count(*) FILTER (WHERE q.label = n.label), count(*) FROM sim q
        CROSS JOIN LATERAL (SELECT label FROM sim g WHERE g.id <> q.id
                            ORDER BY g.features <~> q.features LIMIT 1) n""").fetchone()
    assert hits[0] >= 0.8 * hits[1], hits


def test_explain_agrees_with_the_operator(conn, motions):
    rows = conn.execute("SELECT a.features <~> b.features, motion_explain(a.features, b.features),"
                        " motion_similar(a.features, b.features) FROM sim a, sim b WHERE a.id % 5 = 0").fetchall()
    assert {similar for *_, similar in rows} == {True, False}
    for score, explain, similar in rows:
        assert explain["score"] == score
        compared = [n["joint"] for n in explain["nodes"]]
        assert explain["joints_compared"] == len(compared)
        assert len(compared) + len(explain["joints_not_compared"]) == 16
        assert set(compared).isdisjoint(explain["joints_not_compared"])
        for n in explain["nodes"]:
            assert (n["distance"] <= n["threshold"]) == (n["branch"] == "similar")
        assert explain["similar"] == similar
        # Every pair's score is its trajectory's, raised where the tree rejects it.
        t = explain["trajectory_distance"]
        assert score >= t / (1 + t) and (score == t / (1 + t)) == explain["similar"]


def test_joint_distance_is_bounded_symmetric_and_zero_on_itself(conn, motions):
    rows = conn.execute("SELECT motion_joint_distance(a.features, b.features, 'rwrist'),"
                        " motion_joint_distance(b.features, a.features, 'rwrist'), a.id = b.id"
                        " FROM sim a, sim b WHERE a.id % 3 = 0").fetchall()
    for ab, ba, same in rows:
        assert 0 <= ab <= 1 and ab == ba
        assert (ab == 0) if same else True
    state, message = sqlstate_of(conn, "SELECT motion_joint_distance(a.features, a.features, 'tail') FROM sim a")
    assert state == "22023" and "unknown joint" in message


def test_the_joint_lower_bound_never_exceeds_the_distance_and_prunes(conn, motions):
    rows = conn.execute("SELECT motion_joint_lower_bound(a.features, b.features, j),"
                        " motion_joint_distance(a.features, b.features, j)"
                        " FROM sim a, sim b, unnest(ARRAY['rtoe', 'lwrist', 'head']) j WHERE a.id % 3 = 0").fetchall()
    assert all(0 <= lb <= d + 1e-12 for lb, d in rows)
    # It is worth having: against a threshold the tree could use, it settles some pairs alone.
    assert sum(lb > 0.15 for lb, _ in rows) > len(rows) // 10
    state, _ = sqlstate_of(conn, "SELECT motion_joint_lower_bound(a.features, a.features, 'tail') FROM sim a")
    assert state == "22023"


def test_the_all_joint_baseline_is_bounded_and_symmetric(conn, motions):
    rows = conn.execute("SELECT motion_distance_all(a.features, b.features), motion_distance_all(b.features, a.features)"
                        " FROM sim a, sim b WHERE a.id % 4 = 0").fetchall()
    assert all(0 <= ab <= 1 and ab == ba for ab, ba in rows)


def retrain(conn, *args):
    notices = []
    conn.add_notice_handler(lambda d: notices.append(d.message_primary))
    conn.execute(f"CALL motion_retrain('sim', 'features', 'label'{''.join(', ' + a for a in args)})")
    return notices


def test_retrain_stores_activates_and_reports_a_new_model(conn, motions):
    before = conn.execute("SELECT max(model_id) FROM motion.models").fetchone()[0]
    notices = retrain(conn, "pairs => 600", "min_leaf => 5", "activate => true")
    new = conn.execute("SELECT model_id, params, pairs, tree_nodes, tree_leaves, held_out_accuracy, motions, classes"
                       " FROM motion.models WHERE is_active AND part IS NULL").fetchone()
    assert new[0] > before
    assert new[1]["pairs"] == 600 and new[1]["min_leaf"] == 5 and new[1]["r"] == 2
    assert new[6] == 36 and new[7] == 6
    nodes = conn.execute("SELECT count(*), count(*) FILTER (WHERE joint IS NULL) FROM motion.model_nodes WHERE model_id = %s",
                         (new[0],)).fetchone()
    assert nodes == (new[3], new[4])
    message = [n for n in notices if "motion_retrain" in n][-1]
    assert re.search(r"held-out pair accuracy [01]\.\d+", message) and "joint order" in message and " s" in message
    assert "activated, as asked" in message and re.search(r"held-out precision at 10 [01]\.\d+ against [01]\.\d+", message)
    assert conn.execute("SELECT motion_tree_order()").fetchone()[0] == \
        conn.execute("SELECT joint_order FROM motion.models WHERE model_id = %s", (new[0],)).fetchone()[0]
    # The operator now answers with the new model.
    assert conn.execute("SELECT motion_explain(a.features, a.features)->>'model_id' FROM sim a LIMIT 1").fetchone()[0] == str(new[0])


def test_a_model_weighs_the_trajectory_coordinates_it_learnt_and_the_index_bound_follows(conn, motions, database):
    retrain(conn, "pairs => 600", "min_leaf => 5", "activate => true")
    model, weights = conn.execute("SELECT model_id, coordinate_weights FROM motion.models WHERE is_active AND part IS NULL").fetchone()
    # 51 weights (x, y, z of 17 points), summing to 51 times the uniform 8, not all alike.
    assert len(weights) == 51 and sum(weights) == 51 * 8 and len(set(weights)) > 1
    query = ("SELECT s.id FROM sim s ORDER BY s.features <~> (SELECT q.features FROM sim q WHERE q.id = %s), s.id"
             " LIMIT 10")
    scores = ("SELECT a.id, b.id, a.features <~> b.features FROM sim a, sim b WHERE a.id % 4 = 0 ORDER BY 1, 2")
    weighted = conn.execute(scores).fetchall()
    seq = [conn.execute(query, (q,)).fetchall() for q in (1, 8, 20)]
    conn.execute("CREATE INDEX sim_weighted ON sim USING gist (features)")
    try:
        conn.execute("SET enable_seqscan = off")
        assert "Index Scan" in "\n".join(r[0] for r in conn.execute("EXPLAIN " + query, (1,)))
        assert [conn.execute(query, (q,)).fetchall() for q in (1, 8, 20)] == seq, "the index answers as a scan does"
    finally:
        conn.execute("RESET enable_seqscan")
        conn.execute("DROP INDEX sim_weighted")
    # Stored without weights (as a model trained by an earlier release is), the same tree ranks
    # with uniform ones: other scores, from a new session (a backend keeps the models it read).
    conn.execute("UPDATE motion.models SET coordinate_weights = NULL WHERE model_id = %s", (model,))
    with psycopg.connect(dbname=database, autocommit=True) as fresh:
        uniform = fresh.execute(scores).fetchall()
        assert [r[:2] for r in uniform] == [r[:2] for r in weighted] and uniform != weighted
    # Weights that do not hold are refused, with what is wrong.
    conn.execute("UPDATE motion.models SET coordinate_weights = array_fill(9::smallint, ARRAY[51]) WHERE model_id = %s",
                 (model,))
    with psycopg.connect(dbname=database, autocommit=True) as fresh:
        with pytest.raises(psycopg.Error) as e:
            fresh.execute(scores)
        assert e.value.sqlstate == "XX001" and "summing to 459" in e.value.diag.message_primary
    restore_default_model(conn)


def test_the_same_seed_gives_the_same_tree_and_r_zero_is_id3(conn, motions):
    columns = "joint, threshold, similar_child, dissimilar_child, pairs, same_class_pairs, calls_similar"
    trees = []
    for args in (("seed => 7", "activate => false"), ("seed => 7", "activate => false"), ("seed => 7", "r => 0", "activate => false")):
        retrain(conn, "pairs => 400", "min_leaf => 5", *args)
        model = conn.execute("SELECT max(model_id) FROM motion.models").fetchone()[0]
        trees.append(conn.execute(f"SELECT {columns} FROM motion.model_nodes WHERE model_id = %s ORDER BY node_id",
                                  (model,)).fetchall())
    assert trees[0] == trees[1]
    assert conn.execute("SELECT params->>'r' FROM motion.models ORDER BY model_id DESC LIMIT 1").fetchone()[0] == "0"


def test_threshold_slack_widens_the_similar_branch_of_the_same_tree(conn, motions):
    trees = []
    for slack in (1.0, 1.5):
        retrain(conn, "pairs => 400", "min_leaf => 5", "seed => 5", f"threshold_slack => {slack}", "activate => false")
        model = conn.execute("SELECT max(model_id) FROM motion.models").fetchone()[0]
        assert conn.execute("SELECT (params->>'threshold_slack')::float8 FROM motion.models WHERE model_id = %s",
                            (model,)).fetchone()[0] == slack
        trees.append(conn.execute("SELECT joint, threshold, similar_child, dissimilar_child FROM motion.model_nodes"
                                  " WHERE model_id = %s ORDER BY node_id", (model,)).fetchall())
    (plain, slack) = trees
    assert [(j, s, d) for j, _, s, d in plain] == [(j, s, d) for j, _, s, d in slack], "the same tree"
    splits = [(p[1], w[1]) for p, w in zip(plain, slack) if p[0] is not None]
    assert splits and all(abs(w - 1.5 * p) < 1e-9 for p, w in splits)


PG_BIN = pathlib.Path(os.environ.get("PGM_PG_BIN", "/usr/lib/postgresql/15/bin"))


def test_pg_dump_and_restore_keep_the_trained_models_and_the_active_one(conn, motions, database, tmp_path):
    retrain(conn, "pairs => 400", "min_leaf => 5", "seed => 13", "activate => true")
    models_sql = "SELECT model_id, params, joint_order, tree_leaves, is_active FROM motion.models ORDER BY model_id"
    nodes_sql = "SELECT * FROM motion.model_nodes ORDER BY model_id, node_id"
    scores_sql = ("SELECT a.id, b.id, a.features <~> b.features FROM sim a, sim b"
                  " WHERE a.id % 5 = 0 AND b.id % 3 = 0 ORDER BY 1, 2")
    models, nodes, scores = (conn.execute(q).fetchall() for q in (models_sql, nodes_sql, scores_sql))
    assert [m[0] for m in models if m[4]] != [1], "a trained model is active"
    dump = tmp_path / "database.dump"
    subprocess.run([PG_BIN / "pg_dump", "--format=custom", f"--file={dump}", database], check=True)
    restored = f"{database}_restored"
    with psycopg.connect(dbname="postgres", autocommit=True) as admin:
        admin.execute(f'DROP DATABASE IF EXISTS "{restored}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{restored}"')
    try:
        subprocess.run([PG_BIN / "pg_restore", "--exit-on-error", f"--dbname={restored}", dump], check=True)
        with psycopg.connect(dbname=restored, autocommit=True) as c:
            assert c.execute(models_sql).fetchall() == models
            assert c.execute(nodes_sql).fetchall() == nodes
            assert c.execute(scores_sql).fetchall() == scores
            # The counter came back too: the next model gets a new number.
            c.execute("CALL motion_retrain('sim', 'features', 'label', pairs => 400, min_leaf => 5, activate => true)")
            assert c.execute("SELECT max(model_id) FROM motion.models").fetchone()[0] == models[-1][0] + 1
    finally:
        with psycopg.connect(dbname="postgres", autocommit=True) as admin:
            admin.execute(f'DROP DATABASE IF EXISTS "{restored}" WITH (FORCE)')


def latest_model(conn):
    return conn.execute("SELECT model_id, is_active, held_out_queries, held_out_precision_at_10,"
                        " compared_model_id, compared_precision_at_10, activation"
                        " FROM motion.models ORDER BY model_id DESC LIMIT 1").fetchone()


LEARNT = ("seed => 3",)
ONE_LEAF = ("min_leaf => 100000", "seed => 3")


def test_a_retrain_that_ranks_the_held_out_rows_worse_is_not_activated(conn, motions):
    # On these motions a tree learnt with the default parameters ranks the held-out clips better
    # (0.5: every other clip of the class in the top 10) than a one-leaf tree, which ranks by the
    # trajectory alone and misses one of those 30 (0.483). The same seed holds out the same clips,
    # so both are scored on the same queries.
    restore_default_model(conn)
    retrain(conn, *LEARNT)
    learnt, active, queries, learnt_p, compared, _, activation = latest_model(conn)
    assert active and compared == 1 and queries == 6, "one held-out clip of each of the six classes"
    assert activation == "activated: not worse than model 1 on the held-out motions"
    hints = []
    conn.add_notice_handler(lambda d: hints.append(d.message_hint or ""))
    notices = retrain(conn, *ONE_LEAF)
    model, active, _, new_p, compared, old_p, activation = latest_model(conn)
    assert not active and compared == learnt and old_p == learnt_p and new_p < old_p
    assert activation == f"not activated: worse than model {learnt} on the held-out motions, which stays active"
    assert conn.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0] == learnt
    message = [n for n in notices if "motion_retrain" in n][-1]
    assert f"model {model} not activated" in message and f"{new_p:.3f} against {old_p:.3f} for model {learnt}" in message
    assert f"SELECT motion.activate_model({model})" in hints[-1], "the hint says how to use it anyway"
    # Asked to, it activates the same tree anyway, and says so.
    retrain(conn, *ONE_LEAF, "activate => true")
    model, active, _, again, _, _, activation = latest_model(conn)
    assert active and activation == "activated, as asked" and again == new_p
    # The learnt tree is better than that one again: the check activates it.
    retrain(conn, *LEARNT)
    assert latest_model(conn)[1:2] == (True,)
    retrain(conn, *LEARNT, "activate => false")
    assert latest_model(conn)[1:2] == (False,) and latest_model(conn)[6] == "not activated, as asked"
    restore_default_model(conn)


def test_inserting_an_active_model_deactivates_the_others(conn, motions):
    retrain(conn, "pairs => 400", "min_leaf => 5", "activate => false")
    latest = conn.execute("SELECT max(model_id) FROM motion.models").fetchone()[0]
    copy = conn.execute("INSERT INTO motion.models (params, pairs, tree_nodes, tree_leaves, joint_order,"
                        " joint_weights, is_active) SELECT params, pairs, tree_nodes, tree_leaves, joint_order,"
                        " joint_weights, true FROM motion.models WHERE model_id = %s RETURNING model_id",
                        (latest,)).fetchone()[0]
    conn.execute("INSERT INTO motion.model_nodes SELECT %s, node_id, joint, threshold, similar_child,"
                 " dissimilar_child, same_class_share, pairs, same_class_pairs, calls_similar, gain"
                 " FROM motion.model_nodes WHERE model_id = %s", (copy, latest))
    assert conn.execute("SELECT array_agg(model_id) FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0] == [copy]


def test_retrain_refuses_bad_input(conn, motions):
    conn.execute("CREATE TEMP TABLE one_class AS SELECT features, 'walk'::text AS label FROM sim")
    conn.execute("CREATE TEMP TABLE few AS SELECT DISTINCT ON (label) features, label FROM sim ORDER BY label LIMIT 5")
    conn.execute("CREATE TEMP TABLE unlabelled AS SELECT features, CASE WHEN id % 7 = 0 THEN NULL ELSE label END AS label FROM sim")
    for sql, state, words in [
        ("CALL motion_retrain('one_class', 'features', 'label')", "22023", "two classes"),
        ("CALL motion_retrain('few', 'features', 'label')", "22023", "at least 10"),
        ("CALL motion_retrain('unlabelled', 'features', 'label')", "22004", "NULL"),
        ("CALL motion_retrain('sim', 'nope', 'label')", "42703", "no column"),
        ("CALL motion_retrain('sim', 'joints', 'label')", "42804", "not motion_features"),
        ("CALL motion_retrain('sim', 'features', 'label', r => 99)", "22023", "r must"),
        ("CALL motion_retrain('sim', 'features', 'label', threshold_slack => 5)", "22023", "threshold_slack must"),
        ("CALL motion_retrain('no_such_table', 'features', 'label')", "42P01", "no_such_table"),
    ]:
        before = conn.execute("SELECT count(*) FROM motion.models").fetchone()[0]
        got, message = sqlstate_of(conn, sql)
        assert got == state and words in message, message
        assert conn.execute("SELECT count(*) FROM motion.models").fetchone()[0] == before
    conn.execute("DROP TABLE one_class, few, unlabelled")


def test_without_an_active_model_the_operator_says_so(conn, motions):
    active = conn.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0]
    conn.execute("UPDATE motion.models SET is_active = false")
    try:
        state, message = sqlstate_of(conn, "SELECT a.features <~> a.features FROM sim a")
        assert state == "55000" and "no active model" in message
    finally:
        conn.execute("SELECT motion.activate_model(%s)", (active,))


def test_tree_dot_draws_the_tree(conn):
    dot = conn.execute("SELECT motion_tree_dot(1)").fetchone()[0]
    nodes = conn.execute("SELECT tree_nodes FROM motion.models WHERE model_id = 1").fetchone()[0]
    assert dot.startswith('digraph "pg_motion model 1"') and dot.count("[shape=") == nodes
    assert conn.execute("SELECT motion_tree_dot()").fetchone()[0].startswith("digraph")
    state, _ = sqlstate_of(conn, "SELECT motion_tree_dot(99999)")
    assert state == "42704"


def test_a_parallel_plan_returns_the_same_rows_as_a_serial_one(conn, motions):
    conn.execute("CREATE TABLE sim_big AS SELECT s.*, g FROM sim s, generate_series(1, 40) g")
    query = ("SELECT id, g, features <~> (SELECT features FROM sim WHERE id = %s) AS d FROM sim_big"
             " ORDER BY d, id, g LIMIT 50") % motions[3]
    try:
        conn.execute("ANALYZE sim_big")
        conn.execute("SET max_parallel_workers_per_gather = 2")
        conn.execute("SET parallel_setup_cost = 0")
        conn.execute("SET parallel_tuple_cost = 0")
        conn.execute("SET min_parallel_table_scan_size = 0")
        plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + query))
        assert "Gather" in plan, plan
        parallel = conn.execute(query).fetchall()
        conn.execute("SET max_parallel_workers_per_gather = 0")
        plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + query))
        assert "Gather" not in plan
        assert conn.execute(query).fetchall() == parallel
    finally:
        conn.execute("RESET ALL")
        conn.execute("DROP TABLE sim_big")


def test_a_retrain_beside_a_stream_of_queries_gives_no_error_and_no_mixed_result(database, motions):
    errors = []
    stop = threading.Event()

    def retrainer():
        try:
            with psycopg.connect(dbname=database, autocommit=True) as c:
                for seed in range(6):
                    c.execute(f"CALL motion_retrain('sim', 'features', 'label', pairs => 400, min_leaf => 5, seed => {seed}, activate => true)")
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)
        finally:
            stop.set()

    results = 0
    t = threading.Thread(target=retrainer)
    t.start()
    try:
        with psycopg.connect(dbname=database, autocommit=True) as c:
            while not stop.is_set() or results < 5:
                rows = c.execute("SELECT a.features <~> b.features, motion_explain(a.features, b.features)"
                                 " FROM sim a, sim b WHERE a.id % 6 = 0 AND b.id % 2 = 0").fetchall()
                models = {e["model_id"] for _, e in rows}
                assert len(models) == 1, models
                assert all(s == e["score"] for s, e in rows)
                results += 1
    finally:
        t.join()
    assert not errors, errors
    assert results >= 5


def test_model_fit_reports_how_well_the_active_model_ranks_a_labelled_table(conn, motions):
    restore_default_model(conn)
    fit = lambda *extra: conn.execute(
        "SELECT * FROM motion_model_fit('sim', 'features', 'label'" + "".join(", " + e for e in extra) + ")").fetchone()
    model, rows, classes, used, p10, same, other = fit()
    assert (model, rows, classes, used) == (1, 36, 6, 36)
    assert 0 <= p10 <= 1 and 0 <= same <= 1 and 0 <= other <= 1
    assert fit("queries => 5")[3] == 5 and fit("queries => 5") == fit("queries => 5"), "a fixed sample"
    # A model trained on this table fits it at least as well as the default does; the retrain's
    # NOTICE says when to retrain and points here.
    hints = []
    conn.add_notice_handler(lambda d: hints.append(d.message_hint or ""))
    retrain(conn, "pairs => 600", "min_leaf => 5")
    assert any("motion_model_fit" in h and "performers" in h for h in hints)
    assert fit()[4] >= p10 - 0.05
    # A tree that rejects every pair accepts no match and rejects every other pair.
    store_rejecting_model(conn, "sim", min_leaf=5)
    assert fit()[5:] == (0.0, 1.0)
    restore_default_model(conn)
    assert sqlstate_of(conn, "SELECT * FROM motion_model_fit('sim', 'features', 'label', 0)")[0] == "22023"
    assert sqlstate_of(conn, "SELECT * FROM motion_model_fit('sim', 'features', 'no_such_column')")[0] == "42703"
    assert sqlstate_of(conn, "SELECT * FROM motion_model_fit('no_such_table', 'features', 'label')")[0] == "42P01"
