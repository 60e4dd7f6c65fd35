"""Bulk loader: a folder of mocap files into a table whose motion_features column fills itself.

    pg_motion.load_motions(conn, ["clips/"], table="motions", labels=["clips/clips.tsv"])
    python3 tools/load_motions.py FOLDER [FOLDER ...] [--table motions]
        [--labels clips.tsv | --label-pattern REGEX] [--fps 30] [--batch 200] [--batch-mb 2]
        [--workers 2]

- Reads .bvh, .amc and their .gz. An .amc takes its skeleton from the TSV's `skeleton` column,
  else from the .asf in its folder whose name starts its own (HDM_bd.asf for HDM_bd_*.amc), else
  from the folder's only .asf.
- Labels: from a TSV whose first column is the file name (a `class` or `label` column gives the
  label; every column also lands in `meta`), or from the file name by a regular expression with a
  group named `label`; by default the file name up to its first digit or `_NNN`.
- Loads in batches (at most `batch` files and about `batch_mb` MB of text): one INSERT ... SELECT a
  batch, its files sent as binary text[] parameters and parsed in the server
  (motion_joints_from_bvh / _amc, once a file); the table's trigger computes the features. Files
  are read, decompressed and hashed in a background thread while `workers` connections insert
  batches side by side. Each batch is its own transaction; when one fails, its files are retried
  one by one: a file that fails is reported with its reason and skipped, the rest load.
- A rerun skips files whose content (SHA-256 of the uncompressed bytes) is already in the table.
- Connects with the usual PG* variables (tools/cluster.sh env) or --dsn.
"""

import argparse
import collections
import hashlib
import json
import os
import pathlib
import queue
import re
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import psycopg
from psycopg import postgres, sql
from psycopg.adapt import Dumper
from psycopg.pq import Format

try:
    # ISA-L's inflate reads gzip 3.6 times as fast as zlib's (Bandai-2's 119 MB of .bvh.gz: 1.18 s
    # against 4.25 s, bench/results/ingest_before_after.md), the same bytes out; zlib where it is
    # not installed.
    from isal.igzip import decompress as gunzip
    from isal.isal_zlib import error as InflateError
except ImportError:  # platforms without ISA-L wheels
    from gzip import decompress as gunzip
    from zlib import error as InflateError

# What reading a damaged or truncated file raises: the file is reported and skipped.
UNREADABLE = (OSError, ValueError, EOFError, InflateError)

SUFFIXES = (".bvh", ".amc", ".bvh.gz", ".amc.gz")
# Files read ahead of the server: two batches' worth at the default batch size.
READ_AHEAD = 400
# Text a batch carries: libpq moves what a send leaves unsent to the front of its buffer after
# every socket write, so a batch costs the client time in the square of its size, and small ones
# cost a statement and a commit each. Bandai-2, 2 connections, 2 cores: 1 MB 93,800 frames/s,
# 2 MB 103,100, 4 MB 102,600, 8 MB 90,700 (bench/results/ingest_batch_sweep.txt).
BATCH_MB = 2.0

TABLE_DDL = """
CREATE TABLE IF NOT EXISTS {table} (
    id          bigserial PRIMARY KEY,
    name        text NOT NULL,
    label       text,
    meta        jsonb NOT NULL DEFAULT '{{}}',
    source_sha256 text UNIQUE,
    fps         real NOT NULL,
    joints      real[] NOT NULL,
    features    motion_features,
    loaded_at   timestamptz NOT NULL DEFAULT now()
);
DO $$ BEGIN
    IF NOT EXISTS (SELECT 1 FROM pg_trigger WHERE tgrelid = {table_literal}::regclass
                   AND tgname = 'motion_features_fill') THEN
        CREATE TRIGGER motion_features_fill BEFORE INSERT OR UPDATE ON {table}
            FOR EACH ROW EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features');
    END IF;
END $$;
"""


def file_kind(path):
    name = path.name.lower()
    return "amc" if name.endswith((".amc", ".amc.gz")) else "bvh"


def stem(path):
    name = path.name
    for suffix in (".gz", ".bvh", ".amc"):
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
    return name


class Utf8(bytes):
    """Text kept as the UTF-8 bytes it was read as: sent to the server as `text` without being
    decoded and encoded again on the client (the server checks the encoding)."""


class Utf8Dumper(Dumper):
    format = Format.BINARY
    oid = postgres.types["text"].oid

    def dump(self, obj):
        return obj


