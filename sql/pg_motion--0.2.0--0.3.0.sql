-- pg_motion 0.2.0 -> 0.3.0. Stored values and models stay as they are (the stored format did not
-- change). The GiST index's keys change: a leaf keeps its value's trajectory, in a key type of
-- its own that Postgres never compresses. Every index of the operator class is rebuilt in place,
-- under its own name, definition, tablespace and comment, in this update's transaction (it holds
-- each table's lock while its index builds). The functions that take numbers from clients gain
-- double precision forms, and the work counters are renamed after what they count.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.3.0'" to load this file. \quit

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

DO $$
DECLARE
    saved jsonb;
    ix record;
    tablespace_setting text := current_setting('default_tablespace');
BEGIN
    SELECT coalesce(jsonb_agg(jsonb_build_object(
               'definition', pg_get_indexdef(i.indexrelid),
               'tablespace', coalesce(t.spcname, ''),
               'comment', obj_description(i.indexrelid, 'pg_class'),
               'name', c.oid::regclass::text)), '[]')
      INTO saved
      FROM pg_index i
      JOIN pg_class c ON c.oid = i.indexrelid
      LEFT JOIN pg_tablespace t ON t.oid = c.reltablespace
     WHERE NOT c.relispartition
       AND EXISTS (SELECT 1 FROM unnest(i.indclass::oid[]) k JOIN pg_opclass o ON o.oid = k
                    WHERE o.opcname = 'motion_features_ops'
                      AND o.opcnamespace = '@extschema@'::regnamespace);
    -- The family, its class and their indexes go; the support functions whose types change with it.
    DROP OPERATOR FAMILY @extschema@.motion_features_ops USING gist CASCADE;
    DROP FUNCTION @extschema@.motion_gist_union(internal, internal);
    DROP FUNCTION @extschema@.motion_gist_same(bytea, bytea, internal);
    CREATE FUNCTION motion_gist_union(internal, internal) RETURNS motion_index_key
        IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_union_wrapper';

    CREATE FUNCTION motion_gist_same(motion_index_key, motion_index_key, internal) RETURNS internal
        IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_gist_same_wrapper';

    CREATE OPERATOR CLASS motion_features_ops
        DEFAULT FOR TYPE motion_features USING gist AS
        OPERATOR 1 <~> (motion_features, motion_features) FOR ORDER BY float_ops,
        OPERATOR 2 <~| (motion_features, motion_radius),
        FUNCTION 1 motion_gist_consistent(internal, motion_features, smallint, oid, internal),
        FUNCTION 2 motion_gist_union(internal, internal),
        FUNCTION 3 motion_gist_compress(internal),
        FUNCTION 5 motion_gist_penalty(internal, internal, internal),
        FUNCTION 6 motion_gist_picksplit(internal, internal),
        FUNCTION 7 motion_gist_same(motion_index_key, motion_index_key, internal),
        FUNCTION 8 motion_gist_distance(internal, motion_features, smallint, oid, internal),
        STORAGE motion_index_key;

    FOR ix IN SELECT * FROM jsonb_to_recordset(saved)
                  AS x(definition text, tablespace text, comment text, name text) LOOP
        PERFORM set_config('default_tablespace', ix.tablespace, true);
        EXECUTE ix.definition;
        IF ix.comment IS NOT NULL THEN
            EXECUTE format('COMMENT ON INDEX %s IS %L', ix.name, ix.comment);
        END IF;
    END LOOP;
    PERFORM set_config('default_tablespace', tablespace_setting, true);
END
$$;

COMMENT ON FUNCTION motion_gist_compress(internal) IS 'GiST support: a motion_features value to its leaf key, its trajectory.';
COMMENT ON FUNCTION motion_gist_union(internal, internal) IS 'GiST support: the box covering a set of keys.';
COMMENT ON FUNCTION motion_gist_same(motion_index_key, motion_index_key, internal) IS 'GiST support: key equality.';
COMMENT ON OPERATOR CLASS motion_features_ops USING gist IS
    'Default GiST class for motion_features: leaf keys are the values'' trajectories, inner keys boxes around them (independent of any model), the distance a lower bound of <~>, rows rechecked: ORDER BY features <~> q LIMIT k returns exactly what a sequential scan returns.';

COMMENT ON OPERATOR FAMILY motion_features_ops USING gist IS 'The operator family of motion_features_ops.';

-- The counters name what they count, and run in the backend whose work they report.
DROP FUNCTION motion_similarity_counters();
CREATE FUNCTION motion_similarity_counters() RETURNS TABLE (evaluations bigint, index_entries bigint)
    VOLATILE PARALLEL RESTRICTED LANGUAGE c AS 'MODULE_PATHNAME', 'motion_similarity_counters_wrapper';
COMMENT ON FUNCTION motion_similarity_counters() IS
    'The work this backend has done since it started: exact <~> evaluations (the tree walked for a pair) and index entries whose lower bound it computed. Take the difference around a query to see its work; parallel workers count in their own backends.';

-- The functions that take numbers from clients accept double precision (and numeric and integer)
-- too, as client libraries send them.
CREATE FUNCTION motion_features(
    joints double precision[],
    fps double precision,
    lambda_scale double precision DEFAULT NULL,
    noise_epsilon double precision DEFAULT NULL,
    speed_threshold_scale double precision DEFAULT NULL
) RETURNS motion_features
    IMMUTABLE PARALLEL SAFE LANGUAGE sql
    RETURN @extschema@.motion_features(joints::pg_catalog.float4[], fps::pg_catalog.float4,
        lambda_scale::pg_catalog.float4, noise_epsilon::pg_catalog.float4,
        speed_threshold_scale::pg_catalog.float4);
COMMENT ON FUNCTION motion_features(double precision[], double precision, double precision, double precision, double precision) IS
    'motion_features for double precision (and numeric or integer) arguments, as client libraries send them: converted to real (a value beyond real''s range is an error, 22003).';

CREATE FUNCTION motion_joints_from_amc(asf text, amc text, fps double precision, joint_map jsonb DEFAULT NULL)
    RETURNS motion_clip
    IMMUTABLE PARALLEL SAFE LANGUAGE sql
    RETURN @extschema@.motion_joints_from_amc(asf, amc, fps::pg_catalog.float4, joint_map);
COMMENT ON FUNCTION motion_joints_from_amc(text, text, double precision, jsonb) IS
    'motion_joints_from_amc with the frame rate in double precision (or numeric or integer), as client libraries send it.';

CREATE FUNCTION motion_resample(joints double precision[], from_fps double precision, to_fps double precision)
    RETURNS real[]
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE sql
    RETURN @extschema@.motion_resample(joints::pg_catalog.float4[], from_fps::pg_catalog.float4,
        to_fps::pg_catalog.float4);
COMMENT ON FUNCTION motion_resample(double precision[], double precision, double precision) IS
    'motion_resample for double precision (and numeric or integer) arguments, as client libraries send them: converted to real.';

CREATE FUNCTION motion_variation(joints double precision[], seed bigint, mirror boolean DEFAULT false)
    RETURNS real[]
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE sql
    RETURN @extschema@.motion_variation(joints::pg_catalog.float4[], seed, mirror);
COMMENT ON FUNCTION motion_variation(double precision[], bigint, boolean) IS
    'motion_variation for a double precision (or numeric or integer) joint array, as client libraries send it: converted to real.';

-- A radius query is estimated to keep few rows, as geometric containment is, so the planner
-- takes the index for it (the scalar estimator fell back to a third of the table).
ALTER OPERATOR <~| (motion_features, motion_radius) SET (RESTRICT = contsel, JOIN = contjoinsel);
