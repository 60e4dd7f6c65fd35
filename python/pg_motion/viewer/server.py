"""The viewer's web server: a small JSON and binary API over a pool of read-only connections, and
the static page that draws what it answers (static/, three.js from node_modules/).

The browser never sends SQL. It names tables, keys and numbers; tables become statements only
through the catalog (catalog.py), every value is a parameter, every statement has a time limit,
and connections are read-only unless the viewer was started with storing turned on.

    pg-motion-view "dbname=studio"              # prints the address it listens on
    pg-motion-view "dbname=studio" --allow-store --port 9000
"""

import argparse
import collections
import logging
import os
import pathlib
import secrets
import sys
import threading
import time

import numpy as np
import psycopg
from psycopg import sql
from psycopg.conninfo import conninfo_to_dict
from psycopg_pool import ConnectionPool, PoolTimeout
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.middleware.gzip import GZipMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from ..adapters import FLOAT4_ARRAY_OID, JointsDumper, JointsLoader
from ..loader import Unreadable, gunzip
from . import catalog, wire
from .errors import ViewerError

log = logging.getLogger("pg_motion.viewer")

HERE = pathlib.Path(__file__).resolve().parent
STATIC = HERE / "static"
# Where `npm ci` (tools/setup.sh) puts three.js; PGM_VIEWER_MODULES points elsewhere.
NODE_MODULES = pathlib.Path(os.environ.get("PGM_VIEWER_MODULES", HERE / "node_modules"))

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8800
DEFAULT_TABLE = "motions"
# Long enough for a top-k through the index of a million rows, or a sequential one of 100,000
# (bench/README.md has both), short enough that a page never waits on a runaway scan.
DEFAULT_STATEMENT_TIMEOUT_MS = 10_000
# A screen shows about a dozen figures playing at once; each is drawn every frame.
MAX_K = 12
# Hits a page draws on its timelines: more than a user reads, far below motion_search's own limit.
MAX_HITS = 50
# Library rows a page lists: whole rows of a grid of 2, 3, 4, 6 or 8 columns.
PAGE_ROWS = 48
# Stills one request may ask for: two pages' worth, and a bound on what one request reads.
MAX_STILLS = 100
# Uploaded queries kept for their pages (the oldest dropped first), and the bytes of their joints:
# a few tabs' worth, a bounded share of the viewer's memory.
UPLOADS_KEPT = 16
UPLOADS_BYTES = 256 << 20
# What a long-take hit plays before and after its window: enough to see the action begin and end.
CONTEXT_SECONDS = 1.0


def json_error(sqlstate, message, hint=None, status=400):
    return JSONResponse({"error": message, "sqlstate": sqlstate, "hint": hint}, status_code=status)


class Upload:
    """A query clip a user uploaded: imported by the server's importers, kept in memory for the
    page that shows it, stored in a table only when the user asks (and storing is on)."""

    def __init__(self, name, fps, joints, features_text):
        self.name = name
        self.fps = fps
        self.joints = joints
        self.features_text = features_text
        self.created = time.time()

    @property
    def nbytes(self):
        return self.joints.nbytes + len(self.features_text)


class Uploads:
    """The uploads of the last while, by token: at most UPLOADS_KEPT of them and UPLOADS_BYTES of
    joints, the oldest dropped first."""

    def __init__(self):
        self._items = collections.OrderedDict()
        self._lock = threading.Lock()

    def add(self, upload):
        token = secrets.token_urlsafe(12)
        with self._lock:
            self._items[token] = upload
            while len(self._items) > UPLOADS_KEPT or sum(u.nbytes for u in self._items.values()) > UPLOADS_BYTES:
                self._items.popitem(last=False)
        return token

    def get(self, token):
        with self._lock:
            upload = self._items.get(token) if isinstance(token, str) else None
        if upload is None:
            raise ViewerError("22023", "that upload is no longer kept: upload the file again", status=404)
        return upload


