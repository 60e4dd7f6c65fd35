"""Queries restricted to a part of the body (motion_part): the parts listed, bad names told the
good ones, a part query through the index answering as the scan does, ranking by the part's
motion whatever the rest of the body does, a tree of its own per part (motion_retrain(part => ...)),
motion_explain and motion_model_fit per part, and part values refused as rows of an index."""

import re

import numpy as np
import psycopg
import pytest

from conftest import ROOT, by_index_and_by_scan, load_generated, restore_default_model, sqlstate_of

# The joints of the upper body, which a stitched clip takes from its upper-body clip (the root and
# legs come from the other): motion_joint_names() order.
UPPER = list(range(9, 17))
LHIP, RHIP = 1, 2


def resampled(clip, frames):
    """`clip` ((frames, 17, 3)) resampled to `frames` frames over the same extent, each position
    linearly between the two nearest source frames."""
    t = np.linspace(0, len(clip) - 1, frames)
    i = np.floor(t).astype(int)
    j = np.minimum(i + 1, len(clip) - 1)
    w = (t - i)[:, None, None]
    return clip[i] + w * (clip[j] - clip[i])


def stitched(upper, lower):
    """A clip with `upper`'s upper body on `lower`'s root and legs (both (frames, 17, 3)), as
    long as the longer (the shorter resampled to it), turned in each frame about the vertical so
    that its hips would face as `lower`'s do (bench/retrieval.rs stitches its `halves` the same
    way)."""
    n = max(len(upper), len(lower))
    upper, lower = resampled(upper, n), resampled(lower, n)
    heading = lambda c: np.arctan2(*(c[:, LHIP] - c[:, RHIP])[:, [2, 0]].T)  # noqa: E731
    turn = heading(lower) - heading(upper)
    sin, cos = np.sin(turn)[:, None], np.cos(turn)[:, None]
    rel = upper[:, UPPER] - upper[:, :1]
    out = lower.copy()
    out[:, UPPER, 0] = lower[:, :1, 0] + rel[..., 0] * cos - rel[..., 2] * sin
    out[:, UPPER, 1] = lower[:, :1, 1] + rel[..., 1]
    out[:, UPPER, 2] = lower[:, :1, 2] + rel[..., 0] * sin + rel[..., 2] * cos
    return out


@pytest.fixture(scope="module")
def halves(database, tmp_path_factory):
    """`halves`: clips stitched from generated clips of two different classes, the upper body
    from one (label `upper`) and the legs from the other (`lower`), with a GiST index; and
    `halves_new`, whole clips of other generated performers, the queries."""
    with psycopg.connect(dbname=database, autocommit=True) as c:
        load_generated(c, tmp_path_factory.mktemp("halves"), "halves_src", per_class=3, seed=31)
        load_generated(c, tmp_path_factory.mktemp("halves_new"), "halves_new", per_class=2, seed=77)
        clips = [(label, np.array(joints, dtype=np.float64), fps) for label, joints, fps in
                 c.execute("SELECT label, joints, fps FROM halves_src ORDER BY id")]
        c.execute("DROP TABLE IF EXISTS halves")
        c.execute("CREATE TABLE halves (id serial PRIMARY KEY, upper text, lower text, features motion_features)")
        with c.cursor() as cur:
            for i, (up, a, fps) in enumerate(clips):
                for j, (low, b, _) in enumerate(clips):
                    if up != low and (i + j) % 2 == 0:
                        cur.execute("INSERT INTO halves (upper, lower, features) VALUES (%s, %s, motion_features(%s::real[], %s))",
                                    (up, low, stitched(a, b).tolist(), fps))
        c.execute("CREATE INDEX halves_features ON halves USING gist (features)")
        c.execute("ANALYZE halves")
    yield
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS halves, halves_src, halves_new")
        restore_default_model(c)


