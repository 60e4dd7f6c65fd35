"""Importers, resampling, the ingest trigger and the bulk loader, end to end."""

import gzip
import io
import math
import pathlib
import subprocess
import sys

import psycopg
import pytest

from conftest import FIXTURES, ROOT, SHARED_DATA, real_array_literal, sqlstate_of

from conftest import generate_motions, load_motions  # tools/, put on the path by conftest

# A rig in Bandai naming with no rotations: every joint sits at its parent plus its offset.
OFFSETS = [
    ("Hips", None, (0, 0, 0)), ("UpperLeg_L", "Hips", (10, -5, 1)), ("LowerLeg_L", "UpperLeg_L", (0, -42, 2)),
    ("Foot_L", "LowerLeg_L", (1, -40, -1)), ("Toes_L", "Foot_L", (0, -6, 12)), ("UpperLeg_R", "Hips", (-10, -5, -1)),
    ("LowerLeg_R", "UpperLeg_R", (0, -42, 3)), ("Foot_R", "LowerLeg_R", (-1, -40, 0)), ("Toes_R", "Foot_R", (0, -6, 12)),
    ("Chest", "Hips", (1, 35, 2)), ("Head", "Chest", (0, 30, 2)), ("UpperArm_L", "Chest", (18, 10, 0)),
    ("LowerArm_L", "UpperArm_L", (3, -28, 1)), ("Hand_L", "LowerArm_L", (2, -26, 4)), ("UpperArm_R", "Chest", (-18, 10, 0)),
    ("LowerArm_R", "UpperArm_R", (-3, -28, 2)), ("Hand_R", "LowerArm_R", (-2, -26, 3)),
]
CANONICAL_ORDER = ["Hips", "UpperLeg_L", "UpperLeg_R", "LowerLeg_L", "LowerLeg_R", "Foot_L", "Foot_R", "Toes_L",
                   "Toes_R", "Chest", "Head", "UpperArm_L", "UpperArm_R", "LowerArm_L", "LowerArm_R", "Hand_L", "Hand_R"]


def translation_bvh(roots):
    """A BVH whose frames only move the root to `roots`; returns the file and the joints' positions."""
    children = {}
    for name, parent, _ in OFFSETS:
        children.setdefault(parent, []).append(name)
    off = {n: o for n, _, o in OFFSETS}
    lines = ["HIERARCHY"]

    def emit(name, depth):
        pad = " " * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad} OFFSET {off[name][0]} {off[name][1]} {off[name][2]}")
        lines.append(f"{pad} CHANNELS {6 if depth == 0 else 3} " +
                     ("Xposition Yposition Zposition " if depth == 0 else "") + "Zrotation Xrotation Yrotation")
        for kid in children.get(name, []):
            emit(kid, depth + 1)
        if name not in children:
            lines.extend([pad + " End Site", pad + " {", pad + "  OFFSET 0 -3 0", pad + " }"])
        lines.append(pad + "}")

    emit("Hips", 0)
    lines.extend(["MOTION", f"Frames: {len(roots)}", "Frame Time: 0.0333333"])
    world = {}
    expected = []
    for r in roots:
        lines.append(" ".join(str(v) for v in list(r) + [0, 0, 0] + [0, 0, 0] * (len(OFFSETS) - 1)))
        for name, parent, o in OFFSETS:
            base = r if parent is None else world[parent]
            world[name] = tuple(b + v for b, v in zip(base, o)) if parent else tuple(r)
        expected.append([list(world[n]) for n in CANONICAL_ORDER])
    return "\n".join(lines) + "\n", expected


@pytest.fixture
def generated(tmp_path_factory):
    return generate_motions.generate(tmp_path_factory.mktemp("generated"), per_class=3, seed=5)