class Viewer:
    """What the routes share: the pool, the extension's schema and objects, the uploads."""

    def __init__(self, dsn, allow_store=False, statement_timeout_ms=DEFAULT_STATEMENT_TIMEOUT_MS,
                 default_table=DEFAULT_TABLE, pool_size=4):
        self.dsn = dsn
        self.allow_store = allow_store
        self.default_table = default_table
        self.uploads = Uploads()
        # The viewer's settings after the user's own options (a search_path, say), not instead.
        options = conninfo_to_dict(dsn).get("options") or ""
        options += f" -c statement_timeout={int(statement_timeout_ms)}"
        if not allow_store:
            options += " -c default_transaction_read_only=on"
        self.pool = ConnectionPool(
            dsn, min_size=1, max_size=pool_size, open=False, configure=self._configure,
            kwargs={"options": options, "application_name": "pg_motion viewer"}, timeout=30)
        self.ext = None

    @staticmethod
    def _configure(conn):
        conn.adapters.register_loader(FLOAT4_ARRAY_OID, JointsLoader)
        conn.adapters.register_dumper(np.ndarray, JointsDumper)
        # What the server says besides results (a NOTICE of motion_search, a WARNING) goes to
        # the viewer's log.
        conn.add_notice_handler(lambda d: log.warning("server %s: %s", d.severity, d.message_primary))

    def open(self):
        # One plain connection first: a database that cannot be reached is an error now, with
        # libpq's message, not a pool retrying in the background.
        psycopg.connect(self.dsn, **self.pool.kwargs).close()
        self.pool.open(wait=True, timeout=30)
        with self.pool.connection() as conn:
            schema, features_type, trigger = catalog.extension_objects(conn)
            self.ext = sql.Identifier(schema)
            self.ext_name = schema
            self.features_type = features_type
            self.segments_trigger = trigger
            names = conn.execute(sql.SQL("SELECT {}.motion_joint_names(), {}.motion_joint_parents()")
                                 .format(self.ext, self.ext)).fetchone()
            self.joint_names = names[0]
            self.parents = [names[0].index(p) if p is not None else -1 for p in names[1]]
            limits = dict(conn.execute(sql.SQL("SELECT l.name, l.value FROM {}.motion_limits() l")
                                       .format(self.ext)).fetchall())
            self.upload_limit = int(limits["file_bytes"])
            self.database = conn.info.dbname

    def close(self):
        self.pool.close()

    def op(self):
        """The extension's similarity operator, by its schema."""
        return sql.SQL("OPERATOR({}.<~>)").format(self.ext)

    def connection(self, write=False):
        return _Connection(self, write)


class _Connection:
    """A pooled connection for one request, in one transaction (read-only unless `write`)."""

    def __init__(self, viewer, write):
        self.viewer = viewer
        self.write = write

    def __enter__(self):
        self._cm = self.viewer.pool.connection()
        conn = self._cm.__enter__()
        if self.write:
            if not self.viewer.allow_store:
                raise ViewerError("25006", "the viewer is read-only",
                                  "Start it with --allow-store to store uploads in a table.", status=403)
            conn.execute("SET TRANSACTION READ WRITE")
        return conn

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)


# ----------------------------------------------------------------------------- helpers

def int_arg(params, name, default=None, low=None, high=None):
    raw = params.get(name)
    if raw is None or raw == "":
        if default is None:
            raise ViewerError("22023", f"{name} is needed")
        return default
    try:
        value = int(raw)
    except ValueError:
        raise ViewerError("22P02", f"invalid input syntax for {name}: \"{raw[:40]}\"")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ViewerError("22023", f"{name} must be between {low} and {high}")
    return value


def binary(data):
    return Response(data, media_type="application/octet-stream", headers={"Cache-Control": "no-store"})


def query_features(viewer, conn, lib, params):
    """The query's features as an SQL expression with its parameters, and what the page shows of
    the query: a library row (`id`) or an upload (`upload`)."""
    if params.get("upload"):
        upload = viewer.uploads.get(params["upload"])
        expr = sql.SQL("%s::{}.motion_features").format(viewer.ext)
        frames = upload.joints.shape[0]
        return expr, [upload.features_text], {
            "upload": params["upload"], "name": upload.name, "label": None,
            "frames": frames, "fps": upload.fps, "seconds": frames / upload.fps}
    key = int_arg(params, "id")
    row = conn.execute(
        sql.SQL("SELECT {title}, {label}, {ext}.motion_frame_count({f}), {ext}.motion_fps({f}), {f}::pg_catalog.text"
                " FROM {t} WHERE {k} OPERATOR(pg_catalog.=) %s").format(
            title=sql.Identifier(lib.title) if lib.title else sql.NULL,
            label=sql.Identifier(lib.label) if lib.label else sql.NULL,
            ext=viewer.ext, f=sql.Identifier(lib.features), t=lib.ident, k=sql.Identifier(lib.key)),
        (key,)).fetchone()
    if row is None:
        raise ViewerError("02000", f"table {lib.display} has no clip {key}", status=404)
    title, label, frames, fps, features = row
    if features is None:
        raise ViewerError("22004", f"clip {key} has no features (its motion_features is NULL)")
    expr = sql.SQL("%s::{}.motion_features").format(viewer.ext)
    return expr, [features], {"id": key, "name": title, "label": label, "frames": frames, "fps": fps,
                              "seconds": frames / fps if fps else None}


