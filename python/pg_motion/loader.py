"""Bulk loader: a folder of mocap files into a table whose motion_features column fills itself.

    pg_motion.load_motions(conn, ["clips/"], table="motions", labels=["clips/clips.tsv"])
    python3 tools/load_motions.py FOLDER [FOLDER ...] [--table motions]
        [--labels clips.tsv | --label-pattern REGEX] [--fps 30] [--batch 200] [--batch-mb 2]
        [--workers 2] [--follow-links]

- Reads .bvh, .amc and their .gz, .fbx, .glb and .gltf below the folders, and nothing outside
  them: symbolic links are reported and skipped unless --follow-links, and so are other files
  that are not regular files (FIFOs, sockets, devices) and names that are not UTF-8. A compressed file stops inflating at the
  size the server's importers read (motion_limits(): file_bytes) and is reported.
- An FBX file loads its current take, a glTF file its first animation (at its keyframes' rate);
  the rig is recognised by its joint names (motion_rig_presets()).
- An .amc takes its skeleton from the TSV's `skeleton` column (a file in the same folder), else
  from the .asf in its folder whose name starts its own (HDM_bd.asf for HDM_bd_*.amc), else from
  the folder's only .asf.
- Labels: from a TSV whose first column is the file name (a `class` or `label` column gives the
  label; every column also lands in `meta`), or from the file name by a regular expression with a
  group named `label`; by default the file name up to its first digit or `_NNN`.
- Loads in batches (at most `batch` files and about `batch_mb` MB of text): each batch's files are
  sent once, as binary text[] parameters of motion.load_files, which parses them in the server
  (motion_joints_from_bvh / _amc, once a file) in one INSERT ... SELECT; the table's trigger
  computes the features. Files are read, decompressed and hashed in a background thread while
  `workers` connections insert batches side by side. Each batch is its own transaction; when its
  INSERT fails, the server inserts its files one by one (nothing is sent again): a file that fails
  is reported with its reason and skipped, the rest load.
- A rerun skips files whose content (SHA-256 of the uncompressed bytes) is already in the table;
  a copy of a file within one run loads as that file does, or fails as it fails.
- Every statement names what it calls with its schema (the extension's functions and types, the
  catalog's), so nothing on the caller's search_path can stand in for them.
- Connects with the usual PG* variables (tools/cluster.sh env) or --dsn.
"""

import argparse
import base64
import collections
import hashlib
import json
import os
import pathlib
import queue
import re
import stat
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import psycopg
from psycopg import postgres, sql
from psycopg.adapt import Dumper
from psycopg.pq import Format

from .adapters import extension_schema

try:
    # ISA-L's inflate reads gzip 3.6 times as fast as zlib's (Bandai-2's 119 MB of .bvh.gz: 1.18 s
    # against 4.25 s, bench/results/ingest_before_after.md), the same bytes out; zlib where it is
    # not installed.
    from isal.isal_zlib import decompressobj
    from isal.isal_zlib import error as InflateError
except ImportError:  # platforms without ISA-L wheels
    from zlib import decompressobj
    from zlib import error as InflateError

# What reading a damaged, truncated or refused file raises: the file is reported and skipped.
UNREADABLE = (OSError, ValueError, EOFError, InflateError)

# Binary formats, sent as base64 text (motion.load_files decodes them).
BINARY_KINDS = {".fbx": "fbx", ".glb": "gltf", ".gltf": "gltf"}
SUFFIXES = (".bvh", ".amc", ".bvh.gz", ".amc.gz", *BINARY_KINDS)
# Files read ahead of the server: two batches' worth at the default batch size.
READ_AHEAD = 400
# Text a batch carries: libpq moves what a send leaves unsent to the front of its buffer after
# every socket write, so a batch costs the client time in the square of its size, and small ones
# cost a statement and a commit each. Bandai-2, 2 connections, 2 cores: 1 MB 93,800 frames/s,
# 2 MB 103,100, 4 MB 102,600, 8 MB 90,700 (bench/results/ingest_batch_sweep.txt).
BATCH_MB = 2.0

# The loader's table, as the README describes it; {ext} is the extension's schema.
TABLE_DDL = """
CREATE TABLE IF NOT EXISTS {table} (
    id          bigserial PRIMARY KEY,
    name        pg_catalog.text NOT NULL,
    label       pg_catalog.text,
    meta        pg_catalog.jsonb NOT NULL DEFAULT '{{}}',
    source_sha256 pg_catalog.text UNIQUE,
    fps         pg_catalog.float4 NOT NULL,
    joints      pg_catalog.float4[] NOT NULL,
    features    {ext}.motion_features,
    loaded_at   pg_catalog.timestamptz NOT NULL DEFAULT pg_catalog.now()
)
"""
TRIGGER_DDL = """
CREATE TRIGGER motion_features_fill BEFORE INSERT OR UPDATE ON {table}
    FOR EACH ROW EXECUTE FUNCTION {ext}.motion_features_trigger('joints', 'fps', 'features')
"""



