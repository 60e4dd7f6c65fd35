"""The Python client as a user meets it: the natural psycopg calls with Python numbers work without
casts, the installed `pg_motion` package sends numpy joint arrays in binary and reads
motion_features values into objects that agree with the server's own accessors, and its bulk
loader is a function."""

import decimal
import importlib.metadata
import os
import pathlib
import subprocess
import sys
import tomllib

import numpy as np
import psycopg
import pytest

from conftest import ROOT, generate_motions

import pg_motion


def test_the_package_is_installed_from_the_checkout_at_the_extension_version():
    cargo = tomllib.loads((ROOT / "Cargo.toml").read_text())["package"]["version"]
    assert importlib.metadata.version("pg_motion") == pg_motion.__version__ == cargo
    # A fresh interpreter elsewhere finds it too (no path set up by these tests).
    run = subprocess.run([sys.executable, "-c", "import pg_motion; print(pg_motion.__file__)"],
                         cwd="/", capture_output=True, text=True, env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert run.returncode == 0, run.stderr
    assert pathlib.Path(run.stdout.strip()).is_relative_to(ROOT / "python")


def test_python_numbers_need_no_casts(conn, walk_fixture):
    frames, fps = walk_fixture["joints"], walk_fixture["fps"]
    # Nested lists of floats arrive as double precision[], a float as double precision.
    by_floats = conn.execute("SELECT motion_features(%s, %s)::text", (frames, float(fps))).fetchone()[0]
    by_reals = conn.execute("SELECT motion_features(%s::real[], %s::real)::text", (frames, fps)).fetchone()[0]
    assert by_floats == by_reals
    # An int and a Decimal frame rate, and named parameters given as floats.
    for rate in (int(fps), decimal.Decimal(str(fps))):
        assert conn.execute("SELECT motion_features(%s, %s)::text", (frames, rate)).fetchone()[0] == by_reals
    assert conn.execute("SELECT motion_features(%s, %s, lambda_scale => %s)::text",
                        (frames, float(fps), 1.0)).fetchone()[0] == by_reals
    resampled = conn.execute("SELECT motion_resample(%s, %s, %s)", (frames, float(fps), 60.0)).fetchone()[0]
    assert len(resampled) == conn.execute("SELECT array_length(motion_resample(%s::real[], %s, 60), 1)",
                                          (frames, fps)).fetchone()[0]
    assert conn.execute("SELECT motion_variation(%s, 7) = motion_variation(%s::real[], 7)", (frames, frames)).fetchone()[0]
    asf, amc = (ROOT / "tests" / "fixtures" / "tiny.asf").read_text(), (ROOT / "tests" / "fixtures" / "tiny.amc").read_text()
    assert conn.execute("SELECT (motion_joints_from_amc(%s, %s, %s)).fps", (asf, amc, 60.0)).fetchone()[0] == 60.0
    # A value beyond real's range is an error, not infinity.
    with pytest.raises(psycopg.errors.NumericValueOutOfRange):
        conn.execute("SELECT motion_features(%s, %s)", (frames, 1e300))


@pytest.fixture
def client(database):
    with psycopg.connect(dbname=database, autocommit=True) as c:
        pg_motion.register(c)
        yield c


def test_numpy_arrays_go_in_as_joint_arrays(client, walk_fixture):
    # The shape users hold: frames x 17 joints x 3 (the fixture keeps [frames][51]).
    frames = np.array(walk_fixture["joints"], dtype=np.float64).reshape(-1, 17, 3)
    expected = client.execute("SELECT motion_features(%s::real[], %s::real)::text",
                              (walk_fixture["joints"], walk_fixture["fps"])).fetchone()[0]
    for array in (frames, frames.astype(np.float32), frames.reshape(len(frames), 51)):
        got = client.execute("SELECT motion_features(%s, %s)::text", (array, walk_fixture["fps"])).fetchone()[0]
        assert got == expected
    # Exactly the values, in binary: float32 round-trips bit for bit.
    back = client.execute("SELECT %s::real[]", (frames.astype(np.float32),)).fetchone()[0]
    assert np.array_equal(np.array(back, dtype=np.float32), frames.astype(np.float32))
    assert client.execute("SELECT array_dims(%s::real[])", (frames,)).fetchone()[0] == f"[1:{len(frames)}][1:17][1:3]"
    # Bad values are the server's to refuse, with its usual error.
    with pytest.raises(psycopg.errors.DataException, match="finite"):
        client.execute("SELECT motion_features(%s, 30)", (np.full((20, 17, 3), np.nan),))
    with pytest.raises(TypeError):
        client.execute("SELECT %s::real[]", (np.array(["a", "b"]),))


def test_motion_features_come_back_as_objects_that_agree_with_the_server(client, walk_fixture):
    frames = np.array(walk_fixture["joints"], dtype=np.float32).reshape(-1, 17, 3)
    binary = client.execute("SELECT motion_features(%s, %s)", (frames, 30.0), binary=True).fetchone()[0]
    text = client.execute("SELECT motion_features(%s, %s)", (frames, 30.0)).fetchone()[0]
    assert isinstance(binary, pg_motion.MotionFeatures) and isinstance(text, pg_motion.MotionFeatures)
    names = client.execute("SELECT motion_joint_names()").fetchone()[0]
    assert binary.joints == text.joints == tuple(names[1:])
    frame_count, fps = client.execute("SELECT motion_frame_count(f), motion_fps(f) FROM motion_features(%s, 30.0) f",
                                      (frames,)).fetchone()
    for f in (binary, text):
        assert (f.frames, f.fps) == (frame_count, fps) == (len(frames), 30.0)
        assert f.trajectory.shape == (16, 17, 3) and f.quantum == pytest.approx(0.025)
        for joint in f.joints:
            codes, runs, speed = client.execute(
                "SELECT motion_codes(f, %s), ARRAY(SELECT ARRAY[space, frames] FROM motion_runs(f, %s)),"
                " motion_speed(f, %s) FROM motion_features(%s, 30.0) f", (joint, joint, joint, frames)).fetchone()
            assert f.codes[joint].tolist() == codes
            assert [list(r) for r in f.runs(joint)] == runs
            assert f.speed[joint] == pytest.approx(speed, rel=1e-6)
    assert np.array_equal(binary.trajectory, text.trajectory)
    assert binary.code_samples is not None and all(len(v) == 16 for v in binary.code_samples.values())
    assert binary.part is None and text.part is None
    # A query of a part of the body carries its joints, in either form.
    for binary_form in (True, False):
        part = client.execute("SELECT motion_part(motion_features(%s, 30.0), 'lower_body')", (frames,),
                              binary=binary_form).fetchone()[0]
        assert part.part == ("root", "lhip", "rhip", "lknee", "rknee", "lankle", "rankle", "ltoe", "rtoe")
        assert np.array_equal(part.trajectory, binary.trajectory) and not part.tracked
    # A query of three tracked points (the head and wrists alone, NaN elsewhere) says so.
    points = np.array(frames, dtype=np.float32)
    points[:, [j for j in range(17) if j not in (10, 15, 16)], :] = np.nan
    for binary_form in (True, False):
        tracked = client.execute("SELECT motion_features(%s::real[], 30.0)", (points.tolist(),),
                                 binary=binary_form).fetchone()[0]
        assert tracked.tracked and tracked.part == ("head", "lwrist", "rwrist"), tracked.part
    # Arrays of values and NULLs load too.
    many = client.execute("SELECT ARRAY[motion_features(%s, 30.0), NULL]", (frames,), binary=True).fetchone()[0]
    assert many[0].codes["lwrist"].tolist() == binary.codes["lwrist"].tolist() and many[1] is None


def test_a_damaged_value_is_refused_on_the_client():
    with pytest.raises(ValueError):
        pg_motion.MotionFeatures.from_binary(b"\x02\x00" + bytes(10), tuple(f"j{i}" for i in range(16)))


def test_the_bulk_loader_is_a_function(client, tmp_path):
    folder = tmp_path / "clips"
    generate_motions.generate(folder, per_class=1, seed=5)
    (folder / "broken.bvh").write_text("HIERARCHY\nROOT x {\n")
    client.execute("DROP TABLE IF EXISTS py_loaded")
    with open(tmp_path / "log", "w") as log:
        s = pg_motion.load_motions(client, [folder], table="py_loaded", labels=[folder / "labels.tsv"], out=log)
    assert s["loaded"] >= 5 and [pathlib.Path(p).name for p, _ in s["failed"]] == ["broken.bvh"]
    rows = client.execute("SELECT features FROM py_loaded ORDER BY id", binary=True).fetchall()
    assert len(rows) == s["loaded"] and all(isinstance(r[0], pg_motion.MotionFeatures) for r in rows)
    with open(tmp_path / "log", "w") as log:
        again = pg_motion.load_motions(client, [folder], table="py_loaded", labels=[folder / "labels.tsv"], out=log)
    assert (again["loaded"], again["already_loaded"]) == (0, s["loaded"])
    client.execute("DROP TABLE py_loaded")
