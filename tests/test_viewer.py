"""The browser viewer (pg-motion-view) as a user meets it: started on a free port against the test
database, its pages driven in the system's headless Chromium, its API called as the page calls
it. The browser tests skip where Chromium is absent; tools/setup.sh installs it."""

import http.client
import io
import json
import os
import pathlib
import shutil
import time
import urllib.parse
import urllib.request

import numpy as np
import psycopg
import pytest

from browser import FIGURE_PIXELS, chromium, chromium_missing, open_page, start_viewer, stop_viewer, wait_for, wait_for_page
from conftest import ROOT, generate_motions, load_generated, restore_default_model
from gltf_files import synthetic_gltf
from pg_motion import join_clips, register
from pg_motion.viewer import wire
from pg_motion.viewer.server import CONTEXT_SECONDS

K = 5
SCREENSHOT = ROOT / "docs" / "images" / "viewer-query.png"


@pytest.fixture(scope="module")
def library(database, tmp_path_factory):
    """A library of generated clips (six classes), a takes table cut into segments, a table that
    is no library, and new clips to upload (another seed: neither they nor variations of them
    are in the library)."""
    folder = tmp_path_factory.mktemp("viewer_clips")
    uploads = tmp_path_factory.mktemp("viewer_uploads")
    generate_motions.generate(uploads, per_class=1, seed=808)
    with psycopg.connect(dbname=database, autocommit=True) as c:
        load_generated(c, folder, "viewer_motions", per_class=6, seed=31)
        c.execute("CREATE INDEX ON viewer_motions USING gist (features)")
        register(c, arrays=True)
        names = c.execute("SELECT motion_joint_names()").fetchone()[0]
        c.execute("DROP TABLE IF EXISTS viewer_segments, viewer_takes, viewer_plain")
        c.execute("CREATE TABLE viewer_takes (id bigint PRIMARY KEY, name text, fps real NOT NULL, joints real[] NOT NULL)")
        c.execute("CREATE TABLE viewer_segments (take_id bigint NOT NULL REFERENCES viewer_takes ON DELETE CASCADE,"
                  " start_frame integer NOT NULL, end_frame integer NOT NULL, features motion_features NOT NULL,"
                  " PRIMARY KEY (take_id, start_frame, end_frame))")
        c.execute("CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON viewer_takes FOR EACH ROW"
                  " EXECUTE FUNCTION motion_segments_trigger('viewer_segments', 'id', 'joints', 'fps')")
        rows = c.execute("SELECT joints FROM viewer_motions ORDER BY id", binary=True).fetchall()
        joints, spans = join_clips([r[0] for r in rows[::3]], names)
        c.execute("INSERT INTO viewer_takes VALUES (1, 'session one', 30, %s)", (joints,))
        c.execute("CREATE INDEX ON viewer_segments USING gist (features)")
        c.execute("CREATE TABLE viewer_plain (id bigint PRIMARY KEY, name text)")
        kick = c.execute("SELECT id FROM viewer_motions WHERE label = 'kick' ORDER BY id LIMIT 1").fetchone()[0]
    yield {"kick": kick, "upload": uploads / "kick_001.bvh", "folder": uploads}
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS viewer_segments, viewer_takes, viewer_plain, viewer_motions")


@pytest.fixture(scope="module")
def viewer(database, library):
    """The viewer, read-only, on a free port; stopped with Ctrl-C at the end, which must end it
    cleanly."""
    proc, url = start_viewer(f"dbname={database}", "--table", "viewer_motions")
    yield url
    code, err = stop_viewer(proc)
    assert code == 0, f"the viewer did not stop cleanly on Ctrl-C: {code}\n{err}"
    assert "Traceback" not in err


@pytest.fixture(scope="module")
def browser():
    missing = chromium_missing()
    if missing:
        pytest.skip(missing)
    with chromium() as driver:
        yield driver