def test_the_parts_are_listed_and_bad_names_say_the_good_ones(conn, walk_fixture):
    parts = conn.execute("SELECT part, joints FROM motion_part_names()").fetchall()
    # The reference's table lists them as the function does, in its order.
    section = (ROOT / "docs" / "reference.md").read_text().split("### Queries by part of the body", 1)[1]
    table = re.findall(r"^\| `(\w+)` \| ([a-z, ]+) \|$", section.split("\n### ", 1)[0], flags=re.M)
    assert [(p, j.split(", ")) for p, j in table] == parts
    assert dict(parts)["head_hands"] == ["head", "lwrist", "rwrist"]
    q = "motion_features(%s::real[], %s)"
    args = (walk_fixture["joints"], walk_fixture["fps"])
    # The value carries its part in its text, and a joint list names its joints.
    text = conn.execute(f"SELECT motion_part({q}, 'Head_Hands')::text", args).fetchone()[0]
    assert '"part":["head","lwrist","rwrist"]' in text
    text = conn.execute(f"SELECT motion_part({q}, ARRAY['rwrist', 'LWRIST'])::text", args).fetchone()[0]
    assert '"part":["lwrist","rwrist"]' in text
    assert conn.execute(f"SELECT motion_part({q}, 'legs')::text::motion_features::text = motion_part({q}, 'legs')::text",
                        args + args).fetchone()[0]
    with pytest.raises(psycopg.Error) as bad:
        conn.execute(f"SELECT motion_part({q}, 'tail')", args)
    assert bad.value.sqlstate == "22023" and "head_hands" in bad.value.diag.message_hint
    with pytest.raises(psycopg.Error) as bad:
        conn.execute(f"SELECT motion_part({q}, ARRAY['lwrist', 'lpinky'])", args)
    assert bad.value.sqlstate == "22023" and "lpinky" in str(bad.value) and "rwrist" in bad.value.diag.message_hint
    assert sqlstate_of(conn, f"SELECT motion_part({q}, ARRAY[]::text[])", args)[0] == "22023"
    assert sqlstate_of(conn, f"SELECT motion_part({q}, ARRAY['head', NULL])", args)[0] == "22004"
    # Two different parts do not compare; a part against the whole body, or against itself, does.
    state, message = sqlstate_of(conn, f"SELECT motion_part({q}, 'arms') <~> motion_part({q}, 'legs')", args + args)
    assert state == "22023" and "arms" in message and "legs" in message
    state, message = sqlstate_of(conn, f"SELECT motion_similar(motion_part({q}, 'arms'), motion_part({q}, 'legs'))",
                                 args + args)
    assert state == "22023" and "arms" in message and "legs" in message
    assert conn.execute(f"SELECT motion_part({q}, 'arms') <~> {q}", args + args).fetchone()[0] == 0.0
    assert conn.execute(f"SELECT motion_part({q}, 'arms') <~> motion_part({q}, 'arms')", args + args).fetchone()[0] == 0.0


def nearest(conn, qid, part, k=10):
    query = "(SELECT features FROM halves_new WHERE id = %s)"
    if part:
        query = f"motion_part({query}, %s)"
    return f"SELECT id, upper, lower, features <~> {query} AS d FROM halves ORDER BY d LIMIT {k}", \
        (qid, part) if part else (qid,)


def test_a_part_query_through_the_index_answers_as_the_scan(conn, halves):
    sql, params = nearest(conn, 1, "arms")
    conn.execute("SET enable_seqscan = off")
    try:
        plan = "\n".join(r[0] for r in conn.execute("EXPLAIN " + sql, params))
    finally:
        conn.execute("RESET enable_seqscan")
    assert "Index Scan using halves_features" in plan and "Order By: (features <~> motion_part($0, 'arms'::text))" in plan, plan
    qids = [r[0] for r in conn.execute("SELECT id FROM halves_new ORDER BY id")]
    for part in ("arms", "legs", "head_hands", "lower_body", None):
        for qid in qids:
            by_index, by_scan = by_index_and_by_scan(conn, *nearest(conn, qid, part))
            assert [r[3] for r in by_index] == [r[3] for r in by_scan], (part, qid)


def test_a_part_query_ranks_by_the_part_whatever_the_rest_of_the_body_does(conn, halves):
    """Each stitched clip's halves are of different classes: an arms query's nearest clips are
    those whose upper body is of its class, a legs query's those whose legs are."""
    queries = conn.execute("SELECT id, label FROM halves_new ORDER BY id").fetchall()
    share = {}
    for part, half in (("arms", 1), ("upper_body", 1), ("legs", 2), ("lower_body", 2), (None, 1), (None, 2)):
        hits = total = 0
        for qid, label in queries:
            rows = conn.execute(*nearest(conn, qid, part, k=5)).fetchall()
            hits += sum(r[half] == label for r in rows)
            total += len(rows)
        share[part, half] = hits / total
    print(share)
    for part, half in (("arms", 1), ("upper_body", 1), ("legs", 2), ("lower_body", 2)):
        assert share[part, half] >= 0.7, share
        # The whole body cannot find both halves: a part finds its own half more often.
        assert share[part, half] > share[None, half], share


