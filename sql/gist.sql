-- The GiST operator class: ORDER BY features <~> q LIMIT k through an index, exactly.

CREATE FUNCTION motion_gist_compress(internal) RETURNS internal
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_compress_wrapper';
CREATE FUNCTION motion_gist_union(internal, internal) RETURNS bytea
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_union_wrapper';
CREATE FUNCTION motion_gist_penalty(internal, internal, internal) RETURNS internal
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_penalty_wrapper';
CREATE FUNCTION motion_gist_picksplit(internal, internal) RETURNS internal
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_picksplit_wrapper';
CREATE FUNCTION motion_gist_same(bytea, bytea, internal) RETURNS internal
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_same_wrapper';
CREATE FUNCTION motion_gist_consistent(internal, motion_features, smallint, oid, internal) RETURNS boolean
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_consistent_wrapper';
CREATE FUNCTION motion_gist_distance(internal, motion_features, smallint, oid, internal) RETURNS double precision
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_distance_wrapper';
COMMENT ON FUNCTION motion_gist_compress(internal) IS 'GiST support: a motion_features value to its index key, a box around its trajectory.';
COMMENT ON FUNCTION motion_gist_union(internal, internal) IS 'GiST support: the box covering a set of keys.';
COMMENT ON FUNCTION motion_gist_penalty(internal, internal, internal) IS 'GiST support: how much a key would grow to take in a new one.';
COMMENT ON FUNCTION motion_gist_picksplit(internal, internal) IS 'GiST support: quadratic split of a full page.';
COMMENT ON FUNCTION motion_gist_same(bytea, bytea, internal) IS 'GiST support: key equality.';
COMMENT ON FUNCTION motion_gist_consistent(internal, motion_features, smallint, oid, internal) IS 'GiST support: for <~|, whether an entry''s lower bound is below the radius; rows are rechecked.';
COMMENT ON FUNCTION motion_gist_distance(internal, motion_features, smallint, oid, internal) IS 'GiST support: a lower bound of <~> for everything below an entry, under any model; leaf rows are rechecked.';

CREATE TYPE motion_radius AS (query motion_features, radius double precision);
COMMENT ON TYPE motion_radius IS 'A query motion and a radius, for features <~| (q, r)::motion_radius: the rows with features <~> q < r.';

CREATE FUNCTION motion_within_radius(features motion_features, query motion_radius) RETURNS boolean
    STABLE STRICT PARALLEL SAFE COST 150 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_within_radius_wrapper';
COMMENT ON FUNCTION motion_within_radius(motion_features, motion_radius) IS
    'True when features <~> query.query < query.radius (the function behind <~|).';

CREATE OPERATOR <~| (
    LEFTARG = motion_features, RIGHTARG = motion_radius, FUNCTION = motion_within_radius,
    RESTRICT = scalarltsel, JOIN = scalarltjoinsel
);
COMMENT ON OPERATOR <~| (motion_features, motion_radius) IS
    'Within a radius: features <~| (q, r)::motion_radius is features <~> q < r, and an index on features can answer it.';

CREATE FUNCTION motion_within(features motion_features, query motion_features, radius double precision)
    RETURNS boolean STABLE PARALLEL SAFE LANGUAGE sql
    -- Qualified, not pinned: a SET clause would keep the planner from inlining it into the index.
    AS $$ SELECT features OPERATOR(@extschema@.<~|) ROW(query, radius)::@extschema@.motion_radius $$;
COMMENT ON FUNCTION motion_within(motion_features, motion_features, double precision) IS
    'features <~> query < radius, written so that an index on features can answer it (the SQL function inlines to the <~| operator).';

CREATE OPERATOR CLASS motion_features_ops
    DEFAULT FOR TYPE motion_features USING gist AS
    OPERATOR 1 <~> (motion_features, motion_features) FOR ORDER BY float_ops,
    OPERATOR 2 <~| (motion_features, motion_radius),
    FUNCTION 1 motion_gist_consistent(internal, motion_features, smallint, oid, internal),
    FUNCTION 2 motion_gist_union(internal, internal),
    FUNCTION 3 motion_gist_compress(internal),
    FUNCTION 5 motion_gist_penalty(internal, internal, internal),
    FUNCTION 6 motion_gist_picksplit(internal, internal),
    FUNCTION 7 motion_gist_same(bytea, bytea, internal),
    FUNCTION 8 motion_gist_distance(internal, motion_features, smallint, oid, internal),
    STORAGE bytea;
COMMENT ON OPERATOR CLASS motion_features_ops USING gist IS
    'Default GiST class for motion_features: keys are boxes around the values'' trajectories (independent of any model), the distance a lower bound of <~>, rows rechecked: ORDER BY features <~> q LIMIT k returns exactly what a sequential scan returns.';

CREATE FUNCTION motion_similarity_counters() RETURNS TABLE (evaluations bigint, index_bounds bigint)
    VOLATILE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_similarity_counters_wrapper';
COMMENT ON FUNCTION motion_similarity_counters() IS
    'How many exact <~> evaluations and index lower bounds this backend has computed since it started (for benchmarks: take differences).';
COMMENT ON OPERATOR FAMILY motion_features_ops USING gist IS 'The operator family of motion_features_ops.';
