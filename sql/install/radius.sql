-- Radius queries: WHERE motion_within(features, q, r), the rows with features <~> q < r, which a
-- GiST index on features answers through the operator <~| (strategy 2 of motion_features_ops).

CREATE TYPE motion_radius AS (query motion_features, radius double precision);
COMMENT ON TYPE motion_radius IS 'A query motion and a radius, for features <~| (q, r)::motion_radius: the rows with features <~> q < r.';

CREATE FUNCTION motion_within_radius(features motion_features, query motion_radius) RETURNS boolean
    STABLE STRICT PARALLEL SAFE COST 150 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_within_radius_wrapper';
COMMENT ON FUNCTION motion_within_radius(motion_features, motion_radius) IS
    'True when features <~> query.query < query.radius (the function behind <~|).';

CREATE OPERATOR <~| (
    LEFTARG = motion_features, RIGHTARG = motion_radius, FUNCTION = motion_within_radius,
    RESTRICT = contsel, JOIN = contjoinsel
);
COMMENT ON OPERATOR <~| (motion_features, motion_radius) IS
    'Within a radius: features <~| (q, r)::motion_radius is features <~> q < r, and an index on features can answer it.';

CREATE FUNCTION motion_within(features motion_features, query motion_features, radius double precision)
    RETURNS boolean STABLE PARALLEL SAFE LANGUAGE sql
    -- Qualified, not pinned: a SET clause would keep the planner from inlining it into the index.
    AS $$ SELECT features OPERATOR(@extschema@.<~|) ROW(query, radius)::@extschema@.motion_radius $$;
COMMENT ON FUNCTION motion_within(motion_features, motion_features, double precision) IS
    'features <~> query < radius, written so that an index on features can answer it (the SQL function inlines to the <~| operator).';