def get(url, path, **params):
    """GET an API path: (status, JSON body or bytes)."""
    full = url.rstrip("/") + path + ("?" + urllib.parse.urlencode(params) if params else "")
    try:
        with urllib.request.urlopen(full, timeout=60) as r:
            data, status, kind = r.read(), r.status, r.headers.get("Content-Type", "")
    except urllib.error.HTTPError as e:
        data, status, kind = e.read(), e.code, e.headers.get("Content-Type", "")
    return status, json.loads(data) if kind.startswith("application/json") else data


def post_files(url, files, fields=None):
    """POST multipart/form-data to /api/upload, as the page's form does: (status, JSON)."""
    boundary = "pgmotionboundary7d1e"
    body = io.BytesIO()
    for name, value in (fields or {}).items():
        body.write(f"--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"\r\n\r\n{value}\r\n".encode())
    for filename, data in files:
        body.write(f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"{filename}\"\r\n"
                   "Content-Type: application/octet-stream\r\n\r\n".encode() + data + b"\r\n")
    body.write(f"--{boundary}--\r\n".encode())
    req = urllib.request.Request(url.rstrip("/") + "/api/upload", data=body.getvalue(), method="POST",
                                 headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def figure_pixels(driver):
    return [driver.execute_script(FIGURE_PIXELS, c) for c in driver.find_elements("css selector", ".figure canvas.fig")]


# ----------------------------------------------------------------------------- in the browser

def test_the_query_page_plays_the_query_and_its_answers_side_by_side(viewer, library, browser):
    open_page(browser, f"{viewer}#/query?table=viewer_motions&id={library['kick']}&k={K}")
    assert browser.execute_script("return window.pgm.figures") == K + 1
    assert len(browser.find_elements("css selector", ".figure.answer")) == K
    # Every figure is drawn: its canvas holds the figure's dark pixels, not only the background.
    pixels = figure_pixels(browser)
    assert len(pixels) == K + 1 and min(pixels) > 300, pixels
    # Playback moves: the query's canvas a second apart.
    canvas = browser.find_element("css selector", ".figure.query canvas.fig")
    before = canvas.screenshot_as_png
    time.sleep(1)
    assert canvas.screenshot_as_png != before
    # Pause holds the frame; the scrub bar moves it.
    browser.find_element("id", "play").click()
    time.sleep(0.2)
    held = canvas.screenshot_as_png
    time.sleep(0.6)
    assert canvas.screenshot_as_png == held
    browser.execute_script("const s = document.getElementById('scrub');"
                           " s.value = (Number(s.value) + 500) % 1000; s.dispatchEvent(new Event('input'));")
    time.sleep(0.2)
    assert canvas.screenshot_as_png != held
    # The joints motion_explain says were compared are marked on the answers, with the verdict.
    first = browser.find_element("css selector", ".figure.answer")
    assert first.find_elements("css selector", ".chip")
    assert "tree: similar" in first.text or "tree: dissimilar" in first.text
    assert "score" in first.text and "kick" in first.text
    SCREENSHOT.parent.mkdir(exist_ok=True)
    if os.environ.get("PGM_SCREENSHOTS") == "1" or not SCREENSHOT.exists():
        browser.save_screenshot(str(SCREENSHOT))


def test_clicking_an_answer_makes_it_the_query(viewer, library, browser):
    open_page(browser, f"{viewer}#/query?table=viewer_motions&id={library['kick']}&k={K}")
    answer = browser.find_elements("css selector", ".figure.answer")[1]
    new_id = answer.get_attribute("data-id")
    name = answer.find_element("css selector", ".title").text.split(". ", 1)[1]
    answer.find_element("css selector", ".title").click()
    wait_for(browser, f"location.hash.includes('id={new_id}')")
    wait_for_page(browser)
    assert browser.find_element("css selector", ".figure.query .title").text == f"query: {name}"
    ids = [e.get_attribute("data-id") for e in browser.find_elements("css selector", ".figure.answer")]
    assert new_id not in ids and len(ids) == K


def upload_in_page(browser, viewer, *paths):
    open_page(browser, f"{viewer}#/query?table=viewer_motions")
    browser.find_element("css selector", "input[type=file]").send_keys("\n".join(str(p) for p in paths))
    browser.execute_script("document.querySelector('select[name=k]').value = '5'")
    browser.find_element("xpath", "//button[text()='Upload']").click()


def test_an_uploaded_bvh_file_gets_answers(viewer, library, browser, conn):
    rows = conn.execute("SELECT count(*) FROM viewer_motions").fetchone()[0]
    upload_in_page(browser, viewer, library["upload"])
    wait_for(browser, "location.hash.includes('upload=')")
    wait_for_page(browser)
    assert browser.execute_script("return window.pgm.figures") == K + 1
    assert browser.find_element("css selector", ".figure.query .title").text == "query: kick_001"
    assert min(figure_pixels(browser)) > 300
    labels = [e.text for e in browser.find_elements("css selector", ".figure.answer .muted")]
    assert sum("kick" in t for t in labels) >= 3, labels
    # Not stored: a read-only viewer writes nothing.
    assert conn.execute("SELECT count(*) FROM viewer_motions").fetchone()[0] == rows


def test_an_uploaded_gltf_file_gets_answers(viewer, library, browser, tmp_path):
    clip = tmp_path / "walk_001.glb"
    clip.write_bytes(synthetic_gltf(binary=True))
    upload_in_page(browser, viewer, clip)
    wait_for(browser, "location.hash.includes('upload=')")
    wait_for_page(browser)
    assert browser.execute_script("return window.pgm.figures") == K + 1
    assert browser.find_element("css selector", ".figure.query .title").text == "query: walk_001"
    assert min(figure_pixels(browser)) > 300


def test_a_damaged_upload_shows_its_sqlstate_and_the_viewer_keeps_serving(viewer, library, browser, tmp_path):
    damaged = tmp_path / "damaged.bvh"
    text = library["upload"].read_text()
    damaged.write_text(text[: text.index("MOTION")] + "MOTION\nFrames: 3\nFrame Time: 0.0333\n1 2 3\n")
    upload_in_page(browser, viewer, damaged)
    error = wait_for(browser, "!document.getElementById('error').hidden && document.getElementById('error').textContent")
    assert "SQLSTATE 22P02" in error, error
    assert "Traceback" not in error
    open_page(browser, f"{viewer}#/query?table=viewer_motions&id={library['kick']}&k={K}")
    assert browser.execute_script("return window.pgm.figures") == K + 1
    assert browser.find_element("id", "error").get_attribute("hidden") is not None


def test_a_long_take_hit_plays_its_window_in_its_take(viewer, library, browser):
    open_page(browser, f"{viewer}#/takes?segments=viewer_segments&table=viewer_motions&id={library['kick']}&k=5")
    hits = browser.find_elements("css selector", ".timeline .hit")
    assert len(hits) == 5
    hits[0].click()
    wait_for(browser, "window.pgm.figures === 2 && window.pgm.ready")
    window = browser.find_element("css selector", "[data-role=window] canvas.fig")
    assert browser.execute_script(FIGURE_PIXELS, window) > 300
    before = window.screenshot_as_png
    time.sleep(1)
    assert window.screenshot_as_png != before
    # The window plays in its take from a second before the hit.
    title = browser.find_element("css selector", "[data-role=window] .title").text
    start, end = map(int, title.rsplit("frames ", 1)[1].split("-"))
    first = browser.execute_script("return window.pgm.stage.figures[1].clip.firstFrame")
    assert first == max(0, start - round(CONTEXT_SECONDS * 30))


def test_the_library_page_lists_filters_and_draws_stills(viewer, library, browser):
    open_page(browser, f"{viewer}#/library?table=viewer_motions&label=wave")
    cards = browser.find_elements("css selector", ".card")
    assert len(cards) == 6 and all("wave" in c.text for c in cards)
    stills = browser.find_elements("css selector", ".card canvas.still")
    assert min(browser.execute_script(FIGURE_PIXELS, s) for s in stills) > 100
    cards[0].click()
    wait_for(browser, "window.pgm.page === 'query'")
    wait_for_page(browser)
    assert browser.execute_script("return window.pgm.figures") == 11


def test_a_table_that_is_no_library_shows_the_error_in_the_page(viewer, library, browser):
    open_page(browser, f"{viewer}#/library?table=viewer_plain")
    error = browser.find_element("id", "error").text
    assert "no motion_features column" in error and "SQLSTATE 42703" in error


# ----------------------------------------------------------------------------- the API

def test_joints_reach_the_browser_compactly(viewer, library, database):
    status, data = get(viewer, "/api/clip", table="viewer_motions", id=library["kick"])
    assert status == 200
    positions, fps, first, step = wire.decode(data)
    with psycopg.connect(dbname=database) as c:
        register(c, arrays=True)
        joints = c.execute("SELECT joints FROM viewer_motions WHERE id = %s", (library["kick"],), binary=True).fetchone()[0]
    assert positions.shape == joints.shape and (fps, first, step) == (30.0, 0, 1)
    extent = float(np.ptp(joints))
    assert np.abs(positions - joints).max() <= extent / 65535
    # A 4 s clip of 120 fps mocap: thinned to 60 fps, 2 bytes a number.
    clip = np.random.default_rng(1).normal(size=(480, 17, 3)).astype(np.float32)
    message = wire.encode(clip, 120.0)
    assert len(message) <= 40_000
    assert wire.decode(message)[0].shape == (240, 17, 3)


def test_errors_are_the_sql_errors_message_and_sqlstate(viewer, library, conn):
    cases = [
        (dict(path="/api/library", table="no_such_table"), "42P01"),
        (dict(path="/api/library", table="viewer_plain"), "42703"),
        (dict(path="/api/query", table="viewer_motions", id="x"), "22P02"),
        (dict(path="/api/query", table="viewer_motions", id=library["kick"], k=99), "22023"),
        (dict(path="/api/query", table="viewer_motions; DROP TABLE viewer_plain"), "42602"),
        (dict(path="/api/takes", segments="viewer_motions", id=library["kick"]), "42809"),
        (dict(path="/api/query", table="viewer_motions", upload="forgotten"), "22023"),
    ]
    for params, sqlstate in cases:
        path = params.pop("path")
        status, body = get(viewer, path, **params)
        assert status >= 400 and body["sqlstate"] == sqlstate, (path, params, body)
        assert "Traceback" not in json.dumps(body)
    assert conn.execute("SELECT to_regclass('viewer_plain') IS NOT NULL").fetchone()[0]
    # No active model: <~>'s own error.
    conn.execute("UPDATE motion.models SET is_active = false")
    try:
        status, body = get(viewer, "/api/query", table="viewer_motions", id=library["kick"])
        assert body["sqlstate"] == "55000", body
    finally:
        restore_default_model(conn)
    assert get(viewer, "/api/query", table="viewer_motions", id=library["kick"])[0] == 200


def test_uploads_are_checked_and_never_stored_by_a_read_only_viewer(viewer, library, conn):
    rows = conn.execute("SELECT count(*) FROM viewer_motions").fetchone()[0]
    status, body = post_files(viewer, [("kick_001.bvh", library["upload"].read_bytes())])
    assert status == 200 and body["frames"] > 0
    status, answers = get(viewer, "/api/query", table="viewer_motions", upload=body["upload"], k=3)
    assert status == 200 and len(answers["answers"]) == 3
    # A glTF file goes in as it is, and is answered like a BVH one.
    status, gltf = post_files(viewer, [("walk_001.glb", synthetic_gltf(binary=True))])
    assert status == 200 and gltf["frames"] == 31 and gltf["fps"] == 30
    status, answers = get(viewer, "/api/query", table="viewer_motions", upload=gltf["upload"], k=3)
    assert status == 200 and len(answers["answers"]) == 3
    assert post_files(viewer, [("a.fbx", b"not an fbx file")])[1]["sqlstate"] == "22P02"
    assert post_files(viewer, [("a.bvh", b"HIERARCHY\x00")])[1]["sqlstate"] == "22021"
    assert post_files(viewer, [("a.txt", b"x")])[1]["sqlstate"] == "22023"
    req = urllib.request.Request(viewer + "api/store", method="POST", data=json.dumps({"upload": body["upload"]}).encode(),
                                 headers={"Content-Type": "application/json"})
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(req, timeout=30)
    assert e.value.code == 403 and json.loads(e.value.read())["sqlstate"] == "25006"
    # Over the importers' file limit: refused from its Content-Length, before a byte is read.
    host = urllib.parse.urlsplit(viewer)
    c = http.client.HTTPConnection(host.hostname, host.port, timeout=30)
    c.putrequest("POST", "/api/upload")
    c.putheader("Content-Type", "multipart/form-data; boundary=x")
    c.putheader("Content-Length", str(3 << 30))
    c.endheaders()
    r = c.getresponse()
    assert r.status == 413 and json.loads(r.read())["sqlstate"] == "54000"
    c.close()
    assert conn.execute("SELECT count(*) FROM viewer_motions").fetchone()[0] == rows


def test_a_viewer_that_may_store_stores_an_upload_when_asked(database, library, conn):
    proc, url = start_viewer(f"dbname={database}", "--table", "viewer_motions", "--allow-store")
    try:
        status, body = post_files(url, [("kick_001.bvh", library["upload"].read_bytes())])
        assert status == 200
        req = urllib.request.Request(url + "api/store", method="POST",
                                     data=json.dumps({"upload": body["upload"], "label": "kick", "name": "uploaded kick"}).encode(),
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=30) as r:
            stored = json.loads(r.read())
        row = conn.execute("SELECT name, label, motion_frame_count(features) FROM viewer_motions WHERE id = %s",
                           (stored["id"],)).fetchone()
        assert row == ("uploaded kick", "kick", body["frames"])
        conn.execute("DELETE FROM viewer_motions WHERE id = %s", (stored["id"],))
    finally:
        assert stop_viewer(proc)[0] == 0


def test_every_statement_has_a_time_limit(database, library):
    """A statement that waits (here on a lock another session holds) ends at the viewer's
    statement_timeout with 57014, and the viewer goes on serving."""
    proc, url = start_viewer(f"dbname={database}", "--table", "viewer_motions", "--statement-timeout", "500")
    try:
        with psycopg.connect(dbname=database) as holder:
            holder.execute("LOCK TABLE viewer_motions IN ACCESS EXCLUSIVE MODE")
            started = time.monotonic()
            status, body = get(url, "/api/library", table="viewer_motions")
            assert body["sqlstate"] == "57014" and time.monotonic() - started < 5, body
        assert get(url, "/api/library", table="viewer_motions")[0] == 200
    finally:
        assert stop_viewer(proc)[0] == 0


def test_a_database_that_cannot_be_reached_is_an_error_at_start():
    with pytest.raises(RuntimeError, match="cannot connect to the database"):
        start_viewer("host=/nonexistent dbname=nothing")


# ----------------------------------------------------------------------------- in notebooks

def test_animate_answers_draws_the_query_beside_its_answers(library, conn, tmp_path):
    from PIL import Image, ImageChops

    import pg_motion

    out = tmp_path / "answers.gif"
    pg_motion.animate_answers(conn, "viewer_motions", library["kick"], k=2, out=str(out))
    seconds = conn.execute("SELECT motion_frame_count(features) / fps FROM viewer_motions WHERE id = %s",
                           (library["kick"],)).fetchone()[0]
    gif = Image.open(out)
    assert gif.size[0] == 3 * gif.size[1]                       # three figures side by side
    assert abs(gif.n_frames - round(seconds * pg_motion.animation.MAX_FPS)) <= 1
    first = gif.convert("RGB")
    gif.seek(gif.n_frames // 2)
    middle = gif.convert("RGB")
    assert ImageChops.difference(first, middle).getbbox() is not None   # it moves
    dark = int((np.asarray(middle).sum(axis=2) < 300).sum())
    assert dark > 500                                             # and draws figures
    skel = pg_motion.skeleton(conn)
    assert skel.parents[skel.names.index("lwrist")] == skel.names.index("lelbow")
    with pytest.raises(LookupError):
        pg_motion.animate_answers(conn, "viewer_motions", -1, k=2, out=str(out))
