"""psycopg adapters: numpy joint arrays go to the server as real[] in binary, and motion_features
values come back as `MotionFeatures`."""

import struct

import numpy as np
import psycopg
from psycopg import sql
from psycopg.adapt import Dumper, Loader
from psycopg.pq import Format
from psycopg.types import TypeInfo

from .features import MotionFeatures

FLOAT4_OID = 700
FLOAT4_ARRAY_OID = 1021


class JointsDumper(Dumper):
    """A numpy array (any shape, any numeric dtype) as real[] of the same shape, in Postgres'
    binary array form: motion_features(%s, %s) takes a (frames, 17, 3) array as it is."""

    format = Format.BINARY
    oid = FLOAT4_ARRAY_OID

    def dump(self, obj):
        a = np.asarray(obj)
        if not (np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_):
            raise TypeError(f"pg_motion sends numeric numpy arrays as real[], not {a.dtype}")
        if a.size == 0:
            return struct.pack(">iii", 0, 0, FLOAT4_OID)
        dims = [v for d in a.shape for v in (d, 1)]
        header = struct.pack(f">iii{len(dims)}i", a.ndim, 0, FLOAT4_OID, *dims)
        body = np.empty(a.size, dtype=[("length", ">i4"), ("value", ">f4")])
        body["length"] = 4
        body["value"] = a.reshape(-1)
        return header + body.tobytes()


class JointsLoader(Loader):
    """real[] in binary, straight into a float32 numpy array of its shape (`register(conn,
    arrays=True)`; results fetched with `binary=True`)."""

    format = Format.BINARY

    def load(self, data):
        data = bytes(data)
        ndim, _, _ = struct.unpack_from(">iii", data)
        if ndim == 0:
            return np.zeros(0, np.float32)
        dims = struct.unpack_from(f">{2 * ndim}i", data, 12)[::2]
        body = np.frombuffer(data, dtype=[("length", ">i4"), ("value", ">f4")], offset=12 + 8 * ndim)
        if (body["length"] < 0).any():
            raise psycopg.DataError("a real[] with NULL elements cannot be a numpy array")
        return body["value"].astype(np.float32).reshape(dims)


class _FeaturesLoader(Loader):
    joints = ()


class FeaturesBinaryLoader(_FeaturesLoader):
    format = Format.BINARY

    def load(self, data):
        return MotionFeatures.from_binary(data, self.joints)


class FeaturesTextLoader(_FeaturesLoader):
    format = Format.TEXT

    def load(self, data):
        return MotionFeatures.from_text(bytes(data).decode(), self.joints)


def extension_schema(conn):
    """The schema the pg_motion extension lives in (its functions and types are named with it)."""
    row = conn.execute(
        "SELECT n.nspname FROM pg_catalog.pg_extension e JOIN pg_catalog.pg_namespace n"
        " ON n.oid OPERATOR(pg_catalog.=) e.extnamespace"
        " WHERE e.extname OPERATOR(pg_catalog.=) 'pg_motion'").fetchone()
    if row is None:
        raise psycopg.ProgrammingError("the database has no pg_motion extension: CREATE EXTENSION pg_motion first")
    return row[0]


def register(context, arrays=False):
    """Registers the adapters on a connection or cursor (or anything with `adapters`) whose
    database has the extension. The joint names and the type's OID are read from the database,
    so a connection to another installation or schema works too. With `arrays`, real[] values
    fetched in binary (`binary=True`) come back as float32 numpy arrays of their shape."""
    conn = context if isinstance(context, psycopg.Connection) else context.connection
    # The extension's own type and function, by their schema: never a look-alike on the path.
    schema = extension_schema(conn)
    oid, array_oid = conn.execute(
        "SELECT t.oid, t.typarray FROM pg_catalog.pg_type t JOIN pg_catalog.pg_namespace n"
        " ON n.oid OPERATOR(pg_catalog.=) t.typnamespace WHERE n.nspname OPERATOR(pg_catalog.=) %s"
        " AND t.typname OPERATOR(pg_catalog.=) 'motion_features'", (schema,)).fetchone()
    info = TypeInfo("motion_features", oid, array_oid)
    names = conn.execute(sql.SQL("SELECT {}.motion_joint_names()").format(sql.Identifier(schema))).fetchone()[0]
    joints = tuple(names[1:])  # every joint but the root is coded
    adapters = context.adapters
    adapters.register_dumper(np.ndarray, JointsDumper)
    if arrays:
        adapters.register_loader(FLOAT4_ARRAY_OID, JointsLoader)
    for base in (FeaturesBinaryLoader, FeaturesTextLoader):
        adapters.register_loader(info.oid, type(base.__name__, (base,), {"joints": joints}))
    info.register(context)
