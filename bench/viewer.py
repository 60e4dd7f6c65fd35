#!/usr/bin/env python3
"""The viewer at 100,000 rows, as a user meets it: a new clip's file uploaded, its top 10 through
the GiST index, the joints of the 11 clips the query page plays, and the page in a real browser.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/viewer.py [--rows 100000] [--queries 40] [--out viewer_100k]

Reports, per query (p50 / p95):
- upload: the file sent, imported by the server's importer, its features computed;
- top 10: /api/query, the answers with their scores and motion_explain, through the index;
- page data: what the query page asks for, one request after another: /api/query, the query's
  joints (/api/clip) and the answers' (/api/clips);
- bytes per answer clip as sent (the joints messages, gzip where the client accepts it), and per
  4 s of clip;
- first frame: in headless Chromium, from loading the query page to its first frame with every
  figure drawn (window.pgm.firstFrameMs, measured by the page).

The library is bench/index.py's (the real clips but a held-out group, and variations of them),
here with their joints so the viewer can draw them; the queries are files of the held-out group
(Bandai-2 style `normal`, HDM05 actor `dg`: other performers and another session), half from
each source, read from ../shared/data as a user would upload them. Writes
bench/results/OUT.json and OUT.md.
"""

import argparse
import gzip
import http.client
import json
import pathlib
import statistics
import sys
import time
import urllib.parse

import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from browser import chromium, chromium_missing, open_page, start_viewer, stop_viewer  # noqa: E402

sys.path.insert(0, str(ROOT / "bench"))
from index import HELD_OUT, add_variations  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
TABLE = "bench_viewer"


