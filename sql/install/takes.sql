-- Long takes: a take's searchable pieces (motion_segments), the trigger that keeps a segments
-- table in step with a takes table, and the search over every take (motion_search).

-- The ladder's parameters default to NULL, which takes the extension's default (0.71 s to 8 s in
-- steps of sqrt 2, a third of a window apart: kept in one place, WindowParams in
-- src/method/segments.rs).
CREATE FUNCTION motion_segments(
    joints real[],
    fps real,
    shortest_seconds real DEFAULT NULL,
    longest_seconds real DEFAULT NULL,
    step real DEFAULT NULL,
    hop real DEFAULT NULL
) RETURNS TABLE (start_frame integer, end_frame integer, features motion_features)
    IMMUTABLE PARALLEL SAFE LANGUAGE c ROWS 500
    AS 'MODULE_PATHNAME', 'motion_segments_wrapper';
COMMENT ON FUNCTION motion_segments(real[], real, real, real, real, real) IS
    'The searchable pieces of a take (world joint positions as for motion_features, up to 1,000,000 frames): overlapping windows whose durations climb from shortest_seconds (default 0.71) by step (default sqrt 2) up to longest_seconds (default 8), each duration''s windows hop (default 1/3) of its duration apart and the last one ending at the take''s end. Frames count from 0, start_frame included, end_frame excluded; a take shorter than every window gives itself. Each window''s features are those of motion_features on its frames, except that the body scale is the take''s and the speed of its first and last two frames sees the frames beyond. NULL joints or fps give no rows.';

CREATE FUNCTION motion_segments(
    joints double precision[],
    fps double precision,
    shortest_seconds double precision DEFAULT NULL,
    longest_seconds double precision DEFAULT NULL,
    step double precision DEFAULT NULL,
    hop double precision DEFAULT NULL
) RETURNS TABLE (start_frame integer, end_frame integer, features motion_features)
    IMMUTABLE PARALLEL SAFE LANGUAGE c ROWS 500
    AS 'MODULE_PATHNAME', 'motion_segments_double_wrapper';
COMMENT ON FUNCTION motion_segments(double precision[], double precision, double precision, double precision, double precision, double precision) IS
    'motion_segments for double precision (and numeric or integer) arguments, as client libraries send them: converted to real as the cast converts them (out of range: 22003).';

-- The trigger and the search are C functions: they compare a take's old and new joints without
-- reading them when the stored value is the same, and keep their hits in a map (src/postgres/).
CREATE FUNCTION motion_segments_trigger() RETURNS trigger
    LANGUAGE c AS 'MODULE_PATHNAME', 'motion_segments_trigger_wrapper';
COMMENT ON FUNCTION motion_segments_trigger() IS
    'AFTER INSERT OR UPDATE OR DELETE ... FOR EACH ROW EXECUTE FUNCTION motion_segments_trigger(''segments table'', ''take id column'', ''joints column'', ''fps column'' [, shortest_seconds, longest_seconds, step, hop]) (an unqualified segments table is in the takes table''s schema): keeps a segments table (take_id, start_frame, end_frame, features) in step with a takes table: a new take is cut by motion_segments, a changed take is cut anew, a deleted one loses its segments. Bad input rejects the take.';

CREATE FUNCTION motion_search(
    segments regclass,
    query motion_features,
    k integer DEFAULT 10,
    takes bigint[] DEFAULT NULL,
    length_ratio double precision DEFAULT 2
) RETURNS TABLE (take_id bigint, start_frame integer, end_frame integer, score double precision)
    STABLE PARALLEL RESTRICTED LANGUAGE c ROWS 10
    AS 'MODULE_PATHNAME', 'motion_search_wrapper';
COMMENT ON FUNCTION motion_search(regclass, motion_features, integer, bigint[], double precision) IS
    'The k best non-overlapping hits of a query clip in a segments table (take_id, start_frame, end_frame, features; see motion_segments_trigger): its windows that last from 1/length_ratio to length_ratio times the query''s duration (in seconds, so frame rates may differ) are read in order of features <~> query, through its GiST index, and each window that clashes no better hit of its take is a hit, scored by its <~> score (lower is more similar). takes limits the search to those take ids. No window of a fitting duration gives no rows and a NOTICE.';