def read_file(path):
    """A mocap file's text as UTF-8 bytes, and the SHA-256 of its uncompressed bytes."""
    data = path.read_bytes()
    if path.name.lower().endswith(".gz"):
        data = gunzip(data)
    if b"\x00" in data:
        raise ValueError("the file contains a NUL byte: not a text mocap file")
    sha = hashlib.sha256(data).hexdigest()
    if data.isascii():
        return Utf8(data), sha
    try:
        data.decode("utf-8")
        return Utf8(data), sha
    except UnicodeDecodeError:
        # HDM05's AMC headers carry a Latin-1 path in a comment.
        return Utf8(latin1_to_utf8(data)), sha


def latin1_to_utf8(data):
    """Latin-1 bytes as UTF-8. The non-ASCII bytes of a mocap file sit in its header comments, so
    only the lines up to the last one holding any are converted (looking at most 32 lines in) and
    the ASCII rest is kept as it is: the same bytes as converting it all, in 26 ms instead of 44
    for HDM05's 188 AMC files."""
    end = -1
    for _ in range(32):
        end = data.find(b"\n", end + 1)
        if end < 0:
            break
        if data[end + 1:].isascii():
            return data[:end + 1].decode("latin-1").encode("utf-8") + data[end + 1:]
    return data.decode("latin-1").encode("utf-8")


def read_text(path):
    """A mocap file's text, and the SHA-256 of its uncompressed bytes."""
    data, sha = read_file(path)
    return data.decode("utf-8"), sha


def read_tsv(path):
    rows = {}
    lines = pathlib.Path(path).read_text().splitlines()
    header = lines[0].split("\t")
    for line in lines[1:]:
        if line.strip():
            cells = line.split("\t")
            rows[cells[0]] = dict(zip(header, cells))
    return rows


def default_label(path):
    m = re.match(r"(.+?)(?:_\d+|\d+)?$", stem(path))
    return m.group(1) if m else stem(path)


class Progress:
    def __init__(self, total, stream=sys.stderr):
        self.total, self.done, self.start, self.stream = total, 0, time.monotonic(), stream
        self.tty = stream.isatty()
        self.last = 0.0
        self.finished = False

    def step(self, n=1):
        self.done += n
        now = time.monotonic()
        if self.finished or (now - self.last < (0.2 if self.tty else 5.0) and self.done < self.total):
            return
        self.finished = self.done >= self.total
        self.last = now
        rate = self.done / max(now - self.start, 1e-9)
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        line = f"[{bar}] {self.done}/{self.total} files, {rate:.1f} clips/s"
        if self.tty:
            self.stream.write("\r" + line)
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def find_skeleton(path, row, asf_cache):
    folder = path.parent
    if row and row.get("skeleton"):
        candidate = folder / row["skeleton"]
    else:
        asfs = sorted(folder.glob("*.asf"))
        matches = [a for a in asfs if path.name.startswith(a.stem)]
        candidate = matches[0] if matches else (asfs[0] if len(asfs) == 1 else None)
    if candidate is None or not candidate.exists():
        raise ValueError("no ASF skeleton found for this AMC (give a TSV with a skeleton column)")
    if candidate not in asf_cache:
        asf_cache[candidate] = read_text(candidate)[0]
    return asf_cache[candidate]


def collect(folders):
    files = []
    for folder in folders:
        folder = pathlib.Path(folder)
        if folder.is_file():
            files.append(folder)
            continue
        for path in sorted(folder.rglob("*")):
            if path.is_file() and path.name.lower().endswith(SUFFIXES):
                files.append(path)
    return files


def insert_sql(table, target_fps):
    joints = "(c).joints" if target_fps is None else "motion_resample((c).joints, (c).fps, {fps})"
    fps = "(c).fps" if target_fps is None else "{fps}"
    # OFFSET 0 keeps the parsing subquery from being folded into the outer query, which would
    # parse each file once for every reference to its result.
    return sql.SQL(
        "INSERT INTO {table} (name, label, meta, source_sha256, fps, joints) "
        "SELECT name, label, meta::jsonb, sha, " + fps + ", " + joints + " FROM ("
        "  SELECT s.name, s.label, s.meta, s.sha, CASE s.kind WHEN 'bvh' THEN motion_joints_from_bvh(s.body)"
        "         ELSE motion_joints_from_amc(s.asf, s.body, s.source_fps) END AS c"
        "  FROM unnest(%b::text[], %b::text[], %b::text[], %b::text[], %b::text[], %b::text[], %b::text[],"
        "              %b::real[]) AS s(name, label, meta, sha, kind, body, asf, source_fps)"
        "  OFFSET 0) parsed"
        " ON CONFLICT (source_sha256) DO NOTHING"
    ).format(table=sql.Identifier(*table.split(".")), fps=sql.Literal(target_fps))


