"""FBX and glTF import, rig presets, and SMPL-family joint arrays.

- Fast tier: a glTF written here from known poses imports to those poses through SQL, at its
  keyframes' rate or a given one; broken and unfit files are errors with their SQLSTATEs and
  hints; the loader takes .gltf/.glb/.fbx files beside BVH; `from_smpl` maps SMPL layouts.
- Slow tier (Blender as a Python module, tools/setup.sh PGM_BLENDER=1): real clips of
  ../shared/data exported to FBX and glTF by Blender's own exporters import within a millimetre of
  the same clips' BVH at every frame, and retrieval over each copy gives the BVH copy's answers.
"""

import gzip
import hashlib
import json
import os
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

from conftest import ROOT, SHARED_DATA, sqlstate_of
from gltf_files import RIG, synthetic_gltf, world_rest
import load_motions
import pg_motion

def clip_of(conn, sql, params):
    fps, joints = conn.execute(f"SELECT (c).fps, (c).joints FROM (SELECT {sql} AS c) s", params).fetchone()
    return fps, np.array(joints, dtype=np.float64)


@pytest.mark.parametrize("binary", [False, True])
def test_a_gltf_imports_to_the_poses_it_holds(conn, binary):
    data = synthetic_gltf(binary=binary)
    fps, joints = clip_of(conn, "motion_joints_from_gltf(%s)", (data,))
    assert fps == pytest.approx(30.0)
    assert joints.shape == (31, 17, 3)
    rest = world_rest()
    for f in (0, 15, 30):
        # The whole rig carried along x by the pelvis's translation.
        expected = rest + np.array([f / 30.0, 0, 0])
        assert np.abs(joints[f] - expected).max() < 1e-5
    # Another sampling rate, the same motion.
    fps, joints = clip_of(conn, "motion_joints_from_gltf(%s, fps => 60)", (data,))
    assert fps == 60 and joints.shape[0] == 61
    assert np.abs(joints[31, 0] - (rest[0] + [31 / 60, 0, 0])).max() < 1e-5
    rows = conn.execute("SELECT animation, start_seconds, end_seconds FROM motion_file_animations(%s)", (data,)).fetchall()
    assert rows == [("walk", 0.0, pytest.approx(1.0)), ("run", 0.0, pytest.approx(1.0))]
    # Each animation by its name; the first without one.
    _, run = clip_of(conn, "motion_joints_from_gltf(%s, animation => 'run')", (data,))
    assert np.abs(run[30] - (rest + [2.0, 0, 0])).max() < 1e-5
    # A clip's features come from it like any other's.
    frames = conn.execute("SELECT motion_frame_count(motion_features((c).joints, (c).fps))"
                          " FROM (SELECT motion_joints_from_gltf(%s, animation => 'walk') AS c) s", (data,)).fetchone()[0]
    assert frames == 31


def test_rigs_are_recognised_by_their_names_and_an_unfit_one_is_told_how_to_map(conn):
    presets = conn.execute("SELECT preset, count(*), bool_and(cardinality(names) > 0) FROM motion_rig_presets()"
                           " GROUP BY preset ORDER BY preset").fetchall()
    assert [p for p, _, _ in presets] == ["bvh", "humanik", "mixamo", "rigify", "unity", "unreal"]
    assert all(n == 17 and ok for _, n, ok in presets)
    # Mixamo's names in their namespace, Unity's, Rigify's: each rig imports without a map.
    by_preset = {}
    for preset, joint, names in conn.execute("SELECT preset, joint, names FROM motion_rig_presets()"):
        by_preset.setdefault(preset, []).append(names[0])
    for preset in ("mixamo", "unity", "rigify", "humanik"):
        fps, joints = clip_of(conn, "motion_joints_from_gltf(%s)", (synthetic_gltf(by_preset[preset]),))
        assert np.abs(joints[0] - world_rest()).max() < 1e-5, preset
    # A rig no preset fits: 22023, the closest preset and what it lacks, and the map that fixes it.
    names = [n for n, _, _ in RIG]
    names[15] = "palm_l"
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_gltf(%s)", (synthetic_gltf(names),))
    assert state == "22023"
    assert "unreal" in message and "lwrist" in message
    fps, joints = clip_of(conn, "motion_joints_from_gltf(%s, '{\"lwrist\": \"palm_l\"}')", (synthetic_gltf(names),))
    assert joints.shape == (31, 17, 3)
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_gltf(%s, '{\"lwrist\": \"palm\"}')", (synthetic_gltf(names),))
    assert state == "42704" and "palm" in message