def test_a_bvh_written_from_known_positions_imports_back_to_them(conn):
    roots = [(5.0 + t, 95.0, 2.0 * t) for t in range(6)]
    text, expected = translation_bvh(roots)
    fps, joints = conn.execute("SELECT (c).fps, (c).joints FROM motion_joints_from_bvh(%s) c", (text,)).fetchone()
    assert fps == 30.0
    assert len(joints) == 6 and len(joints[0]) == 17
    for t in range(6):
        for j in range(17):
            for k in range(3):
                assert math.isclose(joints[t][j][k], expected[t][j][k], abs_tol=1e-3), (t, j, k)
    same = conn.execute("SELECT motion_features((c).joints, (c).fps) = motion_features(%s::real[], 30)"
                        " FROM motion_joints_from_bvh(%s) c", (real_array_literal(expected), text)).fetchone()[0]
    assert same is True
    # A well-formed real[] however it is used: its shape, its bounds, equal to itself re-read.
    shape = conn.execute("SELECT array_dims((c).joints), array_ndims((c).joints),"
                         " (c).joints = (c).joints::text::real[], array_length((c).joints || (c).joints, 1)"
                         " FROM motion_joints_from_bvh(%s) c", (text,)).fetchone()
    assert shape == ("[1:6][1:17][1:3]", 3, True, 12)


def test_generated_clips_of_every_class_import(conn, generated):
    for path in sorted(pathlib.Path(generated).glob("*.bvh")):
        frames = conn.execute("SELECT motion_frame_count(motion_features((c).joints, (c).fps))"
                              " FROM motion_joints_from_bvh(%s) c", (path.read_text(),)).fetchone()[0]
        assert frames >= 45, path.name


def test_asf_amc_import_gives_metres_and_the_frames(conn):
    asf, amc = (FIXTURES / "tiny.asf").read_text(), (FIXTURES / "tiny.amc").read_text()
    fps, joints = conn.execute("SELECT (c).fps, (c).joints FROM motion_joints_from_amc(%s, %s) c", (asf, amc)).fetchone()
    assert fps == 120.0 and len(joints) == 3
    # The root moves 0.1 length units up each frame: 0.1 / 0.45 inches.
    assert math.isclose(joints[1][0][1] - joints[0][0][1], 0.1 * 0.0254 / 0.45, rel_tol=1e-4)
    fps = conn.execute("SELECT (c).fps FROM motion_joints_from_amc(%s, %s, fps => 60) c", (asf, amc)).fetchone()[0]
    assert fps == 60.0


def test_joint_maps_map_other_rigs_and_name_what_is_missing(conn):
    text, _ = translation_bvh([(0, 95, 0), (1, 95, 1)])
    renamed = text.replace("Hand_L", "Paw_L").replace("Head", "Skull")
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s)", (renamed,))
    assert state == "22023" and "head" in message and "lwrist" in message
    ok = conn.execute("SELECT (motion_joints_from_bvh(%s, '{\"head\": \"Skull\", \"lwrist\": \"Paw_L\"}')).fps",
                      (renamed,)).fetchone()[0]
    assert ok == 30.0
    state, _ = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s, '{\"lwrist\": \"Nope\"}')", (renamed,))
    assert state == "42704"
    state, _ = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s, '{\"tail\": \"Paw_L\"}')", (renamed,))
    assert state == "22023"
    state, _ = sqlstate_of(conn, "SELECT motion_joints_from_bvh(%s, '[1]')", (renamed,))
    assert state == "22023"


def bad_bvh_cases():
    text, _ = translation_bvh([(0, 95, 0), (1, 95, 1), (2, 95, 2)])
    lines = text.splitlines()
    n = len(lines)
    short_last = lines[:-1] + [lines[-1].rsplit(" ", 1)[0]]
    return [
        ("\n".join(lines[:-1]), "truncated"),
        ("\n".join(lines[:30]), "truncated"),
        ("\n".join(short_last), f"line {n}"),
        (text.replace("\n1 95 1 ", "\nnan 95 1 "), "finite"),
        ("", "HIERARCHY"),
        (text.replace("OFFSET 10 -5 1", "OFFSET 10 -5"), "line"),
    ]


@pytest.mark.parametrize("case", range(6))
def test_malformed_bvh_is_an_error_naming_position_and_cause_and_inserts_nothing(conn, case):
    text, words = bad_bvh_cases()[case]
    conn.execute("CREATE TEMP TABLE clips (c motion_clip)")
    state, message = sqlstate_of(conn, "INSERT INTO clips SELECT motion_joints_from_bvh(%s)", (text,))
    assert state == "22P02", message
    assert words in message, message
    assert conn.execute("SELECT count(*) FROM clips").fetchone()[0] == 0
    conn.execute("DROP TABLE clips")


