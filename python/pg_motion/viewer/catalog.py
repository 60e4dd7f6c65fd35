"""The tables the viewer may show, found in the catalog, never taken from the browser as SQL.

A browser names a table as text. It becomes a `Library` or a `Segments` only through the catalog:
the relation it names, its columns by type, its key, and (for segments) the takes table whose
trigger fills it. Every statement the viewer runs is built from these catalog names, quoted with
`psycopg.sql.Identifier`, and from the extension's schema, so neither the browser nor the
connection's search_path decides what a query reaches.
"""

from dataclasses import dataclass, field
from typing import Optional, Tuple

from psycopg import sql

from .errors import ViewerError

INTEGER_TYPES = ("int2", "int4", "int8")
TEXT_TYPES = ("text", "varchar", "bpchar", "name")
NUMBER_TYPES = ("float4", "float8", "numeric", "int2", "int4", "int8")


@dataclass(frozen=True)
class Library:
    """A table of clips: a single-column integer key, a `motion_features` column, a real[] joints
    column and a frame-rate column; a `label` and a `name` column where it has them."""

    oid: int
    schema: str
    name: str
    key: str
    features: str
    joints: str
    fps: str
    label: Optional[str]
    title: Optional[str]
    text_columns: Tuple[str, ...] = field(default=())

    @property
    def ident(self):
        return sql.Identifier(self.schema, self.name)

    @property
    def display(self):
        return self.name if self.schema == "public" else f"{self.schema}.{self.name}"


@dataclass(frozen=True)
class Segments:
    """A segments table (take_id, start_frame, end_frame, features) and the takes table whose
    `motion_segments_trigger` fills it, with the key, joints and frame-rate columns the trigger
    names."""

    oid: int
    schema: str
    name: str
    takes_schema: str
    takes_name: str
    take_key: str
    take_joints: str
    take_fps: str
    take_title: Optional[str]

    @property
    def ident(self):
        return sql.Identifier(self.schema, self.name)

    @property
    def takes_ident(self):
        return sql.Identifier(self.takes_schema, self.takes_name)

    @property
    def display(self):
        return self.name if self.schema == "public" else f"{self.schema}.{self.name}"


COLUMNS = """
SELECT a.attname, t.typname, tn.nspname, a.atttypid OPERATOR(pg_catalog.=) %(features_type)s
FROM pg_catalog.pg_attribute a
JOIN pg_catalog.pg_type t ON t.oid OPERATOR(pg_catalog.=) a.atttypid
JOIN pg_catalog.pg_namespace tn ON tn.oid OPERATOR(pg_catalog.=) t.typnamespace
WHERE a.attrelid OPERATOR(pg_catalog.=) %(oid)s AND a.attnum OPERATOR(pg_catalog.>) 0
  AND NOT a.attisdropped
ORDER BY a.attnum
"""

PRIMARY_KEY = """
SELECT a.attname, t.typname
FROM pg_catalog.pg_index i
JOIN pg_catalog.pg_attribute a ON a.attrelid OPERATOR(pg_catalog.=) i.indrelid
     AND a.attnum OPERATOR(pg_catalog.=) i.indkey[0]
JOIN pg_catalog.pg_type t ON t.oid OPERATOR(pg_catalog.=) a.atttypid
WHERE i.indrelid OPERATOR(pg_catalog.=) %s AND i.indisprimary AND i.indnatts OPERATOR(pg_catalog.=) 1
"""

RELATION = """
SELECT c.oid::pg_catalog.int8, n.nspname, c.relname,
       pg_catalog.has_table_privilege(c.oid, 'SELECT')
FROM pg_catalog.pg_class c
JOIN pg_catalog.pg_namespace n ON n.oid OPERATOR(pg_catalog.=) c.relnamespace
WHERE c.oid OPERATOR(pg_catalog.=) %s::pg_catalog.regclass
  AND c.relkind OPERATOR(pg_catalog.=) ANY ('{r,p,v,m,f}'::pg_catalog.char[])
"""

