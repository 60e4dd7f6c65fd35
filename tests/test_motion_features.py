"""The motion_features type and motion_features(): round trips, agreement with the Rust
fixtures, inspection functions, and every documented error with its SQLSTATE."""

import io
import json
import re
import struct

import psycopg
import pytest

from conftest import ROOT, real_array_literal, sqlstate_of

JOINTS = ["root", "lhip", "rhip", "lknee", "rknee", "lankle", "rankle", "ltoe", "rtoe", "chest",
          "head", "lshoulder", "rshoulder", "lelbow", "relbow", "lwrist", "rwrist"]


@pytest.fixture
def walk(conn, walk_fixture):
    """The fixture clip in a temporary table: joints as real[frames][51] and its features."""
    conn.execute("CREATE TEMP TABLE walk (joints real[], fps real, f motion_features)")
    conn.execute("INSERT INTO walk (joints, fps) VALUES (%s::real[], %s)",
                 (real_array_literal(walk_fixture["joints"]), walk_fixture["fps"]))
    conn.execute("UPDATE walk SET f = motion_features(joints, fps)")
    yield walk_fixture
    conn.execute("DROP TABLE walk")


def test_joint_names_are_the_canonical_order(conn):
    assert conn.execute("SELECT motion_joint_names()").fetchone()[0] == JOINTS


def test_features_in_sql_equal_those_of_cargo_test(conn, walk):
    text = conn.execute("SELECT f::text FROM walk").fetchone()[0]
    assert text == walk["features_text"]
    for joint, codes in walk["codes"].items():
        got = conn.execute("SELECT motion_codes(f, %s) FROM walk", (joint,)).fetchone()[0]
        assert got == codes, joint


def test_three_dimensional_and_flat_arrays_give_the_same_features(conn, walk):
    frames = len(walk["joints"])
    # Build the [frames][17][3] array explicitly from the flat one.
    nested = [[row[3 * j:3 * j + 3] for j in range(17)] for row in walk["joints"]]
    eq = conn.execute("SELECT motion_features(%s::real[], 30) = f FROM walk",
                      (real_array_literal(nested),)).fetchone()[0]
    assert eq is True
    assert conn.execute("SELECT motion_frame_count(f) FROM walk").fetchone()[0] == frames


def test_text_form_round_trips_to_an_equal_value(conn, walk):
    row = conn.execute("SELECT f::text::motion_features = f, "
                       "f::text::motion_features::text = f::text FROM walk").fetchone()
    assert row == (True, True)
    doc = json.loads(conn.execute("SELECT f::text FROM walk").fetchone()[0])
    assert doc["format"] == 2 and doc["frames"] == len(walk["joints"])
    assert set(doc["joints"]) == set(JOINTS[1:])


def test_binary_copy_round_trips(conn, walk):
    conn.execute("CREATE TEMP TABLE copy_back (f motion_features)")
    buf = io.BytesIO()
    with conn.cursor() as cur:
        with cur.copy("COPY (SELECT f FROM walk) TO STDOUT (FORMAT BINARY)") as copy:
            for chunk in copy:
                buf.write(chunk)
        with cur.copy("COPY copy_back (f) FROM STDIN (FORMAT BINARY)") as copy:
            copy.write(buf.getvalue())
    assert conn.execute("SELECT b.f = w.f FROM copy_back b, walk w").fetchone()[0] is True
    conn.execute("DROP TABLE copy_back")


def binary_copy_of(values):
    """A COPY BINARY stream of one-column rows holding `values` (bytes each)."""
    out = bytearray(b"PGCOPY\n\xff\r\n\x00" + struct.pack("!ii", 0, 0))
    for v in values:
        out += struct.pack("!hi", 1, len(v)) + v
    return bytes(out + struct.pack("!h", -1))


def copy_in(conn, table, stream):
    with conn.cursor() as cur:
        with cur.copy(f"COPY {table} (f) FROM STDIN (FORMAT BINARY)") as copy:
            copy.write(stream)


def test_binary_protocol_sends_the_versioned_format(conn, walk):
    with conn.cursor(binary=True) as cur:
        raw = cur.execute("SELECT f FROM walk").fetchone()[0]
    # Format version 2, 16 coded joints, then the frame count, little-endian.
    assert raw[:4] == b"\x02\x00\x10\x00"
    assert struct.unpack("<I", raw[4:8])[0] == len(walk["joints"])
    conn.execute("CREATE TEMP TABLE sent_back (f motion_features)")
    copy_in(conn, "sent_back", binary_copy_of([raw]))
    assert conn.execute("SELECT s.f = w.f FROM sent_back s, walk w").fetchone()[0] is True
    conn.execute("DROP TABLE sent_back")


