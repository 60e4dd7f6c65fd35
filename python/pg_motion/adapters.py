"""psycopg adapters: numpy joint arrays go to the server as real[] in binary, and motion_features
values come back as `MotionFeatures`."""

import struct

import numpy as np
import psycopg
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


def register(context):
    """Registers the adapters on a connection or cursor (or anything with `adapters`) whose
    database has the extension. The joint names and the type's OID are read from the database,
    so a connection to another installation or schema works too."""
    conn = context if isinstance(context, psycopg.Connection) else context.connection
    info = TypeInfo.fetch(conn, "motion_features")
    if info is None:
        raise psycopg.ProgrammingError("the database has no motion_features type: CREATE EXTENSION pg_motion first")
    names = conn.execute("SELECT motion_joint_names()").fetchone()[0]
    joints = tuple(names[1:])  # every joint but the root is coded
    adapters = context.adapters
    adapters.register_dumper(np.ndarray, JointsDumper)
    for base in (FeaturesBinaryLoader, FeaturesTextLoader):
        adapters.register_loader(info.oid, type(base.__name__, (base,), {"joints": joints}))
    info.register(context)