# Every trigger of motion_segments_trigger: its table, and the arguments that name the segments
# table and the key, joints and frame-rate columns.
SEGMENT_TRIGGERS = """
SELECT n.nspname, c.relname, pg_catalog.encode(tg.tgargs, 'escape'), tg.tgnargs
FROM pg_catalog.pg_trigger tg
JOIN pg_catalog.pg_class c ON c.oid OPERATOR(pg_catalog.=) tg.tgrelid
JOIN pg_catalog.pg_namespace n ON n.oid OPERATOR(pg_catalog.=) c.relnamespace
WHERE tg.tgfoid OPERATOR(pg_catalog.=) %s AND NOT tg.tgisinternal
"""


def extension_objects(conn):
    """The extension's schema, and the OIDs of its type and of its segments trigger function."""
    row = conn.execute(
        "SELECT n.nspname, t.oid, p.oid FROM pg_catalog.pg_extension e"
        " JOIN pg_catalog.pg_namespace n ON n.oid OPERATOR(pg_catalog.=) e.extnamespace"
        " JOIN pg_catalog.pg_type t ON t.typnamespace OPERATOR(pg_catalog.=) n.oid"
        "  AND t.typname OPERATOR(pg_catalog.=) 'motion_features'"
        " JOIN pg_catalog.pg_proc p ON p.pronamespace OPERATOR(pg_catalog.=) n.oid"
        "  AND p.proname OPERATOR(pg_catalog.=) 'motion_segments_trigger'"
        " WHERE e.extname OPERATOR(pg_catalog.=) 'pg_motion'").fetchone()
    if row is None:
        raise ViewerError("55000", "the database has no pg_motion extension",
                          "CREATE EXTENSION pg_motion in the database the viewer connects to.")
    return row


def _relation(conn, text):
    """(oid, schema, name) of the table `text` names, as SQL names it; the SQL error where it
    names none (42P01), and 42501 where the viewer's role may not read it."""
    if not isinstance(text, str) or not text.strip() or len(text) > 200:
        raise ViewerError("42602", "a table name is needed (up to 200 characters)")
    row = conn.execute(RELATION, (text,)).fetchone()
    if row is None:
        raise ViewerError("42809", f"\"{text}\" is not a table")
    oid, schema, name, readable = row
    if not readable:
        raise ViewerError("42501", f"permission denied for table {name}")
    return oid, schema, name


def _columns(conn, oid, features_type):
    return conn.execute(COLUMNS, {"oid": oid, "features_type": features_type}).fetchall()


def library(conn, text, features_type):
    """The `Library` a table name names, or the error that says what it lacks."""
    oid, schema, name = _relation(conn, text)
    columns = _columns(conn, oid, features_type)
    features = [c for c, _, _, is_features in columns if is_features]
    joints = [c for c, typ, _, _ in columns if typ == "_float4"]
    fps = [c for c, typ, _, _ in columns if c == "fps" and typ in NUMBER_TYPES]
    texts = tuple(c for c, typ, _, _ in columns if typ in TEXT_TYPES)
    if not features:
        raise ViewerError("42703", f"table {name} has no motion_features column",
                          "The viewer shows tables of clips: a motion_features column beside the joints it was computed from.")
    if not joints:
        raise ViewerError("42703", f"table {name} has no real[] joints column",
                          "The viewer draws the joints: a real[] column of [frames][17][3] world positions.")
    if not fps:
        raise ViewerError("42703", f"table {name} has no fps column")
    key = conn.execute(PRIMARY_KEY, (oid,)).fetchone()
    if key is None or key[1] not in INTEGER_TYPES:
        raise ViewerError("42P10", f"table {name} has no integer primary key of one column",
                          "The viewer names clips by an integer key (for example id bigserial PRIMARY KEY).")
    return Library(
        oid=oid, schema=schema, name=name, key=key[0], features=features[0], joints=joints[0],
        fps=fps[0], label="label" if "label" in texts else None,
        title="name" if "name" in texts else None, text_columns=texts)