def test_a_part_has_a_tree_of_its_own(conn, halves):
    notices = []
    conn.add_notice_handler(lambda d: notices.append(d.message_primary))
    whole = conn.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0]
    q = "(SELECT features FROM halves_new WHERE id = 1)"
    # Every named part comes with a default model of its own, numbered below 1 in the list's order.
    # Each is in use where its held-out check was not worse than the part's untrained ranking.
    defaults = conn.execute("SELECT m.model_id, m.part, m.is_active, m.tree_leaves > 1,"
                            " m.held_out_precision_at_10 >= m.compared_precision_at_10 FROM motion.models m"
                            " WHERE m.model_id < 1 ORDER BY m.model_id DESC").fetchall()
    names = [p for (p,) in conn.execute("SELECT part FROM motion_part_names()")]
    assert [(i, p) for i, p, *_ in defaults] == [(-k, p) for k, p in enumerate(names, start=1)]
    assert all(active == better and tree for _, _, active, tree, better in defaults), defaults
    assert sum(active for _, _, active, *_ in defaults) >= len(names) - 2, defaults
    shipped = dict((p, i) for i, p, *_ in defaults)["arms"]
    explained = conn.execute(f"SELECT motion_explain(motion_part({q}, 'arms'), features) FROM halves LIMIT 1").fetchone()[0]
    assert explained["model_id"] == shipped and explained["part"] == "arms" and explained["nodes"] != []
    # motion_similar answers with the part's tree, as motion_explain does.
    decisions = conn.execute(f"SELECT motion_similar(motion_part({q}, 'arms'), features),"
                             f" (motion_explain(motion_part({q}, 'arms'), features)->>'similar')::boolean,"
                             f" motion_similar({q}, features) FROM halves").fetchall()
    assert all(part == explain for part, explain, _ in decisions)
    assert any(part != body for part, _, body in decisions), "the arms' tree decides otherwise than the whole body's"
    fit_before = conn.execute("SELECT * FROM motion_model_fit('halves', 'features', 'upper', part => 'arms')").fetchone()
    assert fit_before[0] == shipped
    # A list of joints no model was trained for ranks by their trajectory alone, every pair accepted.
    explained = conn.execute(f"SELECT motion_explain(motion_part({q}, ARRAY['lwrist', 'rwrist']), features)"
                             " FROM halves LIMIT 1").fetchone()[0]
    assert explained["model_id"] is None and explained["part"] == "lwrist+rwrist" and explained["nodes"] == []
    conn.execute("CALL motion_retrain('halves', 'features', 'upper', pairs => 600, min_leaf => 5,"
                 " activate => true, part => 'Arms')")
    message = [n for n in notices if "motion_retrain" in n][-1]
    assert "part arms" in message, message
    model, part, nodes = conn.execute(
        "SELECT model_id, part, (SELECT array_agg(DISTINCT joint) FROM motion.model_nodes n"
        " WHERE n.model_id = m.model_id AND joint IS NOT NULL) FROM motion.models m WHERE is_active AND part = 'arms'").fetchone()
    assert part == "arms" and set(nodes or []) <= {"lshoulder", "rshoulder", "lelbow", "relbow", "lwrist", "rwrist"}
    weights = conn.execute("SELECT coordinate_weights FROM motion.models WHERE model_id = %s", (model,)).fetchone()[0]
    arm_rows = {10, 11, 12, 13, 14, 15}  # the coded joints' rows of the trajectory, lshoulder..rwrist
    assert all(w == 0 for k, w in enumerate(weights) if k // 3 not in arm_rows), weights
    # The whole body keeps its model; arms queries now take the new one, and say so.
    assert conn.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0] == whole
    explained = conn.execute(f"SELECT motion_explain(motion_part({q}, 'arms'), features) FROM halves LIMIT 1").fetchone()[0]
    assert explained["model_id"] == model and explained["part"] == "arms"
    assert set(explained["joints_not_compared"]) | {n["joint"] for n in explained["nodes"]} <= \
        {"lshoulder", "rshoulder", "lelbow", "relbow", "lwrist", "rwrist"}
    assert conn.execute(f"SELECT motion_explain({q}, features)->>'model_id' FROM halves LIMIT 1").fetchone()[0] == str(whole)
    fit = conn.execute("SELECT * FROM motion_model_fit('halves', 'features', 'upper', part => 'arms')").fetchone()
    assert fit[0] == model and 0 <= fit[4] <= 1
    # The index stays exact under the part's learnt weights.
    for qid in (1, 2, 3):
        by_index, by_scan = by_index_and_by_scan(conn, *nearest(conn, qid, "arms"))
        assert [r[3] for r in by_index] == [r[3] for r in by_scan], qid
    # A second retrain of the part replaces the part's model alone; a bad part is refused.
    conn.execute("CALL motion_retrain('halves', 'features', 'upper', pairs => 600, min_leaf => 5, seed => 2,"
                 " activate => true, part => 'arms')")
    active = conn.execute("SELECT part, model_id FROM motion.models WHERE is_active ORDER BY part").fetchall()
    assert active == sorted([(p, i) for i, p, on, *_ in defaults if on and p != "arms"] + [("arms", model + 1), (None, whole)],
                            key=lambda r: (r[0] is None, r[0] or "")), active
    assert sqlstate_of(conn, "CALL motion_retrain('halves', 'features', 'upper', part => 'tail')")[0] == "22023"
    restore_default_model(conn)
    assert conn.execute("SELECT array_agg(model_id ORDER BY model_id DESC) FROM motion.models WHERE is_active").fetchone()[0] \
        == [1] + [i for i, _, on, *_ in defaults if on]