def test_malformed_asf_amc_is_an_error_naming_position_and_cause(conn):
    asf, amc = (FIXTURES / "tiny.asf").read_text(), (FIXTURES / "tiny.amc").read_text()
    for a, m, words in [
        (asf, amc.replace("ltibia 0\n", "", 1), 'lacks bone "ltibia"'),
        (asf.replace(":root", ":rooty"), amc, "no :root"),
        (asf, amc.replace("lfemur 0 0 0", "lfemur 0 0", 1), "line"),
        (asf, amc.replace("lfemur 0 0 0", "lfemur 0 NaN 0", 1), "finite"),
    ]:
        state, message = sqlstate_of(conn, "SELECT motion_joints_from_amc(%s, %s)", (a, m))
        assert state == "22P02" and words in message, message


def test_resampling_keeps_duration_and_layout(conn):
    text, _ = translation_bvh([(t, 95, 0) for t in range(31)])
    dims = conn.execute("SELECT array_dims(motion_resample((c).joints, 30, 120)),"
                        " array_dims(motion_resample((c).joints, 30, 10))"
                        " FROM motion_joints_from_bvh(%s) c", (text,)).fetchone()
    assert dims == ("[1:121][1:17][1:3]", "[1:11][1:17][1:3]")
    flat = conn.execute("SELECT array_dims(motion_resample(array_fill(1::real, ARRAY[4, 51]), 30, 60))").fetchone()[0]
    assert flat == "[1:7][1:51]"
    # Halfway between two frames is halfway between their positions.
    x = conn.execute("SELECT (motion_resample((c).joints, 30, 60))[2][1][1] FROM motion_joints_from_bvh(%s) c",
                     (text,)).fetchone()[0]
    assert math.isclose(x, 0.5, abs_tol=1e-5)
    state, _ = sqlstate_of(conn, "SELECT motion_resample(array_fill(1::real, ARRAY[4, 51]), 30, 0)")
    assert state == "22023"


TABLE = """CREATE TEMP TABLE "My Motions" ("Joint Data" real[], "frame rate" real, "f" motion_features, note text);
CREATE TRIGGER fill BEFORE INSERT OR UPDATE ON "My Motions" FOR EACH ROW
    EXECUTE FUNCTION motion_features_trigger('Joint Data', 'frame rate', 'f');"""


def test_the_trigger_fills_features_on_insert_and_on_update_of_its_columns(conn, walk_fixture):
    conn.execute(TABLE)
    joints = real_array_literal(walk_fixture["joints"])
    conn.execute('INSERT INTO "My Motions" ("Joint Data", "frame rate") VALUES (%s::real[], 30)', (joints,))
    text = conn.execute('SELECT f::text FROM "My Motions"').fetchone()[0]
    assert text == walk_fixture["features_text"]
    # Another column changes: the features stay.
    conn.execute("UPDATE \"My Motions\" SET note = 'x'")
    assert conn.execute('SELECT f::text FROM "My Motions"').fetchone()[0] == text
    # The frame rate changes: the features follow.
    conn.execute('UPDATE "My Motions" SET "frame rate" = 60')
    assert conn.execute('SELECT motion_fps(f) FROM "My Motions"').fetchone()[0] == 60.0
    # Joints set to NULL: no features.
    conn.execute('UPDATE "My Motions" SET "Joint Data" = NULL')
    assert conn.execute('SELECT f IS NULL FROM "My Motions"').fetchone()[0] is True
    conn.execute('DROP TABLE "My Motions"')


def test_the_trigger_rejects_bad_rows_and_keeps_nothing_half_written(conn):
    conn.execute(TABLE)
    state, message = sqlstate_of(conn, "INSERT INTO \"My Motions\" VALUES (array_fill('NaN'::real, ARRAY[3,51]), 30)")
    assert state == "22000" and "Joint Data" in message
    state, _ = sqlstate_of(conn, 'INSERT INTO "My Motions" VALUES (array_fill(1::real, ARRAY[3,50]), 30)')
    assert state == "22023"
    assert conn.execute('SELECT count(*) FROM "My Motions"').fetchone()[0] == 0
    conn.execute('DROP TABLE "My Motions"')


