-- Computing features from joint arrays, and looking inside a motion_features value.

-- The parameters default to NULL, which takes the extension's default (1, 0.03, 1: kept in one
-- place, FeatureParams in src/method/value/params.rs, which the ingest trigger uses too).
CREATE FUNCTION motion_features(
    joints real[],
    fps real,
    lambda_scale real DEFAULT NULL,
    noise_epsilon real DEFAULT NULL,
    speed_threshold_scale real DEFAULT NULL
) RETURNS motion_features
    IMMUTABLE PARALLEL SAFE LANGUAGE c
    AS 'MODULE_PATHNAME', 'motion_features_from_joints_wrapper';
COMMENT ON FUNCTION motion_features(real[], real, real, real, real) IS
    'Features of a clip from world joint positions, real[frames][17][3] or real[frames][51] in motion_joint_names() order, Y up (NULL joints or fps give NULL); with NaN for every joint but the head and wrists (the floor at height 0), a query of three tracked points. lambda_scale (default 1) multiplies every far-rule threshold, noise_epsilon (default 0.03) is the noise-run share (0 turns noise removal off), speed_threshold_scale (default 1) multiplies every speed threshold; NULL takes the default.';

-- The same for double precision, numeric and integer arguments, which is what client libraries
-- send (a Python float is double precision): converted to real, the precision features use, as
-- the cast converts them, checking for interrupts as it goes (a C function rather than a cast in
-- SQL, which cannot be cancelled while it converts a long array).
CREATE FUNCTION motion_features(
    joints double precision[],
    fps double precision,
    lambda_scale double precision DEFAULT NULL,
    noise_epsilon double precision DEFAULT NULL,
    speed_threshold_scale double precision DEFAULT NULL
) RETURNS motion_features
    IMMUTABLE PARALLEL SAFE LANGUAGE c
    AS 'MODULE_PATHNAME', 'motion_features_from_double_joints_wrapper';
COMMENT ON FUNCTION motion_features(double precision[], double precision, double precision, double precision, double precision) IS
    'motion_features for double precision (and numeric or integer) arguments, as client libraries send them: converted to real (a value beyond real''s range is an error, 22003).';

CREATE FUNCTION motion_joint_names() RETURNS text[]
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_joint_names_wrapper';
COMMENT ON FUNCTION motion_joint_names() IS 'The 17 canonical joints in the order joint arrays use.';

CREATE FUNCTION motion_joint_parents() RETURNS text[]
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_joint_parents_wrapper';
COMMENT ON FUNCTION motion_joint_parents() IS 'The joint each canonical joint hangs from (the bones a picture draws), in motion_joint_names() order; NULL for the root.';

CREATE FUNCTION motion_frame_count(motion_features) RETURNS integer
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_frame_count_wrapper';
COMMENT ON FUNCTION motion_frame_count(motion_features) IS 'Number of frames of the clip.';

CREATE FUNCTION motion_fps(motion_features) RETURNS real
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_fps_wrapper';
COMMENT ON FUNCTION motion_fps(motion_features) IS 'Frame rate of the clip, frames per second.';

CREATE FUNCTION motion_body_scale(motion_features) RETURNS real
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_body_scale_wrapper';
COMMENT ON FUNCTION motion_body_scale(motion_features) IS 'Body scale of the clip (mean leg length), in the units of the joint positions.';

CREATE FUNCTION motion_codes(features motion_features, joint text) RETURNS integer[]
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_codes_wrapper';
COMMENT ON FUNCTION motion_codes(motion_features, text) IS
    'Space code (0..31 = 16*front + 8*left + 4*high + 2*far + fast) of the joint in every frame.';

CREATE FUNCTION motion_runs(features motion_features, joint text)
    RETURNS TABLE (space integer, frames integer, is_noise boolean)
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_runs_wrapper';
COMMENT ON FUNCTION motion_runs(motion_features, text) IS
    'Runs of the joint''s code sequence in order: space, length in frames, and whether the run is a noise space (shorter than the noise bound).';

CREATE FUNCTION motion_speed(features motion_features, joint text) RETURNS double precision
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_speed_wrapper';
COMMENT ON FUNCTION motion_speed(motion_features, text) IS
    'Space transformation speed of the joint: transitions between spaces per second, noise removed.';

CREATE FUNCTION motion_overall_speed(features motion_features) RETURNS double precision
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_overall_speed_wrapper';
COMMENT ON FUNCTION motion_overall_speed(motion_features) IS
    'The motion''s overall speed: mean space transformation speed of the 16 coded joints.';

CREATE FUNCTION motion_noise_fraction(features motion_features, joint text) RETURNS double precision
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_noise_fraction_wrapper';
COMMENT ON FUNCTION motion_noise_fraction(motion_features, text) IS
    'Share of the clip''s frames the joint spent in noise spaces.';

CREATE FUNCTION motion_limits() RETURNS TABLE (name text, value bigint, description text)
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_limits_wrapper';
COMMENT ON FUNCTION motion_limits() IS
    'Every limit pg_motion enforces (frames, segments, frame rate, rig and file sizes, training pairs, search hits): its name, value and what it bounds. Going over one is an error, 54000 for sizes, 22023 for parameters.';