def test_a_part_value_is_a_query_and_never_a_row_of_an_index(conn, halves):
    conn.execute("CREATE TEMP TABLE part_rows AS SELECT motion_part(features, 'arms') AS features FROM halves LIMIT 3")
    try:
        state, message = sqlstate_of(conn, "CREATE INDEX ON part_rows USING gist (features)")
        assert state == "22023" and "arms" in message
    finally:
        conn.execute("DROP TABLE part_rows")


def tracked_points(joints):
    """A clip's head and wrists alone, every other joint NaN: what a headset and two controllers
    give (motion_joint_names() order, so the head is 10 and the wrists 15 and 16)."""
    points = np.array(joints, dtype=np.float32)
    others = [j for j in range(17) if j not in (10, 15, 16)]
    points[:, others, :] = np.nan
    return points.tolist()


def test_a_query_from_three_tracked_points_finds_whole_body_clips_that_move_like_it(conn, halves):
    queries = conn.execute("SELECT id, label, joints, fps FROM halves_new ORDER BY id").fetchall()
    q = "motion_features(%s::real[], %s)"
    text = conn.execute(f"SELECT {q}::text", (tracked_points(queries[0][2]), queries[0][3])).fetchone()[0]
    assert '"part":["head","lwrist","rwrist"],"tracked":true' in text
    assert conn.execute("SELECT %s::motion_features::text = %s", (text, text)).fetchone()[0]
    # Ranked against the whole-body clips by the three points' trajectory, every pair accepted.
    explained = conn.execute(f"SELECT motion_explain(features, {q}) FROM halves_src LIMIT 1",
                             (tracked_points(queries[0][2]), queries[0][3])).fetchone()[0]
    assert explained["model_id"] is None and explained["part"] == "tracked head_hands" and explained["similar"]
    hits = total = 0
    for qid, label, joints, fps in queries:
        rows = conn.execute(f"SELECT label FROM halves_src ORDER BY features <~> {q} LIMIT 3",
                            (tracked_points(joints), fps)).fetchall()
        hits += sum(r[0] == label for r in rows)
        total += len(rows)
        # Through the index as by a scan (the index bounds a tracked query at its leaves).
        sql = f"SELECT id, features <~> {q} AS d FROM halves ORDER BY d LIMIT 10"
        by_index, by_scan = by_index_and_by_scan(conn, sql, (tracked_points(joints), fps))
        assert [r[1] for r in by_index] == [r[1] for r in by_scan], qid
    print("tracked share of the same class in the top 3:", hits / total)
    assert hits / total >= 0.6, hits / total


def test_a_query_from_three_tracked_points_is_refused_where_it_cannot_compare(conn, halves):
    joints, fps = conn.execute("SELECT joints, fps FROM halves_new ORDER BY id LIMIT 1").fetchone()
    q = "motion_features(%s::real[], %s)"
    points = tracked_points(joints)
    for sql, args in [(f"SELECT motion_part({q}, 'head_hands')", (points, fps)),
                      (f"SELECT motion_distance_all(features, {q}) FROM halves LIMIT 1", (points, fps)),
                      (f"SELECT motion_joint_distance(features, {q}, 'head') FROM halves LIMIT 1", (points, fps)),
                      (f"SELECT motion_part(features, 'head_hands') <~> {q} FROM halves LIMIT 1", (points, fps))]:
        assert sqlstate_of(conn, sql, args)[0] == "22023", sql
    # A wrist lost in one frame is a NaN in a whole body, whose error says what a tracked query holds.
    lost = [[list(joint) for joint in frame] for frame in points]
    lost[0][15][0] = float("nan")
    with pytest.raises(psycopg.Error) as bad:
        conn.execute(f"SELECT {q}", (lost, fps))
    assert bad.value.sqlstate == "22000" and "lwrist" in bad.value.diag.message_hint
    # A head under the floor cannot scale the query.
    below = [[list(joint) for joint in frame] for frame in points]
    for frame in below:
        frame[10][1] = -abs(frame[10][1])
    assert sqlstate_of(conn, f"SELECT {q}", (below, fps))[0] == "22023"
    conn.execute(f"CREATE TEMP TABLE tracked_rows AS SELECT {q} AS features", (points, fps))
    try:
        assert sqlstate_of(conn, "CREATE INDEX ON tracked_rows USING gist (features)")[0] == "22023"
    finally:
        conn.execute("DROP TABLE tracked_rows")