def build(rows, source):
    """TABLE: the real clips but the held-out group, then variations of them (joints and
    features), up to `rows`."""
    with psycopg.connect(autocommit=True) as c:
        c.execute(f"DROP TABLE IF EXISTS {TABLE}")
        c.execute(f"CREATE TABLE {TABLE} (id bigserial PRIMARY KEY, name text, label text, fps real NOT NULL,"
                  " joints real[] NOT NULL, features motion_features)")
        c.execute(f"ALTER TABLE {TABLE} ALTER COLUMN joints SET STORAGE EXTERNAL, ALTER COLUMN joints SET STATISTICS 0")
        c.execute(f"INSERT INTO {TABLE} (name, label, fps, joints, features) SELECT name, label, fps, joints, features"
                  f" FROM {source} WHERE NOT {HELD_OUT}")
        base = c.execute(f"SELECT count(*) FROM {TABLE}").fetchone()[0]
    variants = max(0, -(-(rows - base) // base))
    started = time.monotonic()
    add_variations(variants, f"INSERT INTO {TABLE} (name, label, fps, joints, features)"
                   " SELECT name || ' ~{v}', label, fps, j, motion_features(j, fps) FROM " + source
                   + ", LATERAL (SELECT motion_variation(joints, {v} * 1000003 + id, {v} % 2 = 0) AS j) x"
                   + f" WHERE NOT {HELD_OUT}")
    with psycopg.connect(autocommit=True) as c:
        c.execute(f"DELETE FROM {TABLE} WHERE id > %s", (rows,))
        fill = time.monotonic() - started
        started = time.monotonic()
        c.execute(f"CREATE INDEX {TABLE}_features ON {TABLE} USING gist (features)")
        index = time.monotonic() - started
        c.execute(f"VACUUM ANALYZE {TABLE}")
        count = c.execute(f"SELECT count(*) FROM {TABLE}").fetchone()[0]
    return count, fill, index


def query_files(source, queries):
    """(files, fps) to upload for the new-clip queries: half Bandai-2 BVH, half HDM05 ASF+AMC."""
    with psycopg.connect() as c:
        rows = c.execute(
            f"(SELECT meta FROM {source} WHERE {HELD_OUT} AND meta ? 'style' ORDER BY md5(id::text) LIMIT %s)"
            f" UNION ALL (SELECT meta FROM {source} WHERE {HELD_OUT} AND meta ? 'actor' ORDER BY md5(id::text) LIMIT %s)",
            (queries - queries // 2, queries // 2)).fetchall()
    out = []
    for (meta,) in rows:
        folder = DATA / meta["folder"]
        files = [folder / meta["file"]]
        if meta["file"].lower().endswith((".amc", ".amc.gz")):
            files.insert(0, folder / meta["skeleton"] if "skeleton" in meta else next(folder.glob(f"HDM_{meta['actor']}.asf")))
        out.append((files, meta.get("fps", "120")))
    return out


class Client:
    """One keep-alive HTTP connection to the viewer, as a browser tab holds."""

    def __init__(self, url):
        u = urllib.parse.urlsplit(url)
        self.conn = http.client.HTTPConnection(u.hostname, u.port, timeout=120)

    def request(self, method, path, body=None, headers=None):
        self.conn.request(method, path, body=body, headers=headers or {})
        r = self.conn.getresponse()
        data = r.read()
        if r.status != 200:
            raise RuntimeError(f"{path}: {r.status} {data[:300]!r}")
        return data, r.getheader("Content-Encoding")

    def upload(self, files, fps):
        boundary = "benchviewer2f0c"
        parts = [f"--{boundary}\r\nContent-Disposition: form-data; name=\"fps\"\r\n\r\n{fps}\r\n".encode()]
        for f in files:
            parts.append(f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"{f.name}\"\r\n"
                         "Content-Type: application/octet-stream\r\n\r\n".encode() + f.read_bytes() + b"\r\n")
        parts.append(f"--{boundary}--\r\n".encode())
        data, _ = self.request("POST", "/api/upload", b"".join(parts),
                               {"Content-Type": f"multipart/form-data; boundary={boundary}"})
        return json.loads(data)


def percentile(values, p):
    values = sorted(values)
    return values[min(len(values) - 1, int(round(p / 100 * (len(values) - 1))))]


def run(rows, queries, source, browser_pages):
    count, fill, index = build(rows, source)
    files = query_files(source, queries)
    proc, url = start_viewer("", "--table", TABLE)
    out = {"rows": count, "fill_seconds": round(fill, 1), "index_build_seconds": round(index, 1),
           "queries": len(files)}
    try:
        client = Client(url)
        uploads, tops, pages, clip_bytes, clip_gzip, clip_seconds, tokens = [], [], [], [], [], [], []
        plan_uses_index = None
        for k, (paths, fps) in enumerate(files):
            t0 = time.perf_counter()
            up = client.upload(paths, fps)
            t1 = time.perf_counter()
            token = up["upload"]
            tokens.append(token)
            data, _ = client.request("GET", f"/api/query?table={TABLE}&upload={token}&k=10")
            t2 = time.perf_counter()
            answers = json.loads(data)["answers"]
            client.request("GET", f"/api/clip?upload={token}", headers={"Accept-Encoding": "gzip"})
            ids = ",".join(str(a["id"]) for a in answers)
            body, enc = client.request("GET", f"/api/clips?table={TABLE}&ids={ids}", headers={"Accept-Encoding": "gzip"})
            t3 = time.perf_counter()
            raw = gzip.decompress(body) if enc == "gzip" else body
            clip_bytes.append((len(raw) - 4) / len(answers))
            clip_gzip.append(len(body) / len(answers))
            clip_seconds.append(statistics.mean(a["seconds"] for a in answers))
            if k:  # the first query warms the caches
                uploads.append(t1 - t0)
                tops.append(t2 - t1)
                pages.append(t3 - t1)
        with psycopg.connect() as c:
            plan = "\n".join(r[0] for r in c.execute(
                f"EXPLAIN SELECT id FROM {TABLE} ORDER BY features <~> (SELECT features FROM {TABLE} LIMIT 1) LIMIT 10"))
            plan_uses_index = f"{TABLE}_features" in plan
        ms = lambda xs, p: round(percentile(xs, p) * 1000, 1)  # noqa: E731
        per_second = statistics.median(b / s for b, s in zip(clip_bytes, clip_seconds))
        per_second_gz = statistics.median(b / s for b, s in zip(clip_gzip, clip_seconds))
        out.update({
            "plan_uses_index": plan_uses_index,
            "upload_ms": {"p50": ms(uploads, 50), "p95": ms(uploads, 95)},
            "top10_ms": {"p50": ms(tops, 50), "p95": ms(tops, 95)},
            "page_data_ms": {"p50": ms(pages, 50), "p95": ms(pages, 95)},
            "clip_bytes_median": int(statistics.median(clip_bytes)),
            "clip_bytes_gzip_median": int(statistics.median(clip_gzip)),
            "clip_seconds_median": round(statistics.median(clip_seconds), 2),
            "bytes_per_4s_clip": int(4 * per_second),
            "bytes_per_4s_clip_gzip": int(4 * per_second_gz),
        })
        missing = chromium_missing()
        if missing:
            out["first_frame_ms"] = f"not measured: {missing}"
        else:
            firsts = []
            with chromium() as driver:
                # The latest uploads: the viewer keeps only the last few.
                for token in tokens[-browser_pages:]:
                    open_page(driver, f"{url}#/query?table={TABLE}&upload={token}&k=10")
                    error = driver.execute_script("const e = document.getElementById('error'); return e.hidden ? null : e.textContent")
                    if error:
                        raise RuntimeError(f"the query page shows an error: {error}")
                    firsts.append(driver.execute_script("return window.pgm.firstFrameMs"))
            firsts = firsts[1:]
            out["first_frame_ms"] = {"p50": round(percentile(firsts, 50)), "p95": round(percentile(firsts, 95)),
                                     "pages": len(firsts)}
    finally:
        stop_viewer(proc)
    print(json.dumps(out))
    return out


def write(out, name, command):
    results = ROOT / "bench" / "results"
    (results / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")
    ff = out["first_frame_ms"]
    ff = f"{ff['p50']} / {ff['p95']} ms ({ff['pages']} pages)" if isinstance(ff, dict) else ff
    lines = [
        "# The viewer at scale", "",
        f"Command: `{command}`; one viewer process (4 pooled connections), one client, on the cluster of tools/run.sh.",
        f"Library: {out['rows']} rows (the real clips but the held-out group, and motion_variations of them, with joints),"
        f" filled in {out['fill_seconds']} s, GiST index built in {out['index_build_seconds']} s;"
        f" `<~>` plans use the index: {out['plan_uses_index']}.",
        f"Queries: {out['queries']} files of the held-out group (Bandai-2 style normal BVH, HDM05 actor dg ASF/AMC),"
        " uploaded as a user would; the first warms the caches and is not counted.", "",
        "| measure | p50 | p95 |", "|---|---|---|",
        f"| upload: file sent, imported, features computed | {out['upload_ms']['p50']} ms | {out['upload_ms']['p95']} ms |",
        f"| top 10 through the index, with motion_explain (/api/query) | {out['top10_ms']['p50']} ms | {out['top10_ms']['p95']} ms |",
        f"| the query page's data: /api/query, /api/clip, /api/clips | {out['page_data_ms']['p50']} ms | {out['page_data_ms']['p95']} ms |",
        f"| first frame in headless Chromium (SwiftShader) from page load | {ff} | |", "",
        f"Joints sent per answer clip (median clip {out['clip_seconds_median']} s): {out['clip_bytes_median']} bytes,"
        f" {out['clip_bytes_gzip_median']} gzipped; per 4 s of clip: {out['bytes_per_4s_clip']} bytes,"
        f" {out['bytes_per_4s_clip_gzip']} gzipped.", ""]
    (results / f"{name}.md").write_text("\n".join(lines))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", type=int, default=100_000)
    ap.add_argument("--queries", type=int, default=40)
    ap.add_argument("--browser-pages", type=int, default=11, help="query pages loaded in Chromium (the first not counted)")
    ap.add_argument("--source", default="motions")
    ap.add_argument("--out", default="viewer_100k")
    ap.add_argument("--keep", action="store_true", help=f"keep table {TABLE} afterwards")
    args = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"bench/viewer.py needs the real clips' files in {DATA}")
    out = run(args.rows, args.queries, args.source, args.browser_pages)
    write(out, args.out, "python bench/viewer.py " + " ".join(sys.argv[1:]))
    if not args.keep:
        with psycopg.connect(autocommit=True) as c:
            c.execute(f"DROP TABLE IF EXISTS {TABLE}")


if __name__ == "__main__":
    main()