def test_damaged_binary_input_is_rejected_and_nothing_is_written(conn, walk):
    with conn.cursor(binary=True) as cur:
        raw = cur.execute("SELECT f FROM walk").fetchone()[0]
    conn.execute("CREATE TEMP TABLE damaged (f motion_features)")
    for damaged in (raw[:-1], b"\x09" + raw[1:], raw[:-1] + b"\x63", raw[:42] + b"\x80" + raw[43:]):
        with pytest.raises(psycopg.Error) as info:
            copy_in(conn, "damaged", binary_copy_of([raw, damaged]))
        assert info.value.sqlstate == "22P03", str(info.value)
    assert conn.execute("SELECT count(*) FROM damaged").fetchone()[0] == 0
    conn.execute("DROP TABLE damaged")


def test_runs_codes_and_speed_agree(conn, walk):
    for joint in ("lankle", "rwrist", "head"):
        codes = conn.execute("SELECT motion_codes(f, %s) FROM walk", (joint,)).fetchone()[0]
        runs = conn.execute("SELECT space, frames, is_noise FROM motion_runs((SELECT f FROM walk), %s)",
                            (joint,)).fetchall()
        expanded = [space for space, frames, _ in runs for _ in range(frames)]
        assert expanded == codes
        assert all(0 <= c <= 31 for c in codes)
        # 48 frames at 30 fps: runs shorter than 0.1 s (3 frames) are noise.
        assert all(noise == (frames < 3) for _, frames, noise in runs)
        speed = conn.execute("SELECT motion_speed(f, %s) FROM walk", (joint,)).fetchone()[0]
        assert speed >= 0


def test_optional_thresholds_change_the_codes(conn, walk):
    far_bits = conn.execute(
        "SELECT (SELECT count(*) FROM unnest(motion_codes(motion_features(joints, fps, lambda_scale => s), 'lwrist')) c WHERE c & 2 = 2)"
        " FROM walk, (VALUES (0.1::real), (10::real)) v(s) ORDER BY s").fetchall()
    assert far_bits[0][0] == len(walk["joints"]) and far_bits[1][0] == 0
    noise = conn.execute(
        "SELECT bool_or(is_noise) FROM walk, motion_runs(motion_features(joints, fps, noise_epsilon => 0), 'lhip')"
    ).fetchone()[0]
    assert noise is False
    fast = conn.execute(
        "SELECT (SELECT count(*) FROM unnest(motion_codes(motion_features(joints, fps, speed_threshold_scale => 1000), 'lankle')) c WHERE c & 1 = 1)"
        " FROM walk").fetchone()[0]
    assert fast == 0


def test_every_function_has_the_volatility_strictness_and_parallel_safety_the_reference_promises(conn):
    reference = (ROOT / "docs" / "reference.md").read_text()
    section = reference.split("## Every function's volatility, strictness and parallel safety", 1)[1].split("\n## ", 1)[0]
    words = {"immutable": "i", "stable": "s", "volatile": "v", "yes": True, "no": False,
             "safe": "s", "restricted": "r", "unsafe": "u"}
    promised = set()
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0].startswith("`"):
            promised.add((cells[0].strip("`"), words[cells[1]], words[cells[2]], words[cells[3]]))
    actual = set(conn.execute(
        "SELECT p.oid::regprocedure::text, p.provolatile::text, p.proisstrict, p.proparallel::text FROM pg_proc p"
        " JOIN pg_depend d ON d.objid = p.oid JOIN pg_extension e ON d.refobjid = e.oid"
        " WHERE e.extname = 'pg_motion' AND d.deptype = 'e'").fetchall())
    assert len(promised) > 30
    assert sorted(actual - promised) == [] and sorted(promised - actual) == []


def test_the_documented_limits_are_the_ones_enforced(conn):
    reference = (ROOT / "docs" / "reference.md").read_text()
    documented = {}
    for line in reference.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and re.fullmatch(r"`[a-z_]+`", cells[0]) and re.match(r"[\d,]+", cells[1]):
            documented[cells[0].strip("`")] = int(re.match(r"[\d,]+", cells[1]).group(0).replace(",", ""))
    enforced = dict(conn.execute("SELECT name, value FROM motion_limits()").fetchall())
    assert documented == enforced


def test_every_object_has_a_comment(conn):
    missing = conn.execute("""
        SELECT pg_describe_object(d.classid, d.objid, 0) FROM pg_depend d
        JOIN pg_extension e ON d.refobjid = e.oid AND e.extname = 'pg_motion'
        WHERE d.deptype = 'e' AND obj_description(d.objid, d.classid::regclass::text) IS NULL
          AND d.classid <> 'pg_type'::regclass OR (d.classid = 'pg_type'::regclass
          AND d.refobjid = (SELECT oid FROM pg_extension WHERE extname = 'pg_motion')
          AND d.deptype = 'e' AND obj_description(d.objid, 'pg_type') IS NULL
          AND (SELECT typelem FROM pg_type WHERE oid = d.objid) = 0)
    """).fetchall()
    assert missing == []