def file_kind(path):
    name = path.name.lower()
    for suffix, kind in BINARY_KINDS.items():
        if name.endswith(suffix):
            return kind
    return "amc" if name.endswith((".amc", ".amc.gz")) else "bvh"


def stem(path):
    name = path.name
    for suffix in (".gz", ".bvh", ".amc", *BINARY_KINDS):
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


class Unreadable(ValueError):
    """A file the loader reports and skips without sending it."""


def open_regular(path, follow_links=False):
    """A binary file object of `path`, which must be a regular file (a FIFO would block the read,
    a device never end) and, unless `follow_links`, not a symbolic link."""
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if not follow_links:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except OSError as e:
        if os.path.islink(path) and not follow_links:
            raise Unreadable("a symbolic link (--follow-links reads what links point to)") from e
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise Unreadable("not a regular file")
    return os.fdopen(fd, "rb")


def gunzip(data, limit):
    """The bytes a gzip file (one member or several) inflates to, refused as soon as they pass
    `limit`: inflating stops there, however far the file would go."""
    out, size = [], 0
    while data:
        inflater = decompressobj(wbits=31)
        chunk = inflater.decompress(data, limit + 1 - size)
        size += len(chunk)
        out.append(chunk)
        if size > limit:
            raise Unreadable(f"the file inflates to more than the {limit} bytes the importers read")
        if not inflater.eof:
            raise EOFError("the compressed file ends before its end-of-stream marker")
        data = inflater.unused_data.lstrip(b"\x00")
    return b"".join(out)


def read_file(path, limit, follow_links=False):
    """A mocap file's text as UTF-8 bytes (a binary FBX or glTF file's as base64), and the SHA-256
    of its uncompressed bytes. A file, or what a compressed one inflates to, over `limit` bytes is
    refused once that much is read."""
    with open_regular(path, follow_links) as f:
        data = f.read() if path.name.lower().endswith(".gz") else f.read(limit + 1)
    if path.name.lower().endswith(".gz"):
        data = gunzip(data, limit)
    elif len(data) > limit:
        raise Unreadable(f"the file has more than the {limit} bytes the importers read")
    if file_kind(path) in BINARY_KINDS.values():
        return Utf8(base64.b64encode(data)), hashlib.sha256(data).hexdigest()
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


def read_text(path, limit, follow_links=False):
    """A mocap file's text, and the SHA-256 of its uncompressed bytes."""
    data, sha = read_file(path, limit, follow_links)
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


def find_skeleton(path, row, asf_cache, limits, follow_links=False):
    """The ASF text of an AMC file: a file of the AMC's own folder, never one outside it."""
    folder = path.parent
    if row and row.get("skeleton"):
        name = row["skeleton"]
        if pathlib.PurePath(name).name != name or name in (".", ".."):
            raise Unreadable(f"the skeleton {name!r} of the TSV is not a file name in the AMC's folder")
        candidate = folder / name
    else:
        asfs = sorted(p for p in folder.glob("*.asf") if follow_links or not p.is_symlink())
        matches = [a for a in asfs if path.name.startswith(a.stem)]
        candidate = matches[0] if matches else (asfs[0] if len(asfs) == 1 else None)
    if candidate is None or not os.path.lexists(candidate):
        raise Unreadable("no ASF skeleton found for this AMC (give a TSV with a skeleton column)")
    if candidate not in asf_cache:
        try:
            asf_cache[candidate] = read_text(candidate, limits["skeleton_bytes"], follow_links)[0]
        except (*UNREADABLE, UnicodeDecodeError) as e:
            asf_cache[candidate] = Unreadable(f"its skeleton {candidate.name}: {e}")
    if isinstance(asf_cache[candidate], Exception):
        raise asf_cache[candidate]
    return asf_cache[candidate]


