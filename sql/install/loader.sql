-- The bulk loader's insert (python/pg_motion/loader.py): a batch of mocap files, sent once, parsed
-- in the server and inserted into the caller's table, whose trigger computes the features. When
-- the batch's insert fails, its files are inserted one by one from the same arguments (nothing is
-- sent again), so the good files load and each broken one is named with its error
-- (src/postgres/loader.rs).

CREATE FUNCTION motion.load_files(
    target regclass,
    names text[],
    labels text[],
    metas text[],
    shas text[],
    kinds text[],
    bodies text[],
    skeletons text[],
    source_fps real[],
    target_fps real DEFAULT NULL
) RETURNS jsonb
    VOLATILE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_load_files_wrapper';
COMMENT ON FUNCTION motion.load_files(regclass, text[], text[], text[], text[], text[], text[], text[], real[], real) IS
    'The bulk loader''s insert: the files of a batch (names, labels, meta as JSON text, content hashes, kinds ''bvh'', ''amc'', ''fbx'' or ''gltf'', their text, base64 for the binary FBX and glTF, ASF skeletons, AMC frame rates) parsed and inserted into target (columns name, label, meta, source_sha256, fps, joints; a file whose hash is there already is skipped), resampled to target_fps if given, with the caller''s rights. When the batch fails, its files are inserted one by one. Returns {"loaded": n, "failed": [[file, sqlstate, message], ...]}, files counted from 1.';