@pytest.mark.parametrize("args, state", [
    ("'joints', 'fps'", "22023"),
    ("'nope', 'fps', 'f'", "42703"),
    ("'joints', 'fps', 'note'", "42804"),
    ("'note', 'fps', 'f'", "42804"),
    ("'joints', 'note', 'f'", "42804"),
])
def test_a_misconfigured_trigger_says_what_is_wrong(conn, args, state):
    conn.execute("CREATE TEMP TABLE t (joints real[], fps real, f motion_features, note text)")
    conn.execute(f"CREATE TRIGGER fill BEFORE INSERT ON t FOR EACH ROW EXECUTE FUNCTION motion_features_trigger({args})")
    got, message = sqlstate_of(conn, "INSERT INTO t VALUES (array_fill(1::real, ARRAY[3,51]), 30)")
    assert got == state, message
    conn.execute("DROP TABLE t")


def test_an_after_trigger_is_refused(conn):
    conn.execute("CREATE TEMP TABLE t (joints real[], fps real, f motion_features)")
    conn.execute("CREATE TRIGGER fill AFTER INSERT ON t FOR EACH ROW EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'f')")
    state, message = sqlstate_of(conn, "INSERT INTO t VALUES (array_fill(1::real, ARRAY[3,51]), 30)")
    assert state == "22023" and "BEFORE" in message
    conn.execute("DROP TABLE t")


def test_the_loader_loads_a_folder_names_the_broken_file_and_skips_on_rerun(conn, generated, tmp_path):
    folder = pathlib.Path(generated)
    good = sorted(folder.glob("*.bvh"))
    # One broken file (truncated), one compressed copy of a good file under another name.
    text = good[0].read_text()
    (folder / "broken_001.bvh").write_text(text[: len(text) // 2])
    with gzip.open(folder / "zipped_001.bvh.gz", "wt") as f:
        f.write(good[1].read_text().replace("Frame Time: 0.0333333", "Frame Time: 0.0333334"))
    # And one whose compressed stream is damaged after its header.
    damaged = bytearray(gzip.compress(good[2].read_bytes()))
    damaged[12:40] = bytes(28)
    (folder / "damaged_001.bvh.gz").write_bytes(bytes(damaged))
    conn.execute("DROP TABLE IF EXISTS loader_test")
    log = tmp_path / "log.txt"
    with open(log, "w") as out:
        s = load_motions.load(conn, [folder], table="loader_test", labels=[folder / "labels.tsv"], out=out)
    assert s["loaded"] == len(good) + 1
    failed = dict(s["failed"])
    assert sorted(pathlib.Path(p).name for p in failed) == ["broken_001.bvh", "damaged_001.bvh.gz"]
    broken = failed[str(folder / "broken_001.bvh")]
    assert "22P02" in broken and "truncated" in broken
    labels = dict(conn.execute("SELECT label, count(*) FROM loader_test GROUP BY 1").fetchall())
    assert labels["kick"] == 3 and labels["walk"] == 3
    assert conn.execute("SELECT count(*) FROM loader_test WHERE features IS NULL").fetchone()[0] == 0
    # Positions stored uncompressed and without statistics, which no query uses.
    assert conn.execute("SELECT attstorage, attstattarget FROM pg_attribute"
                        " WHERE attrelid = 'loader_test'::regclass AND attname = 'joints'").fetchone() == ("e", 0)
    assert "clips/s" in log.read_text()
    again = load_motions.load(conn, [folder], table="loader_test", labels=[folder / "labels.tsv"], out=open(log, "w"))
    assert again["loaded"] == 0 and again["already_loaded"] == len(good) + 1
    # One connection and a file a batch store exactly what two connections and large batches do.
    conn.execute("DROP TABLE IF EXISTS loader_test_serial")
    serial = load_motions.load(conn, [folder], table="loader_test_serial", labels=[folder / "labels.tsv"],
                               workers=1, batch_mb=0.001, out=io.StringIO())
    assert serial["loaded"] == len(good) + 1 and len(serial["failed"]) == 2
    rows = "SELECT name, label, source_sha256, fps, joints, motion_features_send(features) FROM {} ORDER BY name"
    assert conn.execute(rows.format("loader_test_serial")).fetchall() == conn.execute(rows.format("loader_test")).fetchall()
    conn.execute("DROP TABLE loader_test, loader_test_serial")


def test_latin1_files_reach_the_server_as_the_same_text_in_utf8():
    import random
    from pg_motion.loader import latin1_to_utf8
    header = "#!OML:ASF X:\\f\u00fcr Bonn\\Bastian.ASF\n:FULLY-SPECIFIED\n".encode("latin-1")
    samples = [header + b"1\nroot 1 2 3\n" * 50, header, b"caf\xe9", b"\xe9\n" * 40 + b"x"]
    rnd = random.Random(3)
    samples += [bytes(rnd.choice(b"\n\r A1\xe9\xfc") for _ in range(rnd.randint(0, 80))) for _ in range(2000)]
    for data in samples:
        assert latin1_to_utf8(data) == data.decode("latin-1").encode("utf-8"), data


def test_the_loader_command_prints_a_summary(generated, database):
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "load_motions.py"), str(generated),
                             "--table", "cli_test", "--fps", "60", "--label-pattern", r"(?P<label>[a-z]+)_\d+"],
                            capture_output=True, text=True, env={**__import__("os").environ, "PGDATABASE": database})
    assert result.returncode == 0, result.stderr
    assert "18 loaded" in result.stdout and "0 failed" in result.stdout
    with psycopg.connect(dbname=database, autocommit=True) as c:
        assert c.execute("SELECT DISTINCT motion_fps(features) FROM cli_test").fetchall() == [(60.0,)]
        c.execute("DROP TABLE cli_test")