def display(path):
    """A path as a report shows it, whatever bytes its name holds."""
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def collect(folders, follow_links=False):
    """The mocap files below `folders` (each folder given, or a file given), in order, and what
    was skipped, as (path, reason). Unless `follow_links`, a symbolic link below the folders is
    not followed: one named as a mocap file or pointing to a folder is reported. Files that are
    not regular files (FIFOs, sockets, devices) and names that are not UTF-8 are reported too; a
    folder reached twice (through links) is walked once."""
    files, skipped, seen = [], [], set()
    link_reason = "a symbolic link (--follow-links reads what links point to)"

    def visit(path, top):
        mocap = path.name.lower().endswith(SUFFIXES)
        try:
            st = os.stat(path) if (top or follow_links) else os.lstat(path)
        except FileNotFoundError:
            if os.path.islink(path):
                if mocap:
                    skipped.append((path, "a broken symbolic link"))
            else:
                skipped.append((path, "does not exist"))
            return
        except OSError as e:
            skipped.append((path, f"cannot be read: {e.strerror}"))
            return
        if stat.S_ISLNK(st.st_mode):
            if not os.path.exists(path):
                if mocap:
                    skipped.append((path, "a broken symbolic link"))
            elif mocap or os.path.isdir(path):
                skipped.append((path, link_reason))
            return
        if stat.S_ISDIR(st.st_mode):
            if (st.st_dev, st.st_ino) in seen:
                return
            seen.add((st.st_dev, st.st_ino))
            try:
                entries = sorted(os.scandir(path), key=lambda e: os.fsencode(e.name))
            except OSError as e:
                skipped.append((path, f"cannot be read: {e.strerror}"))
                return
            for entry in entries:
                visit(pathlib.Path(entry.path), False)
            return
        if not (mocap or top):
            return
        try:
            os.fsencode(path.name).decode("utf-8")
        except UnicodeDecodeError:
            skipped.append((path, "its name is not UTF-8"))
            return
        if stat.S_ISREG(st.st_mode):
            # A file named by the caller may be a link: the file it points to is the one meant.
            files.append(pathlib.Path(os.path.realpath(path)) if top else path)
        else:
            skipped.append((path, "not a regular file"))

    for folder in folders:
        visit(pathlib.Path(folder), True)
    return files, skipped


# A batch's insert: motion.load_files parses and inserts the files, sent once as arrays, and when
# the batch fails inserts them one by one from the same arguments, naming each broken file.
LOAD_SQL = (
    "SELECT motion.load_files(%s::pg_catalog.regclass, %b::pg_catalog.text[], %b::pg_catalog.text[],"
    " %b::pg_catalog.text[], %b::pg_catalog.text[], %b::pg_catalog.text[], %b::pg_catalog.text[],"
    " %b::pg_catalog.text[], %b::pg_catalog.float4[], %s::pg_catalog.float4)")


def server_limits(conn, ext):
    """The extension's limits by name (motion_limits())."""
    return dict(conn.execute(sql.SQL("SELECT l.name, l.value FROM {ext}.motion_limits() l").format(ext=ext)).fetchall())


def qualified_table(conn, table):
    """The table `table` names on the caller's search path, as a qualified name, so that later
    statements reach the same table whatever the path holds by then."""
    row = conn.execute(
        "SELECT pg_catalog.format('%%I.%%I', n.nspname, c.relname) FROM pg_catalog.pg_class c"
        " JOIN pg_catalog.pg_namespace n ON n.oid OPERATOR(pg_catalog.=) c.relnamespace"
        " WHERE c.oid OPERATOR(pg_catalog.=) pg_catalog.to_regclass(%s)", (table,)).fetchone()
    return sql.SQL(row[0])


