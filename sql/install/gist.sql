-- The GiST operator class: ORDER BY features <~> q LIMIT k through an index, exactly.

-- The index's key type: bytes, read and written as bytea is, but stored uncompressed (a leaf's
-- key is over the size at which Postgres would compress a bytea in an index, and decompressing
-- it at every visit would cost more than it saves).
CREATE TYPE motion_index_key;
CREATE FUNCTION motion_index_key_in(cstring) RETURNS motion_index_key
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE internal AS 'byteain';
CREATE FUNCTION motion_index_key_out(motion_index_key) RETURNS cstring
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE internal AS 'byteaout';
CREATE TYPE motion_index_key (
    INPUT = motion_index_key_in,
    OUTPUT = motion_index_key_out,
    INTERNALLENGTH = VARIABLE,
    STORAGE = plain
);
COMMENT ON TYPE motion_index_key IS 'The key of a motion_features GiST index entry: a leaf''s trajectory or an inner entry''s box, stored uncompressed.';
COMMENT ON FUNCTION motion_index_key_in(cstring) IS 'Input of motion_index_key (bytea''s hex form).';
COMMENT ON FUNCTION motion_index_key_out(motion_index_key) IS 'Output of motion_index_key (bytea''s hex form), for index inspection.';

CREATE FUNCTION motion_gist_compress(internal) RETURNS internal
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_compress_wrapper';
CREATE FUNCTION motion_gist_union(internal, internal) RETURNS motion_index_key
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_union_wrapper';
CREATE FUNCTION motion_gist_penalty(internal, internal, internal) RETURNS internal
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_penalty_wrapper';
CREATE FUNCTION motion_gist_picksplit(internal, internal) RETURNS internal
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_picksplit_wrapper';
CREATE FUNCTION motion_gist_same(motion_index_key, motion_index_key, internal) RETURNS internal
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_same_wrapper';
CREATE FUNCTION motion_gist_consistent(internal, motion_features, smallint, oid, internal) RETURNS boolean
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_consistent_wrapper';
CREATE FUNCTION motion_gist_distance(internal, motion_features, smallint, oid, internal) RETURNS double precision
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_distance_wrapper';
CREATE FUNCTION motion_gist_sortsupport(internal) RETURNS void
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_sortsupport_wrapper';
COMMENT ON FUNCTION motion_gist_compress(internal) IS 'GiST support: a motion_features value to its leaf key, its trajectory.';
COMMENT ON FUNCTION motion_gist_union(internal, internal) IS 'GiST support: the box covering a set of keys.';
COMMENT ON FUNCTION motion_gist_penalty(internal, internal, internal) IS 'GiST support: how much a key would grow to take in a new one.';
COMMENT ON FUNCTION motion_gist_picksplit(internal, internal) IS 'GiST support: quadratic split of a full page.';
COMMENT ON FUNCTION motion_gist_same(motion_index_key, motion_index_key, internal) IS 'GiST support: key equality.';
COMMENT ON FUNCTION motion_gist_consistent(internal, motion_features, smallint, oid, internal) IS 'GiST support: for <~|, whether an entry''s lower bound is below the radius; for ~@, always (keys hold no duration); rows are rechecked.';
COMMENT ON FUNCTION motion_gist_distance(internal, motion_features, smallint, oid, internal) IS 'GiST support: a lower bound of <~> for everything below an entry, under any model; leaf rows are rechecked.';
COMMENT ON FUNCTION motion_gist_sortsupport(internal) IS 'GiST support: the order a sorted build lays leaves out in (a Morton code of posture, travel and arm motion).';

-- How long a motion lasts, as an index on features can answer it: every entry passes (its key
-- holds no duration) and each row is checked before its <~> is computed, so a search that asks
-- only for windows of some lengths compares no window of another exactly.
CREATE FUNCTION motion_lasts_between(features motion_features, seconds double precision[]) RETURNS boolean
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_lasts_between_wrapper';
COMMENT ON FUNCTION motion_lasts_between(motion_features, double precision[]) IS
    'True when the motion lasts (frames over frame rate) from seconds[1] to seconds[2] seconds, both included (the function behind ~@); another shape of seconds is an error (22023).';
CREATE OPERATOR ~@ (
    LEFTARG = motion_features, RIGHTARG = double precision[], FUNCTION = motion_lasts_between
);
COMMENT ON OPERATOR ~@ (motion_features, double precision[]) IS
    'Lasts between: features ~@ ARRAY[1.0, 2.5] is true when the motion lasts from 1 to 2.5 seconds; an index on features answers it, checking each row before ordering by <~>.';

CREATE OPERATOR CLASS motion_features_ops
    DEFAULT FOR TYPE motion_features USING gist AS
    OPERATOR 1 <~> (motion_features, motion_features) FOR ORDER BY float_ops,
    OPERATOR 2 <~| (motion_features, motion_radius),
    OPERATOR 3 ~@ (motion_features, double precision[]),
    FUNCTION 1 motion_gist_consistent(internal, motion_features, smallint, oid, internal),
    FUNCTION 2 motion_gist_union(internal, internal),
    FUNCTION 3 motion_gist_compress(internal),
    FUNCTION 5 motion_gist_penalty(internal, internal, internal),
    FUNCTION 6 motion_gist_picksplit(internal, internal),
    FUNCTION 7 motion_gist_same(motion_index_key, motion_index_key, internal),
    FUNCTION 8 motion_gist_distance(internal, motion_features, smallint, oid, internal),
    FUNCTION 11 motion_gist_sortsupport(internal),
    STORAGE motion_index_key;
COMMENT ON OPERATOR CLASS motion_features_ops USING gist IS
    'Default GiST class for motion_features: leaf keys are the values'' trajectories, inner keys boxes around them (independent of any model), the distance a lower bound of <~>, rows rechecked: ORDER BY features <~> q LIMIT k returns exactly what a sequential scan returns.';

COMMENT ON OPERATOR FAMILY motion_features_ops USING gist IS 'The operator family of motion_features_ops.';