def read_all(paths, timing, workers=1):
    """(path, text, sha or the error) for each path, in order, read ahead in a background thread
    (zlib and hashing release the GIL, so reading overlaps the server's work). Adds the reading
    time to `timing["read_seconds"]`."""
    def read(path):
        started = time.monotonic()
        try:
            return path, *read_file(path)
        except UNREADABLE as e:
            return path, None, e
        finally:
            timing["read_seconds"] += time.monotonic() - started
    with ThreadPoolExecutor(max_workers=workers) as pool:
        pending = collections.deque()
        for path in paths:
            pending.append(pool.submit(read, path))
            # A bounded read-ahead: memory holds a few batches, not the whole folder.
            if len(pending) >= READ_AHEAD:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def same_server(conn):
    """Another connection to the database `conn` is connected to, as the same user."""
    params = conn.info.get_parameters()
    if conn.info.password:
        params["password"] = conn.info.password
    return psycopg.connect(**params, autocommit=True)


def load(conn, folders, table="motions", labels=None, label_pattern=None, target_fps=None,
         batch=200, amc_fps=120.0, workers=2, out=sys.stderr, batch_mb=BATCH_MB):
    """Loads the files below `folders` into `table` (made with its ingest trigger if absent);
    returns a summary dict: files, loaded, already_loaded, failed [(path, reason)], frames (in the
    table), seconds, and where they went: read_seconds (reading, decompressing and hashing files,
    in the background) and server_seconds (the inserts: parsing, features, storing, summed over
    the workers). With `workers` > 1, that many connections (`conn` and others to the same
    database as the same user) insert batches side by side, each batch its own transaction; a
    batch holds at most `batch` files and closes once its text reaches `batch_mb` MB."""
    started = time.monotonic()
    ident = sql.Identifier(*table.split("."))
    with conn.transaction():
        created = conn.execute("SELECT to_regclass(%s) IS NULL", (table,)).fetchone()[0]
        conn.execute(sql.SQL(TABLE_DDL).format(table=ident, table_literal=sql.Literal(table)))
        if created:
            # Positions do not compress (pglz saved nothing on 78 MB of them and cost a tenth of
            # the ingest time, perf): keep them out of line, uncompressed. Nor do their statistics
            # serve any query, and ANALYZE spent 3.8 s of a core on them for Bandai-2's 2,902
            # clips (19 ms without), each time autovacuum analyzed the growing table.
            conn.execute(sql.SQL("ALTER TABLE {t} ALTER COLUMN joints SET STORAGE EXTERNAL,"
                                 " ALTER COLUMN joints SET STATISTICS 0").format(t=ident))
    known = {r[0] for r in conn.execute(sql.SQL("SELECT source_sha256 FROM {t} WHERE source_sha256 IS NOT NULL").format(t=ident))}
    tsv = {}
    for path in labels or []:
        tsv.update(read_tsv(path))
    pattern = re.compile(label_pattern) if label_pattern else None
    files = collect(folders)
    progress = Progress(len(files), out)
    summary = {"files": len(files), "loaded": 0, "already_loaded": 0, "failed": [], "frames": 0,
               "read_seconds": 0.0, "server_seconds": 0.0}
    asf_cache = {}
    statement = insert_sql(table, target_fps)
    pending = []
    pending_bytes = 0
    lock = threading.Lock()
    batches = queue.Queue(maxsize=max(1, workers))
    failures = []

    def insert(cur, rows):
        columns = list(zip(*(row[1:] for row in rows)))
        started = time.monotonic()
        try:
            cur.execute(statement, [list(c) for c in columns])
        finally:
            with lock:
                summary["server_seconds"] += time.monotonic() - started
        with lock:
            summary["loaded"] += cur.rowcount

    def insert_batch(c, rows):
        with c.cursor() as cur:
            cur.adapters.register_dumper(Utf8, Utf8Dumper)
            try:
                with c.transaction():
                    insert(cur, rows)
            except psycopg.Error:
                # One by one, to load the good files and name the broken ones.
                for row in rows:
                    try:
                        with c.transaction():
                            insert(cur, [row])
                    except psycopg.Error as e:
                        reason = e.diag.message_primary or str(e)
                        with lock:
                            summary["failed"].append((str(row[0]), f"{e.sqlstate}: {reason}"))
        with lock:
            progress.step(len(rows))

    def work(c):
        while (rows := batches.get()) is not None:
            try:
                if not failures:
                    insert_batch(c, rows)
            except BaseException as e:  # a lost connection: stop, and say so after the others
                failures.append(e)

    connections = [conn] + [same_server(conn) for _ in range(max(1, workers) - 1)]
    threads = [threading.Thread(target=work, args=(c,), daemon=True) for c in connections]
    for t in threads:
        t.start()

    def flush():
        nonlocal pending_bytes
        if pending:
            batches.put(list(pending))
            pending.clear()
        pending_bytes = 0

    for path, text, sha in read_all(files, summary):
        if text is None:
            summary["failed"].append((str(path), str(sha)))
            progress.step()
            continue
        if sha in known:
            summary["already_loaded"] += 1
            progress.step()
            continue
        known.add(sha)
        row = tsv.get(path.name) or tsv.get(stem(path))
        if row and (row.get("class") or row.get("label")):
            label = row.get("class") or row.get("label")
        elif pattern:
            m = pattern.search(path.name)
            label = m.group("label") if m and "label" in pattern.groupindex else (m.group(1) if m else None)
        else:
            label = default_label(path)
        kind = file_kind(path)
        asf = None
        if kind == "amc":
            try:
                asf = find_skeleton(path, row, asf_cache)
            except ValueError as e:
                summary["failed"].append((str(path), str(e)))
                progress.step()
                continue
        meta = dict(row or {})
        meta.setdefault("file", path.name)
        meta.setdefault("folder", path.parent.name)
        pending.append([path, stem(path), label, json.dumps(meta), sha, kind, text, asf, amc_fps])
        pending_bytes += len(text) + len(asf or "")
        if len(pending) >= batch or pending_bytes >= batch_mb * 1e6:
            flush()
    flush()
    for _ in threads:
        batches.put(None)
    for t in threads:
        t.join()
    for c in connections[1:]:
        c.close()
    if failures:
        raise failures[0]
    summary["seconds"] = time.monotonic() - started
    summary["frames"] = conn.execute(
        sql.SQL("SELECT coalesce(sum(motion_frame_count(features)), 0) FROM {t}").format(t=ident)).fetchone()[0]
    return summary


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--table", default="motions")
    ap.add_argument("--labels", action="append", help="TSV: file name first, a class or label column")
    ap.add_argument("--label-pattern", help="regex on the file name with a group named label")
    ap.add_argument("--fps", type=float, help="resample every clip to this frame rate")
    ap.add_argument("--amc-fps", type=float, default=120.0, help="frame rate of AMC files (default 120)")
    ap.add_argument("--batch", type=int, default=200, help="most files a batch (default 200)")
    ap.add_argument("--batch-mb", type=float, default=BATCH_MB, help=f"most text a batch, in MB (default {BATCH_MB:g})")
    ap.add_argument("--workers", type=int, default=2, help="connections inserting side by side (default 2: on 2 cores, 99,000 frames/s against 69,400 with one, bench/results/ingest_before_after.md)")
    ap.add_argument("--dsn", default=os.environ.get("PGM_DSN", ""))
    ap.add_argument("--fail-on-error", action="store_true", help="exit 1 when a file failed")
    args = ap.parse_args()
    with psycopg.connect(args.dsn, autocommit=True) as conn:
        s = load(conn, args.folders, args.table, args.labels, args.label_pattern, args.fps, args.batch, args.amc_fps,
                 args.workers, batch_mb=args.batch_mb)
    print(f"{s['files']} files: {s['loaded']} loaded, {s['already_loaded']} already loaded, "
          f"{len(s['failed'])} failed, in {s['seconds']:.1f} s "
          f"({s['loaded'] / max(s['seconds'], 1e-9):.1f} clips/s); table {args.table} holds {s['frames']} frames")
    for path, reason in s["failed"]:
        print(f"  failed: {path}: {reason}")
    sys.exit(1 if args.fail_on_error and s["failed"] else 0)


if __name__ == "__main__":
    main()