@pytest.mark.skipif(not (SHARED_DATA / "hdm05").is_dir(), reason="../shared/data is absent: real HDM05 clips not available")
def test_real_hdm05_clips_load_with_their_labels(conn, tmp_path):
    folder = SHARED_DATA / "hdm05"
    picked = tmp_path / "hdm05"
    picked.mkdir()
    for name in ["HDM_bd.asf", "HDM_bd_kickLFront1Reps_001_120.amc.gz", "HDM_bd_squat1Reps_001_120.amc.gz"]:
        (picked / name).write_bytes((folder / name).read_bytes())
    conn.execute("DROP TABLE IF EXISTS hdm_test")
    s = load_motions.load(conn, [picked], table="hdm_test", labels=[folder / "clips.tsv"], target_fps=30, out=open(tmp_path / "log", "w"))
    assert s["loaded"] == 2 and not s["failed"]
    rows = conn.execute("SELECT label, meta->>'actor', motion_fps(features) FROM hdm_test ORDER BY 1").fetchall()
    assert rows == [("kickLFront1Reps", "bd", 30.0), ("squat1Reps", "bd", 30.0)]
    conn.execute("DROP TABLE hdm_test")


def test_the_loader_stays_inside_its_folders_and_reports_every_file_it_skips(conn, generated, tmp_path):
    import os
    good = sorted(pathlib.Path(generated).glob("*.bvh"))[:3]
    folder = tmp_path / "library"
    folder.mkdir()
    for path in good:
        (folder / path.name).write_bytes(path.read_bytes())
    # What lies outside the folder: a file whose first line would show in an error message.
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.bvh").write_text("SECRET-FIRST-LINE\n")
    (outside / "secret.asf").write_text("SECRET-SKELETON\n")
    (folder / "link_001.bvh").symlink_to(outside / "secret.bvh")
    (folder / "elsewhere").symlink_to(outside, target_is_directory=True)
    (folder / "dangling_001.bvh").symlink_to(tmp_path / "nowhere.bvh")
    os.mkfifo(folder / "pipe_001.bvh")
    (folder / os.fsdecode(b"latin\xe9_001.bvh")).write_bytes(good[0].read_bytes().replace(b"0.0333333", b"0.0333334"))
    text = good[1].read_text()
    (folder / "broken_001.bvh").write_text(text[: len(text) // 2])
    (folder / "broken_copy_001.bvh").write_text(text[: len(text) // 2])
    # An AMC whose TSV names a skeleton outside its folder.
    fixtures = ROOT / "tests" / "fixtures"
    (folder / "tiny_001.amc").write_text((fixtures / "tiny.amc").read_text())
    labels = folder / "labels.tsv"
    labels.write_text("file\tclass\tskeleton\ntiny_001.amc\ttiny\t../outside/secret.asf\n")
    conn.execute("DROP TABLE IF EXISTS loader_walls")
    s = load_motions.load(conn, [folder], table="loader_walls", labels=[labels], out=io.StringIO())
    failed = {pathlib.Path(p).name: reason for p, reason in s["failed"]}
    assert s["loaded"] == 3, s
    assert "symbolic link" in failed["link_001.bvh"] and "symbolic link" in failed["elsewhere"]
    assert failed["dangling_001.bvh"] == "a broken symbolic link"
    assert failed["pipe_001.bvh"] == "not a regular file"
    assert failed["latin\\xe9_001.bvh"] == "its name is not UTF-8"
    assert "22P02" in failed["broken_001.bvh"]
    assert failed["broken_copy_001.bvh"].startswith("the same content as") and "22P02" in failed["broken_copy_001.bvh"]
    assert "not a file name in the AMC's folder" in failed["tiny_001.amc"]
    assert s["files"] == s["loaded"] + len(s["failed"]) + s["already_loaded"]
    assert not any("SECRET" in reason for reason in failed.values())
    log = os.environ.get("PGM_LOG")
    if log and pathlib.Path(log).is_file():
        assert "SECRET" not in pathlib.Path(log).read_text(errors="replace")
    # Told to follow links, the loader reads what they point to (and names why it fails).
    s = load_motions.load(conn, [folder], table="loader_walls", labels=[labels], out=io.StringIO(), follow_links=True)
    failed = {pathlib.Path(p).name: reason for p, reason in s["failed"]}
    assert "22P02" in failed["link_001.bvh"] and "SECRET" in failed["link_001.bvh"]
    conn.execute("DROP TABLE loader_walls")


def test_the_loader_sends_each_file_once_even_when_its_batch_fails(conn, generated, monkeypatch):
    from pg_motion import loader
    sent = []
    execute = psycopg.Cursor.execute

    def watched(self, query, params=None, **kwargs):
        if query is loader.LOAD_SQL:
            sent.extend(params[1])
        return execute(self, query, params, **kwargs)

    monkeypatch.setattr(psycopg.Cursor, "execute", watched)
    folder = pathlib.Path(generated)
    text = sorted(folder.glob("*.bvh"))[0].read_text()
    (folder / "truncated_001.bvh").write_text(text[: len(text) // 3])
    conn.execute("DROP TABLE IF EXISTS loader_once")
    s = load_motions.load(conn, [folder], table="loader_once", labels=[folder / "labels.tsv"], workers=1, out=io.StringIO())
    assert [pathlib.Path(p).name for p, _ in s["failed"]] == ["truncated_001.bvh"]
    assert s["loaded"] == len(list(folder.glob("*.bvh"))) - 1
    assert len(sent) == len(set(sent)) == s["loaded"] + 1, "each file sent once"
    conn.execute("DROP TABLE loader_once")


def test_a_compressed_file_stops_inflating_at_the_limit():
    import zlib
    from pg_motion.loader import Unreadable, gunzip
    payload = b"HIERARCHY\n" + b"0 " * 50_000
    one = gzip.compress(payload)
    assert gunzip(one, len(payload)) == payload
    assert gunzip(one + b"\x00\x00" + gzip.compress(b"more"), len(payload) + 4) == payload + b"more"
    with pytest.raises(Unreadable):
        gunzip(one, len(payload) - 1)
    with pytest.raises(EOFError):
        gunzip(one[: len(one) // 2], len(payload))
    # A bomb: a few kilobytes that would inflate to 64 MiB stop after the limit.
    squeeze = zlib.compressobj(9, zlib.DEFLATED, 31)
    bomb = b"".join(squeeze.compress(bytes(1 << 20)) for _ in range(64)) + squeeze.flush()
    assert len(bomb) < 1 << 20
    with pytest.raises(Unreadable):
        gunzip(bomb, 1 << 20)


@pytest.mark.slow
def test_the_loader_reports_a_gzip_bomb_without_sending_it(conn, tmp_path):
    import zlib
    limit = conn.execute("SELECT value FROM motion_limits() WHERE name = 'file_bytes'").fetchone()[0]
    squeeze = zlib.compressobj(9, zlib.DEFLATED, 31)
    with open(tmp_path / "bomb_001.bvh.gz", "wb") as f:
        f.write(squeeze.compress(b"HIERARCHY\n"))
        for _ in range(limit // (1 << 20) + 8):
            f.write(squeeze.compress(bytes(1 << 20)))
        f.write(squeeze.flush())
    conn.execute("DROP TABLE IF EXISTS loader_bomb")
    s = load_motions.load(conn, [tmp_path], table="loader_bomb", out=io.StringIO())
    assert s["loaded"] == 0
    assert [(pathlib.Path(p).name, r) for p, r in s["failed"]] == [
        ("bomb_001.bvh.gz", f"the file inflates to more than the {limit} bytes the importers read")]
    conn.execute("DROP TABLE loader_bomb")
