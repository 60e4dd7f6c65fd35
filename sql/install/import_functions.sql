-- Importing mocap files, resampling, and variations of clips.

CREATE TYPE motion_clip AS (fps real, joints real[]);
COMMENT ON TYPE motion_clip IS
    'An imported clip: frame rate and world positions of the 17 canonical joints, real[frames][17][3], Y up.';

CREATE FUNCTION motion_joints_from_bvh(bvh text, joint_map jsonb DEFAULT NULL) RETURNS motion_clip
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_joints_from_bvh_wrapper';
COMMENT ON FUNCTION motion_joints_from_bvh(text, jsonb) IS
    'World positions of the 17 canonical joints from a BVH file, by forward kinematics (any channel order, in the file''s units). Bandai Namco, Mixamo-style and CMU joint names map by themselves, as do the rigs of motion_rig_presets(); joint_map {"canonical": "rig joint"} maps any other rig. NULL bvh gives NULL.';

CREATE FUNCTION motion_joints_from_amc(asf text, amc text, fps real DEFAULT 120, joint_map jsonb DEFAULT NULL)
    RETURNS motion_clip
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_joints_from_amc_wrapper';
COMMENT ON FUNCTION motion_joints_from_amc(text, text, real, jsonb) IS
    'World positions (metres) of the 17 canonical joints from an ASF skeleton and AMC motion (HDM05 and CMU conventions). AMC does not record its frame rate: fps gives it (HDM05 and CMU: 120). joint_map {"canonical": "bone"} names the bone that starts at a canonical joint.';

CREATE FUNCTION motion_joints_from_fbx(data bytea, joint_map jsonb DEFAULT NULL, animation text DEFAULT NULL)
    RETURNS motion_clip
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_joints_from_fbx_wrapper';
COMMENT ON FUNCTION motion_joints_from_fbx(bytea, jsonb, text) IS
    'World positions (metres, Y up) of the 17 canonical joints from an FBX file (binary or ASCII), at the file''s frame rate: the take named by animation, or the file''s current one (motion_file_animations lists them). The rig is recognised by its joint names (motion_rig_presets()); joint_map {"canonical": "node"} maps any other. NULL data gives NULL.';

CREATE FUNCTION motion_joints_from_gltf(data bytea, joint_map jsonb DEFAULT NULL, animation text DEFAULT NULL,
                                        fps double precision DEFAULT NULL)
    RETURNS motion_clip
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_joints_from_gltf_wrapper';
COMMENT ON FUNCTION motion_joints_from_gltf(bytea, jsonb, text, double precision) IS
    'World positions (metres, Y up) of the 17 canonical joints from a glTF 2.0 file (.glb, or .gltf with embedded buffers): the animation named by animation, or the first, sampled at fps (by default the rate of its keyframes). The rig is recognised by its node names (motion_rig_presets()); joint_map {"canonical": "node"} maps any other. NULL data gives NULL.';

CREATE FUNCTION motion_file_animations(data bytea)
    RETURNS TABLE (animation text, start_seconds double precision, end_seconds double precision)
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_file_animations_wrapper';
COMMENT ON FUNCTION motion_file_animations(bytea) IS
    'The animations an FBX file (its takes) or a glTF file holds, by the name motion_joints_from_fbx and motion_joints_from_gltf take, with the seconds each spans.';

CREATE FUNCTION motion_rig_presets()
    RETURNS TABLE (preset text, description text, joint text, names text[])
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_rig_presets_wrapper';
COMMENT ON FUNCTION motion_rig_presets() IS
    'The humanoid rigs the importers recognise by their joint names, one row for each preset and canonical joint, with the names tried for it in order (case-insensitive, after any namespace such as Character1:). The FBX and glTF importers try the presets in the order listed; the BVH importer tries bvh first.';

-- The frame rate as client libraries send it (double precision, numeric or integer); it has no
-- default here, so that a call without one is not ambiguous.
CREATE FUNCTION motion_joints_from_amc(asf text, amc text, fps double precision, joint_map jsonb DEFAULT NULL)
    RETURNS motion_clip
    IMMUTABLE PARALLEL SAFE LANGUAGE sql
    RETURN @extschema@.motion_joints_from_amc(asf, amc, fps::pg_catalog.float4, joint_map);
COMMENT ON FUNCTION motion_joints_from_amc(text, text, double precision, jsonb) IS
    'motion_joints_from_amc with the frame rate in double precision (or numeric or integer), as client libraries send it.';

CREATE FUNCTION motion_resample(joints real[], from_fps real, to_fps real) RETURNS real[]
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_resample_wrapper';
COMMENT ON FUNCTION motion_resample(real[], real, real) IS
    'A joint array resampled from from_fps to to_fps by linear interpolation, same duration and layout ([frames][17][3] or [frames][51]).';

CREATE FUNCTION motion_resample(joints double precision[], from_fps double precision, to_fps double precision)
    RETURNS real[]
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_resample_double_wrapper';
COMMENT ON FUNCTION motion_resample(double precision[], double precision, double precision) IS
    'motion_resample for double precision (and numeric or integer) arguments, as client libraries send them: converted to real.';

CREATE FUNCTION motion_variation(joints real[], seed bigint, mirror boolean DEFAULT false) RETURNS real[]
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_variation_wrapper';
COMMENT ON FUNCTION motion_variation(real[], bigint, boolean) IS
    'A documented variation of a clip, label kept: a smooth time warp (the middle moves by up to a tenth of the clip), noise of 1% of the body scale, and a left/right mirror if asked. The same seed gives the same variation. For growing test and benchmark libraries.';

CREATE FUNCTION motion_variation(joints double precision[], seed bigint, mirror boolean DEFAULT false)
    RETURNS real[]
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_variation_double_wrapper';
COMMENT ON FUNCTION motion_variation(double precision[], bigint, boolean) IS
    'motion_variation for a double precision (or numeric or integer) joint array, as client libraries send it: converted to real.';