def test_broken_files_are_errors_that_say_why(conn):
    data = synthetic_gltf()
    assert conn.execute("SELECT motion_joints_from_gltf(NULL) IS NULL, motion_joints_from_fbx(NULL) IS NULL").fetchone() == (True, True)
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_gltf(%s, animation => 'jump')", (data,))
    assert state == "42704" and "walk, run" in message
    for broken in (data[:len(data) // 2], b"glTF\x02\x00\x00\x00", b"{}", b"\x00" * 64):
        state, _ = sqlstate_of(conn, "SELECT motion_joints_from_gltf(%s)", (broken,))
        assert state == "22P02", broken[:20]
    external = data.replace(b"data:application/octet-stream;base64,", b"walk.bin?")
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_gltf(%s)", (external,))
    assert state == "22023" and "separate file" in message
    for fps in (0, -1, 1e9):
        state, _ = sqlstate_of(conn, "SELECT motion_joints_from_gltf(%s, fps => %s)", (data, fps))
        assert state == "22023"
    # Hours of keys at a high rate: refused before anything is allocated for them.
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_gltf(%s, fps => 9000)", (synthetic_gltf(keys=2, rate=1 / 3600),))
    assert state == "54000", message
    for broken in (b"", b"Kaydara FBX Binary  \x00\x1a\x00", b"; FBX 7.4.0 project file\n", b"not an fbx file"):
        state, _ = sqlstate_of(conn, "SELECT motion_joints_from_fbx(%s)", (broken,))
        assert state == "22P02", broken
    state, _ = sqlstate_of(conn, "SELECT * FROM motion_file_animations(%s)", (b"nothing",))
    assert state == "22P02"
    # Nothing stays behind an error: the session goes on.
    assert conn.execute("SELECT 1").fetchone() == (1,)


def test_the_loader_takes_gltf_and_fbx_files_beside_bvh(conn, tmp_path):
    (tmp_path / "walk_001.gltf").write_bytes(synthetic_gltf())
    (tmp_path / "walk_002.glb").write_bytes(synthetic_gltf(binary=True, keys=21))
    (tmp_path / "broken_001.fbx").write_bytes(b"; FBX 7.4.0 project file\n")
    conn.execute("DROP TABLE IF EXISTS exchange_load")
    with open(tmp_path / "log", "w") as log:
        s = load_motions.load(conn, [tmp_path], table="exchange_load", out=log)
    assert s["loaded"] == 2
    assert [(pathlib.Path(p).name, r[:5]) for p, r in s["failed"]] == [("broken_001.fbx", "22P02")]
    rows = conn.execute("SELECT name, label, fps, motion_frame_count(features) FROM exchange_load ORDER BY name").fetchall()
    assert rows == [("walk_001", "walk", 30.0, 31), ("walk_002", "walk", 30.0, 21)]
    # A rerun finds them by content.
    with open(tmp_path / "log", "w") as log:
        assert load_motions.load(conn, [tmp_path], table="exchange_load", out=log)["already_loaded"] == 2
    conn.execute("DROP TABLE exchange_load")


def test_smpl_joint_arrays_map_to_the_canonical_joints(conn):
    rng = np.random.default_rng(7)
    smpl = rng.normal(size=(40, 24, 3))
    canonical = pg_motion.from_smpl(smpl)
    names = [r[0] for r in conn.execute("SELECT unnest(motion_joint_names())")]
    assert list(pg_motion.SMPL_JOINT_MAP) == names
    assert canonical.shape == (40, 17, 3) and canonical.dtype == np.float32
    assert np.allclose(canonical[:, names.index("lwrist")], smpl[:, 20])
    assert np.allclose(canonical[:, names.index("ltoe")], smpl[:, 10])
    z_up = pg_motion.from_smpl(smpl[:, :22], up="z")
    assert np.allclose(z_up[..., 1], smpl[:, :22][:, [0, 1, 2, 4, 5, 7, 8, 10, 11, 9, 15, 16, 17, 18, 19, 20, 21], 2])
    for bad in (np.zeros((10, 21, 3)), np.zeros((10, 22)), np.full((3, 22, 3), np.nan)):
        with pytest.raises(ValueError):
            pg_motion.from_smpl(bad)
    with pytest.raises(ValueError):
        pg_motion.from_smpl(smpl, up="x")
    # A standing SMPL-like body, Z up as AMASS stores it, goes in as a clip.
    body = np.zeros((30, 22, 3))
    rest = world_rest()
    index = [0, 1, 2, 4, 5, 7, 8, 10, 11, 9, 15, 16, 17, 18, 19, 20, 21]
    for c, j in enumerate(index):
        x, y, z = rest[c]
        body[:, j] = (x, -z, y)
    body[:, :, 0] += np.linspace(0, 1, 30)[:, None]
    pg_motion.register(conn)
    frames = conn.execute("SELECT motion_frame_count(motion_features(%s, 30))", (pg_motion.from_smpl(body, up="z"),)).fetchone()[0]
    assert frames == 30
    assert np.allclose(pg_motion.from_smpl(body, up="z")[0], rest, atol=1e-6)


# Real clips for the Blender tests: three of each class, of different styles, spread over the set.
def exported_clips():
    rows = [line.split("\t") for line in (SHARED_DATA / "bandai2" / "clips.tsv").read_text().splitlines()[1:]]
    by_class = {}
    for row in rows:
        by_class.setdefault(row[1], {}).setdefault(row[2], row[0])
    return sorted(f for styles in by_class.values() for f in list(styles.values())[:3])


@pytest.fixture(scope="module")
def blender_exports(tmp_path_factory):
    """FBX and glTF copies of real clips, made by Blender's exporters (tests/blender_export.py),
    cached outside the work tree by what made them; with the BVH clips beside them."""
    if not (SHARED_DATA / "bandai2" / "clips.tsv").exists():
        pytest.skip(f"the Bandai Namco clips are not at {SHARED_DATA / 'bandai2'}")
    python = pathlib.Path(os.environ.get("PGM_BLENDER_VENV", "")) / "bin" / "python"
    if not python.exists():
        pytest.skip("Blender's Python module is not installed (tools/setup.sh with PGM_BLENDER=1)")
    clips = exported_clips()
    script = ROOT / "tests" / "blender_export.py"
    key = hashlib.sha256(script.read_bytes() + "\n".join(clips).encode()).hexdigest()[:16]
    cache = pathlib.Path(os.environ["PGM_BLENDER_VENV"]).parent / "exports" / key
    if not (cache / "done").exists():
        shutil.rmtree(cache, ignore_errors=True)
        subprocess.run([str(python), str(script), str(cache / "all")] + [str(SHARED_DATA / "bandai2" / c) for c in clips],
                       check=True, capture_output=True)
        for kind in ("fbx", "glb"):
            (cache / kind).mkdir()
            for f in (cache / "all").glob(f"*.{kind}"):
                f.rename(cache / kind / f.name)
        (cache / "done").touch()
    bvh = tmp_path_factory.mktemp("bvh")
    for c in clips:
        shutil.copyfile(SHARED_DATA / "bandai2" / c, bvh / c)
    return clips, cache, bvh


@pytest.mark.slow
def test_blender_exports_import_within_a_millimetre_of_the_bvh(conn, blender_exports):
    clips, cache, bvh = blender_exports
    assert len(clips) >= 20 and len({c.split("_")[1] for c in clips}) >= 5
    worst = 0.0
    for clip in clips:
        name = clip.removesuffix(".bvh.gz")
        text = gzip.decompress((bvh / clip).read_bytes()).decode()
        _, reference = clip_of(conn, "motion_joints_from_bvh(%s)", (text,))
        reference *= 0.01  # the Bandai Namco files are in centimetres
        for kind, sql in (("fbx", "motion_joints_from_fbx(%s)"), ("glb", "motion_joints_from_gltf(%s)")):
            fps, joints = clip_of(conn, sql, ((cache / kind / f"{name}.{kind}").read_bytes(),))
            assert joints.shape == reference.shape, (name, kind)
            assert fps == pytest.approx(30.0, abs=1e-3)
            gap = np.abs(joints - reference).max()
            worst = max(worst, gap)
            assert gap < 1e-3, f"{name}.{kind}: {gap * 1000:.3f} mm"
    print(f"worst gap over {len(clips)} clips, FBX and glTF: {worst * 1000:.4f} mm")
    # A take by the name motion_file_animations gives it; another name is told the takes there are.
    data = (cache / "fbx" / clips[0].replace(".bvh.gz", ".fbx")).read_bytes()
    (take, start, end), = conn.execute("SELECT * FROM motion_file_animations(%s)", (data,)).fetchall()
    _, by_name = clip_of(conn, "motion_joints_from_fbx(%s, animation => %s)", (data, take))
    assert by_name.shape[0] == round((end - start) * 30) + 1
    state, message = sqlstate_of(conn, "SELECT motion_joints_from_fbx(%s, animation => 'no such take')", (data,))
    assert state == "42704" and take in message


@pytest.mark.slow
def test_retrieval_over_the_exported_copies_gives_the_bvh_answers(conn, blender_exports):
    clips, cache, bvh = blender_exports
    tables = {"exchange_bvh": bvh, "exchange_fbx": cache / "fbx", "exchange_glb": cache / "glb"}
    for table, folder in tables.items():
        conn.execute(f"DROP TABLE IF EXISTS {table}")
        with open(os.devnull, "w") as log:
            assert load_motions.load(conn, [folder], table=table, out=log)["loaded"] == len(clips)
    try:
        names = [c.removesuffix(".bvh.gz") for c in clips]
        for name in names:
            answers = []
            for table in tables:
                # The query is the BVH copy of the clip; each table answers with its own copies.
                answers.append([r[0] for r in conn.execute(
                    f"SELECT t.name FROM {table} t ORDER BY t.features <~> (SELECT q.features FROM exchange_bvh q"
                    " WHERE q.name = %s), t.name LIMIT 10", (name,))])
            assert answers[0] == answers[1] == answers[2], name
            assert answers[0][0] == name
    finally:
        for table in tables:
            conn.execute(f"DROP TABLE IF EXISTS {table}")


@pytest.mark.slow
def test_a_long_fbx_take_is_cancellable_and_bounded(conn, blender_exports, tmp_path):
    """A take of 10,000 frames (a real clip's frames over and over), exported by Blender: a
    statement timeout ends its import with 57014, with the session whole after."""
    clips, cache, bvh = blender_exports
    n = 10_000
    long_fbx = cache / "long" / f"long_take_{n}.fbx"
    if not long_fbx.exists():
        lines = gzip.decompress((bvh / clips[0]).read_bytes()).decode().splitlines()
        at = next(i for i, line in enumerate(lines) if line.startswith("Frames:"))
        frames = [line for line in lines[at + 2:] if line.strip()]
        body = [frames[k % len(frames)] for k in range(n)]
        source = tmp_path / f"long_take_{n}.bvh"
        source.write_text("\n".join(lines[:at] + [f"Frames: {n}", lines[at + 1]] + body) + "\n")
        python = pathlib.Path(os.environ["PGM_BLENDER_VENV"]) / "bin" / "python"
        subprocess.run([str(python), str(ROOT / "tests" / "blender_export.py"), str(cache / "long"), str(source)],
                       check=True, capture_output=True)
    data = long_fbx.read_bytes()
    fps, joints = clip_of(conn, "motion_joints_from_fbx(%s)", (data,))
    assert joints.shape == (n, 17, 3)
    conn.execute("SET statement_timeout = '100ms'")
    try:
        state, _ = sqlstate_of(conn, "SELECT motion_joints_from_fbx(%s)", (data,))
        assert state == "57014"
    finally:
        conn.execute("RESET statement_timeout")
    assert conn.execute("SELECT 1").fetchone() == (1,)