FLAT_OK = "array_fill(0.5::real, ARRAY[3, 51])"


@pytest.mark.parametrize("sql, state, words", [
    ("SELECT motion_features(array_fill(0.5::real, ARRAY[3, 50]), 30)", "22023", "shape 3x50"),
    ("SELECT motion_features(array_fill(0.5::real, ARRAY[3, 16, 3]), 30)", "22023", "shape 3x16x3"),
    ("SELECT motion_features(array_fill(0.5::real, ARRAY[153]), 30)", "22023", "shape 153"),
    ("SELECT motion_features('{}'::real[], 30)", "22023", "empty"),
    ("SELECT motion_features(array_fill(0.5::real, ARRAY[1, 51]), 30)", "22023", "at least 2 frames"),
    ("SELECT motion_features(array_fill('NaN'::real, ARRAY[3, 51]), 30)", "22000", "NaN"),
    ("SELECT motion_features(array_fill('Infinity'::real, ARRAY[3, 51]), 30)", "22000", "inf"),
    (f"SELECT motion_features({FLAT_OK}, 0)", "22023", "fps"),
    (f"SELECT motion_features({FLAT_OK}, -30)", "22023", "fps"),
    (f"SELECT motion_features({FLAT_OK}, 'NaN')", "22000", "fps"),
    (f"SELECT motion_features({FLAT_OK}, 30, noise_epsilon => 2)", "22023", "noise_epsilon"),
    (f"SELECT motion_features({FLAT_OK}, 30, lambda_scale => 0)", "22023", "lambda_scale"),
    ("SELECT motion_features(array[array_fill(0.5::real, ARRAY[51]), array_fill(NULL::real, ARRAY[51])], 30)",
     "22004", "NULL"),
    ("SELECT motion_features(array_fill(0.5::real, ARRAY[100001, 51]), 30)", "54000", "at most 100000 frames"),
    ("SELECT 'not json'::motion_features", "22P02", "motion_features"),
    ("SELECT '{\"format\": 2}'::motion_features", "22P02", "missing"),
    ("SELECT '[1,2]'::motion_features", "22P02", "object"),
])
def test_bad_input_is_an_error_with_its_sqlstate(conn, sql, state, words):
    got_state, message = sqlstate_of(conn, sql)
    assert got_state == state, message
    assert words.lower() in message.lower()
    # The backend survived: the same connection still answers.
    assert conn.execute("SELECT 1").fetchone()[0] == 1


def test_degenerate_legs_are_an_error(conn):
    # Every joint at the same point: no leg length to scale the body by.
    state, message = sqlstate_of(conn, "SELECT motion_features(array_fill(0.5::real, ARRAY[3, 51]), 30)")
    assert state == "22023" and "no length" in message


@pytest.mark.parametrize("joint, words", [("tail", "unknown joint"), ("root", "no space codes"), ("", "unknown joint")])
def test_unknown_joint_names_are_errors(conn, walk, joint, words):
    for fn in ("motion_codes(f, %s)", "motion_speed(f, %s)", "motion_noise_fraction(f, %s)"):
        state, message = sqlstate_of(conn, f"SELECT {fn} FROM walk", (joint,))
        assert state == "22023" and words in message
    state, _ = sqlstate_of(conn, "SELECT * FROM motion_runs((SELECT f FROM walk), %s)", (joint,))
    assert state == "22023"


def test_joint_names_are_case_insensitive(conn, walk):
    a, b = conn.execute("SELECT motion_codes(f, 'LWrist'), motion_codes(f, 'lwrist') FROM walk").fetchone()
    assert a == b


def test_text_input_rejects_inconsistent_values(conn, walk):
    text = conn.execute("SELECT f::text FROM walk").fetchone()[0]
    doc = json.loads(text)
    doc["joints"]["lhip"]["speed"] = doc["joints"]["lhip"]["speed"] + 1
    state, message = sqlstate_of(conn, "SELECT %s::motion_features", (json.dumps(doc),))
    assert state == "22P02" and "speed of lhip" in message
    doc = json.loads(text)
    doc["frames"] = doc["frames"] + 1
    state, _ = sqlstate_of(conn, "SELECT %s::motion_features", (json.dumps(doc),))
    assert state == "22P02"
    # Speed and noise may be left out: they are derived from the runs.
    doc = json.loads(text)
    for j in doc["joints"].values():
        del j["speed"], j["noise"]
    assert conn.execute("SELECT %s::motion_features = f FROM walk", (json.dumps(doc),)).fetchone()[0]