def _trigger_args(encoded, count):
    """The arguments of a trigger from pg_trigger.tgargs (each ends with a NUL, which
    encode(..., 'escape') writes as \\000)."""
    parts = encoded.split("\\000")
    return [p.replace("\\\\", "\\") for p in parts[:count]]


def _segments_of_trigger(conn, schema, table, args, features_type):
    """The `Segments` one trigger fills, or None where its segments table is not there."""
    if len(args) < 4:
        return None
    names = conn.execute("SELECT pg_catalog.parse_ident(%s)", (args[0],)).fetchone()[0]
    seg_schema, seg_name = (schema, names[0]) if len(names) == 1 else (names[-2], names[-1])
    row = conn.execute(
        "SELECT c.oid::pg_catalog.int8 FROM pg_catalog.pg_class c JOIN pg_catalog.pg_namespace n"
        " ON n.oid OPERATOR(pg_catalog.=) c.relnamespace"
        " WHERE n.nspname OPERATOR(pg_catalog.=) %s AND c.relname OPERATOR(pg_catalog.=) %s"
        " AND pg_catalog.has_table_privilege(c.oid, 'SELECT')",
        (seg_schema, seg_name)).fetchone()
    if row is None:
        return None
    takes_oid = conn.execute(
        "SELECT c.oid::pg_catalog.int8 FROM pg_catalog.pg_class c JOIN pg_catalog.pg_namespace n"
        " ON n.oid OPERATOR(pg_catalog.=) c.relnamespace"
        " WHERE n.nspname OPERATOR(pg_catalog.=) %s AND c.relname OPERATOR(pg_catalog.=) %s",
        (schema, table)).fetchone()[0]
    texts = [c for c, typ, _, _ in _columns(conn, takes_oid, features_type) if typ in TEXT_TYPES]
    return Segments(
        oid=row[0], schema=seg_schema, name=seg_name, takes_schema=schema, takes_name=table,
        take_key=args[1], take_joints=args[2], take_fps=args[3],
        take_title="name" if "name" in texts else None)


def all_segments(conn, features_type, trigger_oid):
    """Every segments table a motion_segments_trigger fills and the viewer's role may read."""
    found = []
    for schema, table, encoded, count in conn.execute(SEGMENT_TRIGGERS, (trigger_oid,)).fetchall():
        seg = _segments_of_trigger(conn, schema, table, _trigger_args(encoded, count), features_type)
        if seg is not None and seg not in found:
            found.append(seg)
    return found


def segments(conn, text, features_type, trigger_oid):
    """The `Segments` a table name names: a table a motion_segments_trigger fills."""
    oid, _, name = _relation(conn, text)
    for seg in all_segments(conn, features_type, trigger_oid):
        if seg.oid == oid:
            return seg
    raise ViewerError("42809", f"table {name} is not filled by a motion_segments_trigger",
                      "Long takes are searched in a segments table: see the reference, \"Long takes\".")


def all_libraries(conn, features_type):
    """Every table of clips the viewer could show (schemas of the system left out)."""
    rows = conn.execute(
        "SELECT DISTINCT c.oid::pg_catalog.int8, n.nspname, c.relname FROM pg_catalog.pg_attribute a"
        " JOIN pg_catalog.pg_class c ON c.oid OPERATOR(pg_catalog.=) a.attrelid"
        " JOIN pg_catalog.pg_namespace n ON n.oid OPERATOR(pg_catalog.=) c.relnamespace"
        " WHERE a.atttypid OPERATOR(pg_catalog.=) %s AND NOT a.attisdropped"
        " AND c.relkind OPERATOR(pg_catalog.=) ANY ('{r,p,v,m,f}'::pg_catalog.char[])"
        " AND n.nspname OPERATOR(pg_catalog.<>) ALL ('{pg_catalog,information_schema}'::pg_catalog.name[])"
        " AND pg_catalog.has_table_privilege(c.oid, 'SELECT')"
        " ORDER BY 2, 3", (features_type,)).fetchall()
    found = []
    for oid, schema, name in rows:
        try:
            found.append(library(conn, sql.Identifier(schema, name).as_string(conn), features_type))
        except ViewerError:
            pass
    return found
