-- pg_motion 0.7.0 -> 0.8.0: FBX and glTF import, rig presets, and the bulk loader reading both. Stored values, models and
-- indexes stay as they are.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.8.0'" to load this file. \quit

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

COMMENT ON FUNCTION motion_joints_from_bvh(text, jsonb) IS
    'World positions of the 17 canonical joints from a BVH file, by forward kinematics (any channel order, in the file''s units). Bandai Namco, Mixamo-style and CMU joint names map by themselves, as do the rigs of motion_rig_presets(); joint_map {"canonical": "rig joint"} maps any other rig. NULL bvh gives NULL.';

COMMENT ON FUNCTION motion.load_files(regclass, text[], text[], text[], text[], text[], text[], text[], real[], real) IS
    'The bulk loader''s insert: the files of a batch (names, labels, meta as JSON text, content hashes, kinds ''bvh'', ''amc'', ''fbx'' or ''gltf'', their text, base64 for the binary FBX and glTF, ASF skeletons, AMC frame rates) parsed and inserted into target (columns name, label, meta, source_sha256, fps, joints; a file whose hash is there already is skipped), resampled to target_fps if given, with the caller''s rights. When the batch fails, its files are inserted one by one. Returns {"loaded": n, "failed": [[file, sqlstate, message], ...]}, files counted from 1.';