def read_all(paths, timing, limit, follow_links=False, workers=1):
    """(path, text, sha or the error) for each path, in order, read ahead in a background thread
    (zlib and hashing release the GIL, so reading overlaps the server's work). Adds the reading
    time to `timing["read_seconds"]`."""
    def read(path):
        started = time.monotonic()
        try:
            return path, *read_file(path, limit, follow_links)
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
         batch=200, amc_fps=120.0, workers=2, out=sys.stderr, batch_mb=BATCH_MB, follow_links=False):
    """Loads the files below `folders` into `table` (made with its ingest trigger if absent);
    returns a summary dict: files, loaded, already_loaded, failed [(path, reason)], frames (in the
    table), seconds, and where they went: read_seconds (reading, decompressing and hashing files,
    in the background) and server_seconds (the inserts: parsing, features, storing, summed over
    the workers). With `workers` > 1, that many connections (`conn` and others to the same
    database as the same user) insert batches side by side, each batch its own transaction; a
    batch holds at most `batch` files and closes once its text reaches `batch_mb` MB. Nothing
    outside `folders` is read unless `follow_links`."""
    started = time.monotonic()
    ext = sql.Identifier(extension_schema(conn))
    limits = server_limits(conn, ext)
    with conn.transaction():
        created = conn.execute("SELECT pg_catalog.to_regclass(%s) IS NULL", (table,)).fetchone()[0]
        conn.execute(sql.SQL(TABLE_DDL).format(table=sql.Identifier(*table.split(".")), ext=ext))
        target = qualified_table(conn, table)
        has_trigger = conn.execute(
            "SELECT EXISTS (SELECT FROM pg_catalog.pg_trigger t WHERE t.tgrelid OPERATOR(pg_catalog.=)"
            " pg_catalog.to_regclass(%s) AND t.tgname OPERATOR(pg_catalog.=) 'motion_features_fill')",
            (target.as_string(conn),)).fetchone()[0]
        if not has_trigger:
            conn.execute(sql.SQL(TRIGGER_DDL).format(table=target, ext=ext))
        if created:
            # Positions do not compress (pglz saved nothing on 78 MB of them and cost a tenth of
            # the ingest time, perf): keep them out of line, uncompressed. Nor do their statistics
            # serve any query, and ANALYZE spent 3.8 s of a core on them for Bandai-2's 2,902
            # clips (19 ms without), each time autovacuum analyzed the growing table.
            conn.execute(sql.SQL("ALTER TABLE {t} ALTER COLUMN joints SET STORAGE EXTERNAL,"
                                 " ALTER COLUMN joints SET STATISTICS 0").format(t=target))
    known = {r[0] for r in conn.execute(sql.SQL("SELECT t.source_sha256 FROM {t} t WHERE t.source_sha256 IS NOT NULL").format(t=target))}
    tsv = {}
    for path in labels or []:
        tsv.update(read_tsv(path))
    pattern = re.compile(label_pattern) if label_pattern else None
    files, skipped = collect(folders, follow_links)
    progress = Progress(len(files), out)
    summary = {"files": len(files) + len(skipped), "loaded": 0, "already_loaded": 0,
               "failed": [(display(p), reason) for p, reason in skipped], "frames": 0,
               "read_seconds": 0.0, "server_seconds": 0.0}
    asf_cache = {}
    target_name = target.as_string(conn)
    pending = []
    pending_bytes = 0
    lock = threading.Lock()
    batches = queue.Queue(maxsize=max(1, workers))
    failures = []
    # Content already sent in this run, by hash: the first file's path, and the copies met since.
    sent = {}
    # The hashes whose first file failed, with its reason.
    failed_content = {}

    def fail(path, reason, sha=None):
        with lock:
            summary["failed"].append((display(path), reason))
            if sha is not None:
                failed_content[sha] = reason

    def insert_batch(c, rows):
        with c.cursor() as cur:
            cur.adapters.register_dumper(Utf8, Utf8Dumper)
            began = time.monotonic()
            try:
                columns = [list(col) for col in zip(*(row[1:] for row in rows))]
                with c.transaction():
                    result = cur.execute(LOAD_SQL, [target_name, *columns, target_fps]).fetchone()[0]
            finally:
                with lock:
                    summary["server_seconds"] += time.monotonic() - began
            for k, state, message in result["failed"]:
                row = rows[k - 1]
                fail(row[0], f"{state}: {message}", row[4])
            with lock:
                summary["loaded"] += result["loaded"]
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

    for path, text, sha in read_all(files, summary, limits["file_bytes"], follow_links):
        if text is None:
            fail(path, str(sha))
            progress.step()
            continue
        if sha in known:
            summary["already_loaded"] += 1
            progress.step()
            continue
        if sha in sent:
            # A copy of a file of this run: it loads, or fails, as that file does.
            sent[sha][1].append(path)
            progress.step()
            continue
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
                asf = find_skeleton(path, row, asf_cache, limits, follow_links)
            except Unreadable as e:
                fail(path, str(e))
                progress.step()
                continue
        sent[sha] = (path, [])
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
    for sha, (first, copies) in sent.items():
        for copy in copies:
            if sha in failed_content:
                summary["failed"].append((display(copy), f"the same content as {display(first)}, which failed: {failed_content[sha]}"))
            else:
                summary["already_loaded"] += 1
    summary["seconds"] = time.monotonic() - started
    summary["frames"] = conn.execute(
        sql.SQL("SELECT coalesce(pg_catalog.sum({ext}.motion_frame_count(t.features)), 0) FROM {t} t").format(
            ext=ext, t=target)).fetchone()[0]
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
    ap.add_argument("--follow-links", action="store_true",
                    help="follow symbolic links below the folders (by default they are reported and skipped)")
    args = ap.parse_args()
    with psycopg.connect(args.dsn, autocommit=True) as conn:
        s = load(conn, args.folders, args.table, args.labels, args.label_pattern, args.fps, args.batch, args.amc_fps,
                 args.workers, batch_mb=args.batch_mb, follow_links=args.follow_links)
    print(f"{s['files']} files: {s['loaded']} loaded, {s['already_loaded']} already loaded, "
          f"{len(s['failed'])} failed, in {s['seconds']:.1f} s "
          f"({s['loaded'] / max(s['seconds'], 1e-9):.1f} clips/s); table {args.table} holds {s['frames']} frames")
    for path, reason in s["failed"]:
        print(f"  failed: {path}: {reason}")
    sys.exit(1 if args.fail_on_error and s["failed"] else 0)


if __name__ == "__main__":
    main()