def explain_summary(explain, names):
    """What the page marks of motion_explain's answer: the joints compared with their branch and
    distance, and the leaf's verdict."""
    if explain is None:
        return None
    return {
        "similar": explain["similar"],
        "share": explain["leaf"]["same_class_share"],
        "leaf": explain["leaf"]["node"],
        "nodes": [{"joint": names.index(n["joint"]), "name": n["joint"], "distance": n["distance"],
                   "threshold": n["threshold"], "branch": n["branch"]} for n in explain["nodes"]],
        "trajectory": explain.get("trajectory_distance"),
    }


def decode_text(data, what):
    """A mocap file's bytes as text: UTF-8, else Latin-1 (HDM05's files carry Latin-1 comments)."""
    if b"\x00" in data:
        raise ViewerError("22021", f"{what} contains a NUL byte: not a text mocap file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


# ----------------------------------------------------------------------------- routes

def make_routes(viewer):
    def info_sync():
        with viewer.connection() as conn:
            libraries = catalog.all_libraries(conn, viewer.features_type)
            segments = catalog.all_segments(conn, viewer.features_type, viewer.segments_trigger)
            model = conn.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()
        return {
            "database": viewer.database,
            "read_only": not viewer.allow_store,
            "joints": viewer.joint_names,
            "parents": viewer.parents,
            "libraries": [lib.display for lib in libraries],
            "segments": [seg.display for seg in segments],
            "default_table": viewer.default_table,
            "upload_limit": viewer.upload_limit,
            "max_k": MAX_K,
            "max_hits": MAX_HITS,
            "active_model": model[0] if model else None,
        }

    async def info(request):
        return JSONResponse(await run_in_threadpool(info_sync))

    def library_sync(params):
        page = int_arg(params, "page", 0, 0, 1_000_000)
        with viewer.connection() as conn:
            lib = catalog.library(conn, params.get("table") or viewer.default_table, viewer.features_type)
            where, args = [sql.SQL("TRUE")], []
            if params.get("label") and lib.label:
                where.append(sql.SQL("{} OPERATOR(pg_catalog.=) %s").format(sql.Identifier(lib.label)))
                args.append(params["label"])
            if params.get("contains"):
                column = params.get("column") or lib.title or (lib.text_columns[0] if lib.text_columns else None)
                if column not in lib.text_columns:
                    raise ViewerError("42703", f"table {lib.display} has no text column \"{column}\"")
                where.append(sql.SQL("pg_catalog.strpos(pg_catalog.lower({}), pg_catalog.lower(%s)) OPERATOR(pg_catalog.>) 0")
                             .format(sql.Identifier(column)))
                args.append(params["contains"])
            cond = sql.SQL(" AND ").join(where)
            total = conn.execute(sql.SQL("SELECT pg_catalog.count(*) FROM {} WHERE {}").format(lib.ident, cond), args).fetchone()[0]
            rows = conn.execute(
                sql.SQL("SELECT {k}, {title}, {label}, {ext}.motion_frame_count({f}), {ext}.motion_fps({f})"
                        " FROM {t} WHERE {cond} ORDER BY {k} LIMIT %s OFFSET %s").format(
                    k=sql.Identifier(lib.key), title=sql.Identifier(lib.title) if lib.title else sql.NULL,
                    label=sql.Identifier(lib.label) if lib.label else sql.NULL, ext=viewer.ext,
                    f=sql.Identifier(lib.features), t=lib.ident, cond=cond),
                args + [PAGE_ROWS, page * PAGE_ROWS]).fetchall()
            labels = []
            if lib.label:
                labels = conn.execute(
                    sql.SQL("SELECT {l}, pg_catalog.count(*) FROM {t} WHERE {l} IS NOT NULL GROUP BY 1 ORDER BY 1 LIMIT 500")
                    .format(l=sql.Identifier(lib.label), t=lib.ident)).fetchall()
        return {
            "table": lib.display, "key": lib.key, "label_column": lib.label, "title_column": lib.title,
            "text_columns": list(lib.text_columns), "labels": [{"label": l, "clips": n} for l, n in labels],
            "total": total, "page": page, "page_rows": PAGE_ROWS,
            "rows": [{"id": k, "name": t, "label": l, "frames": fr, "fps": fps,
                      "seconds": fr / fps if fr is not None and fps else None} for k, t, l, fr, fps in rows],
        }

    async def library_page(request):
        return JSONResponse(await run_in_threadpool(library_sync, dict(request.query_params)))

    def stills_sync(params):
        try:
            ids = [int(x) for x in (params.get("ids") or "").split(",") if x]
        except ValueError:
            raise ViewerError("22P02", "ids must be integers separated by commas")
        if len(ids) > MAX_STILLS:
            raise ViewerError("54000", f"at most {MAX_STILLS} stills a request")
        with viewer.connection() as conn:
            lib = catalog.library(conn, params.get("table") or viewer.default_table, viewer.features_type)
            j = sql.Identifier(lib.joints)
            rows = conn.cursor(binary=True).execute(
                sql.SQL("SELECT {k}::pg_catalog.int8, {j}[m:m] FROM {t},"
                        " LATERAL (SELECT (pg_catalog.array_length({j}, 1) OPERATOR(pg_catalog.+) 1)"
                        " OPERATOR(pg_catalog./) 2 AS m) mid"
                        " WHERE {k} OPERATOR(pg_catalog.=) ANY (%s::pg_catalog.int8[])").format(
                    k=sql.Identifier(lib.key), j=j, t=lib.ident), (ids,)).fetchall()
        out = [np.array([len(rows)], "<u4").tobytes()]
        for key, frame in rows:
            pose = np.asarray(frame, np.float32).reshape(-1)
            if pose.size != 51:
                pose = np.full(51, np.nan, np.float32)
            out.append(np.array([key], "<i8").tobytes() + pose.astype("<f4").tobytes())
        return b"".join(out)

    async def stills(request):
        return binary(await run_in_threadpool(stills_sync, dict(request.query_params)))

    def clip_sync(params):
        if params.get("upload"):
            upload = viewer.uploads.get(params["upload"])
            return wire.encode(upload.joints, upload.fps)
        key = int_arg(params, "id")
        with viewer.connection() as conn:
            lib = catalog.library(conn, params.get("table") or viewer.default_table, viewer.features_type)
            row = conn.cursor(binary=True).execute(
                sql.SQL("SELECT {fps}::pg_catalog.float8, {j} FROM {t} WHERE {k} OPERATOR(pg_catalog.=) %s").format(
                    fps=sql.Identifier(lib.fps), j=sql.Identifier(lib.joints), t=lib.ident,
                    k=sql.Identifier(lib.key)), (key,)).fetchone()
        if row is None:
            raise ViewerError("02000", f"table {lib.display} has no clip {key}", status=404)
        return wire.encode(row[1], row[0])

    async def clip(request):
        return binary(await run_in_threadpool(clip_sync, dict(request.query_params)))

    def clips_sync(params):
        """Several clips of a table in one response (the query page's answers): a uint32 count,
        then each clip's key (int64), the length of its message (uint32) and the message."""
        try:
            ids = [int(x) for x in (params.get("ids") or "").split(",") if x]
        except ValueError:
            raise ViewerError("22P02", "ids must be integers separated by commas")
        if len(ids) > MAX_K + 1:
            raise ViewerError("54000", f"at most {MAX_K + 1} clips a request")
        with viewer.connection() as conn:
            lib = catalog.library(conn, params.get("table") or viewer.default_table, viewer.features_type)
            rows = conn.cursor(binary=True).execute(
                sql.SQL("SELECT {k}::pg_catalog.int8, {fps}::pg_catalog.float8, {j} FROM {t}"
                        " WHERE {k} OPERATOR(pg_catalog.=) ANY (%s::pg_catalog.int8[])").format(
                    k=sql.Identifier(lib.key), fps=sql.Identifier(lib.fps), j=sql.Identifier(lib.joints),
                    t=lib.ident), (ids,)).fetchall()
        found = {key: wire.encode(joints, fps) for key, fps, joints in rows}
        parts = [np.array([len(found)], "<u4").tobytes()]
        for key in ids:
            if key in found:
                parts += [np.array([key], "<i8").tobytes(), np.array([len(found[key])], "<u4").tobytes(), found[key]]
        return b"".join(parts)

    async def clips(request):
        return binary(await run_in_threadpool(clips_sync, dict(request.query_params)))

    def query_sync(params):
        k = int_arg(params, "k", 10, 1, MAX_K)
        with viewer.connection() as conn:
            lib = catalog.library(conn, params.get("table") or viewer.default_table, viewer.features_type)
            q, q_args, query = query_features(viewer, conn, lib, params)
            not_itself = sql.SQL("TRUE")
            if "id" in query:
                not_itself = sql.SQL("{} OPERATOR(pg_catalog.<>) %s").format(sql.Identifier(lib.key))
            rows = conn.execute(
                sql.SQL("SELECT a.key, a.title, a.label, a.score, {ext}.motion_frame_count(a.f),"
                        " {ext}.motion_fps(a.f), {ext}.motion_explain({q}, a.f)"
                        " FROM (SELECT {k} AS key, {title} AS title, {label} AS label, {f} AS f,"
                        "  {f} {op} {q} AS score FROM {t} WHERE {not_itself}"
                        "  ORDER BY {f} {op} {q} LIMIT %s) a ORDER BY a.score").format(
                    ext=viewer.ext, q=q, k=sql.Identifier(lib.key),
                    title=sql.Identifier(lib.title) if lib.title else sql.NULL,
                    label=sql.Identifier(lib.label) if lib.label else sql.NULL,
                    f=sql.Identifier(lib.features), op=viewer.op(), t=lib.ident, not_itself=not_itself),
                _ordered(q_args, query, k)).fetchall()
            order = conn.execute(sql.SQL("SELECT {}.motion_tree_order()").format(viewer.ext)).fetchone()[0]
        names = viewer.joint_names
        return {
            "table": lib.display, "query": query, "k": k, "tree_order": order,
            "answers": [{"id": key, "name": t, "label": l, "score": s, "frames": fr, "fps": fps,
                         "seconds": fr / fps if fps else None, "explain": explain_summary(e, names)}
                        for key, t, l, s, fr, fps, e in rows],
        }

    def _ordered(q_args, query, k):
        # The statement reads, in order: explain's query (outer SELECT), the score's query, the
        # clip to leave out (a library query), the ORDER BY's query, k.
        args = list(q_args) + list(q_args)
        if "id" in query:
            args.append(query["id"])
        return args + list(q_args) + [k]

    async def query_page(request):
        return JSONResponse(await run_in_threadpool(query_sync, dict(request.query_params)))

    async def upload(request):
        limit = viewer.upload_limit
        length = request.headers.get("content-length")
        if length is None or not length.isdigit():
            return json_error("54000", "an upload needs a Content-Length", status=411)
        if int(length) > 2 * limit + (1 << 16):
            return json_error("54000", f"the upload is larger than the {limit} bytes a file may have",
                              status=413)
        form = await request.form(max_files=2, max_fields=4)
        try:
            files = {}
            for item in form.getlist("file"):
                if not hasattr(item, "read"):
                    continue
                data = await item.read(limit + 1)
                if len(data) > limit:
                    raise ViewerError("54000", f"{item.filename} is larger than the {limit} bytes a file may have",
                                      status=413)
                name = item.filename or ""
                if name.lower().endswith(".gz"):
                    try:
                        data = gunzip(data, limit)
                    except Unreadable as e:
                        raise ViewerError("54000", f"{name}: {e}", status=413)
                    except Exception as e:  # zlib's or ISA-L's error, or a cut stream (EOFError)
                        raise ViewerError("22P02", f"{name} is not a readable gzip file: {e}")
                    name = name[:-3]
                files[pathlib.PurePath(name).suffix.lower()] = (name, data)
            fps = form.get("fps") or "120"
            return JSONResponse(await run_in_threadpool(import_upload, files, fps))
        finally:
            await form.close()

    def import_upload(files, fps_text):
        try:
            fps = float(fps_text)
        except ValueError:
            raise ViewerError("22P02", f"invalid input syntax for fps: \"{fps_text[:40]}\"")
        with viewer.connection() as conn:
            cur = conn.cursor(binary=True)
            if ".bvh" in files and len(files) == 1:
                name, data = files[".bvh"]
                row = cur.execute(
                    sql.SQL("SELECT c.fps::pg_catalog.float8, c.joints, {ext}.motion_features(c.joints, c.fps)::pg_catalog.text"
                            " FROM {ext}.motion_joints_from_bvh(%s) c").format(ext=viewer.ext),
                    (decode_text(data, name),)).fetchone()
            elif len(files) == 1 and set(files) <= {".fbx", ".glb", ".gltf"}:
                # Binary files, sent as they are; the server recognises the rig by its names.
                (suffix, (name, data)), = files.items()
                function = "motion_joints_from_fbx" if suffix == ".fbx" else "motion_joints_from_gltf"
                row = cur.execute(
                    sql.SQL("SELECT c.fps::pg_catalog.float8, c.joints, {ext}.motion_features(c.joints, c.fps)::pg_catalog.text"
                            " FROM {ext}.{f}(%s::pg_catalog.bytea) c").format(ext=viewer.ext, f=sql.Identifier(function)),
                    (data,)).fetchone()
            elif set(files) == {".asf", ".amc"}:
                name, amc = files[".amc"]
                asf = decode_text(files[".asf"][1], files[".asf"][0])
                row = cur.execute(
                    sql.SQL("SELECT c.fps::pg_catalog.float8, c.joints, {ext}.motion_features(c.joints, c.fps)::pg_catalog.text"
                            " FROM {ext}.motion_joints_from_amc(%s, %s, %s::pg_catalog.float4) c").format(ext=viewer.ext),
                    (asf, decode_text(amc, name), fps)).fetchone()
            else:
                raise ViewerError("22023", "upload one .bvh, .fbx, .glb or .gltf file, or an .asf and an .amc file together")
        fps, joints, features = row
        stem = pathlib.PurePath(name).stem
        token = viewer.uploads.add(Upload(stem, fps, np.asarray(joints, np.float32), features))
        return {"upload": token, "name": stem, "frames": int(joints.shape[0]), "fps": fps,
                "seconds": joints.shape[0] / fps}

    def store_sync(body):
        upload = viewer.uploads.get(body.get("upload"))
        with viewer.connection(write=True) as conn:
            lib = catalog.library(conn, body.get("table") or viewer.default_table, viewer.features_type)
            cols = [sql.Identifier(lib.fps), sql.Identifier(lib.joints), sql.Identifier(lib.features)]
            vals = [sql.SQL("%s"), sql.SQL("%s"), sql.SQL("{}.motion_features(%s, %s)").format(viewer.ext)]
            args = [upload.fps, upload.joints, upload.joints, upload.fps]
            if lib.title:
                cols.append(sql.Identifier(lib.title))
                vals.append(sql.SQL("%s"))
                args.append(str(body.get("name") or upload.name)[:200])
            if lib.label and body.get("label"):
                cols.append(sql.Identifier(lib.label))
                vals.append(sql.SQL("%s"))
                args.append(str(body["label"])[:200])
            key = conn.execute(
                sql.SQL("INSERT INTO {t} ({cols}) VALUES ({vals}) RETURNING {k}").format(
                    t=lib.ident, cols=sql.SQL(", ").join(cols), vals=sql.SQL(", ").join(vals),
                    k=sql.Identifier(lib.key)), args).fetchone()[0]
        return {"table": lib.display, "id": key}

    async def store(request):
        try:
            body = await request.json()
        except ValueError:
            return json_error("22P02", "the request is not JSON")
        if not isinstance(body, dict):
            return json_error("22P02", "the request is not a JSON object")
        return JSONResponse(await run_in_threadpool(store_sync, body))

    def takes_sync(params):
        k = int_arg(params, "k", 10, 1, MAX_HITS)
        with viewer.connection() as conn:
            seg = catalog.segments(conn, params.get("segments") or "", viewer.features_type, viewer.segments_trigger)
            lib = catalog.library(conn, params.get("table") or viewer.default_table, viewer.features_type) \
                if not params.get("upload") else None
            q, q_args, query = query_features(viewer, conn, lib, params)
            hits = conn.execute(
                sql.SQL("SELECT h.take_id, h.start_frame, h.end_frame, h.score"
                        " FROM {ext}.motion_search(%s::pg_catalog.oid::pg_catalog.regclass, {q}, %s) h").format(
                    ext=viewer.ext, q=q), [seg.oid] + list(q_args) + [k]).fetchall()
            ids = sorted({h[0] for h in hits})
            takes = conn.execute(
                sql.SQL("SELECT t.{k}::pg_catalog.int8, {title}, t.{fps}::pg_catalog.float8,"
                        " (SELECT pg_catalog.max(s.end_frame) FROM {seg} s WHERE s.take_id OPERATOR(pg_catalog.=) t.{k})"
                        " FROM {takes} t WHERE t.{k} OPERATOR(pg_catalog.=) ANY (%s::pg_catalog.int8[]) ORDER BY 1").format(
                    k=sql.Identifier(seg.take_key), fps=sql.Identifier(seg.take_fps), seg=seg.ident,
                    title=sql.SQL("t.{}").format(sql.Identifier(seg.take_title)) if seg.take_title else sql.NULL,
                    takes=seg.takes_ident), (ids,)).fetchall()
        return {
            "segments": seg.display, "takes_table": seg.takes_name, "query": query,
            "query_table": lib.display if lib else None,
            "hits": [{"take": t, "start": s, "end": e, "score": sc} for t, s, e, sc in hits],
            "takes": [{"id": i, "name": n, "fps": f, "frames": fr} for i, n, f, fr in takes],
            "context_seconds": CONTEXT_SECONDS,
        }

    async def takes_page(request):
        return JSONResponse(await run_in_threadpool(takes_sync, dict(request.query_params)))

    def take_window_sync(params):
        take = int_arg(params, "take")
        start = int_arg(params, "start", None, 0, 1 << 30)
        end = int_arg(params, "end", None, 1, 1 << 30)
        if end <= start:
            raise ViewerError("22023", "end must come after start")
        with viewer.connection() as conn:
            seg = catalog.segments(conn, params.get("segments") or "", viewer.features_type, viewer.segments_trigger)
            row = conn.execute(
                sql.SQL("SELECT {fps}::pg_catalog.float8 FROM {takes} WHERE {k} OPERATOR(pg_catalog.=) %s").format(
                    fps=sql.Identifier(seg.take_fps), takes=seg.takes_ident, k=sql.Identifier(seg.take_key)),
                (take,)).fetchone()
            if row is None:
                raise ViewerError("02000", f"table {seg.takes_name} has no take {take}", status=404)
            fps = row[0]
            context = int(round(CONTEXT_SECONDS * fps))
            first = max(0, start - context)
            last = end + context
            # The window and its context only: a slice of the take's array (frames count from 0).
            joints = conn.cursor(binary=True).execute(
                sql.SQL("SELECT {j}[%s:%s] FROM {takes} WHERE {k} OPERATOR(pg_catalog.=) %s").format(
                    j=sql.Identifier(seg.take_joints), takes=seg.takes_ident, k=sql.Identifier(seg.take_key)),
                (first + 1, last, take)).fetchone()[0]
        if joints is None or np.asarray(joints).size == 0:
            raise ViewerError("22023", f"take {take} has no frames from {start}")
        return wire.encode(joints, fps, first_frame=first)

    async def take_window(request):
        return binary(await run_in_threadpool(take_window_sync, dict(request.query_params)))

    async def index(request):
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    three = NODE_MODULES / "three"
    routes = [
        Route("/", index),
        Route("/api/info", info),
        Route("/api/library", library_page),
        Route("/api/stills", stills),
        Route("/api/clip", clip),
        Route("/api/clips", clips),
        Route("/api/query", query_page),
        Route("/api/upload", upload, methods=["POST"]),
        Route("/api/store", store, methods=["POST"]),
        Route("/api/takes", takes_page),
        Route("/api/take", take_window),
        Mount("/static", StaticFiles(directory=STATIC)),
    ]
    if three.is_dir():
        routes += [Mount("/vendor/three/addons", StaticFiles(directory=three / "examples" / "jsm")),
                   Mount("/vendor/three", StaticFiles(directory=three / "build"))]
    return routes


def error_handlers():
    async def viewer_error(request, exc):
        return json_error(exc.sqlstate, exc.message, exc.hint, exc.status)

    async def database_error(request, exc):
        diag = exc.diag
        if exc.sqlstate is None:
            log.warning("database unreachable: %s", exc)
            return json_error("08006", "the database cannot be reached", str(exc).splitlines()[0] if str(exc) else None, 503)
        return json_error(exc.sqlstate, diag.message_primary or str(exc), diag.message_hint, 400)

    async def pool_timeout(request, exc):
        return json_error("53300", "every connection of the viewer is busy: try again", status=503)

    async def anything(request, exc):
        # The trace goes to the viewer's log, never to the page.
        log.error("internal error on %s", request.url.path, exc_info=exc)
        return json_error("XX000", "internal error in the viewer (its log has the details)", status=500)

    return {ViewerError: viewer_error, psycopg.Error: database_error, PoolTimeout: pool_timeout,
            Exception: anything}


def create_app(dsn, allow_store=False, statement_timeout_ms=DEFAULT_STATEMENT_TIMEOUT_MS,
               default_table=DEFAULT_TABLE):
    """The viewer as an ASGI application (for uvicorn, or any ASGI server)."""
    viewer = Viewer(dsn, allow_store, statement_timeout_ms, default_table)

    import contextlib

    @contextlib.asynccontextmanager
    async def lifespan(app):
        await run_in_threadpool(viewer.open)
        try:
            yield
        finally:
            await run_in_threadpool(viewer.close)

    app = Starlette(routes=make_routes(viewer), exception_handlers=error_handlers(), lifespan=lifespan,
                    middleware=[Middleware(GZipMiddleware, minimum_size=1024)])
    app.state.viewer = viewer
    return app


def main(argv=None):
    """`pg-motion-view`: serve the viewer until Ctrl-C."""
    import uvicorn

    p = argparse.ArgumentParser(prog="pg-motion-view", description=__doc__.split("\n\n")[0])
    p.add_argument("dsn", nargs="?", default="",
                   help="libpq connection string (default: the PG* environment, as psql)")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to listen on (default {DEFAULT_HOST}: this machine only)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0 picks a free one)")
    p.add_argument("--table", default=DEFAULT_TABLE, help=f"the library the pages open (default {DEFAULT_TABLE})")
    p.add_argument("--allow-store", action="store_true",
                   help="let the page store uploaded clips in a table (connections are read-only otherwise)")
    p.add_argument("--statement-timeout", type=int, default=DEFAULT_STATEMENT_TIMEOUT_MS, metavar="MS",
                   help=f"time limit of every statement (default {DEFAULT_STATEMENT_TIMEOUT_MS} ms)")
    args = p.parse_args(argv)
    if not NODE_MODULES.joinpath("three", "build", "three.module.js").is_file():
        sys.exit(f"pg-motion-view: three.js is not installed in {NODE_MODULES}: run `npm ci` in {HERE}"
                 " (tools/setup.sh does), or point PGM_VIEWER_MODULES at a node_modules that has three")
    try:
        psycopg.connect(args.dsn).close()
    except psycopg.Error as e:
        sys.exit(f"pg-motion-view: cannot connect to the database: {e}")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    app = create_app(args.dsn, args.allow_store, args.statement_timeout, args.table)
    config = uvicorn.Config(app, host=args.host, port=args.port, log_level="warning", lifespan="on")
    server = uvicorn.Server(config)

    # The address, once the socket is bound (with --port 0 the port is known only then).
    original_startup = server.startup

    async def startup(sockets=None):
        await original_startup(sockets)
        for s in server.servers:
            for sock in s.sockets:
                host, port = sock.getsockname()[:2]
                mode = "read-only" if not args.allow_store else "storing uploads allowed"
                print(f"pg_motion viewer on http://{host}:{port}/ (database {app.state.viewer.database}, {mode});"
                      " Ctrl-C stops it", flush=True)

    server.startup = startup
    try:
        server.run()
    except KeyboardInterrupt:
        # uvicorn has shut down gracefully and passes Ctrl-C on: the stop the user asked for.
        pass
    print("pg_motion viewer stopped", flush=True)


if __name__ == "__main__":
    main()
