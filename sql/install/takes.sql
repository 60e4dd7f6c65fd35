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

CREATE FUNCTION motion_search_runs(
    segments regclass,
    query motion_features,
    k integer DEFAULT 10,
    hits integer DEFAULT NULL,
    takes bigint[] DEFAULT NULL,
    length_ratio double precision DEFAULT 2,
    gap_ratio double precision DEFAULT 1
) RETURNS TABLE (take_id bigint, start_frame integer, end_frame integer, repetitions integer,
                 score double precision)
    STABLE PARALLEL RESTRICTED LANGUAGE plpgsql ROWS 10 SET search_path = pg_catalog, pg_temp AS $$
BEGIN
    IF k IS NULL OR k < 1 OR k > 10000 THEN
        RAISE EXCEPTION 'k must be from 1 to 10000, not %', coalesce(k::text, 'NULL')
            USING ERRCODE = '22023';
    END IF;
    IF hits IS NOT NULL AND (hits < k OR hits > 10000) THEN
        RAISE EXCEPTION 'hits must be from k (%) to 10000, not %', k, hits USING ERRCODE = '22023';
    END IF;
    IF gap_ratio IS NULL OR NOT (gap_ratio >= 0 AND gap_ratio <= 100) THEN
        RAISE EXCEPTION 'gap_ratio must be from 0 to 100, not %', coalesce(gap_ratio::text, 'NULL')
            USING ERRCODE = '22023';
    END IF;
    -- The best hits, each take's in order of their start; a hit starts a new run when the gap
    -- from the end of the hit before it is more than gap_ratio times the shorter of the two.
    RETURN QUERY
    WITH h AS (
        SELECT s.take_id, s.start_frame, s.end_frame, s.score,
               lag(s.end_frame) OVER w AS previous_end,
               lag(s.end_frame - s.start_frame) OVER w AS previous_length
        -- Three hits a run and gaps up to the shorter hit's length: the most runs counted exactly
        -- on HDM05 takes of repetitions (bench/results/takes_runs_tuning.md).
        FROM @extschema@.motion_search(segments, query, coalesce(hits, least(3 * k, 10000)),
                                       takes, length_ratio) s
        WINDOW w AS (PARTITION BY s.take_id ORDER BY s.start_frame)
    ), numbered AS (
        SELECT h.*, sum(CASE WHEN h.previous_end IS NULL
                              OR h.start_frame - h.previous_end
                                 > gap_ratio * least(h.previous_length, h.end_frame - h.start_frame)
                             THEN 1 ELSE 0 END)
                        OVER (PARTITION BY h.take_id ORDER BY h.start_frame) AS run
        FROM h
    )
    SELECT n.take_id, min(n.start_frame), max(n.end_frame), count(*)::integer, min(n.score)
    FROM numbered n
    GROUP BY n.take_id, n.run
    ORDER BY min(n.score), n.take_id, min(n.start_frame)
    LIMIT k;
END
$$;
COMMENT ON FUNCTION motion_search_runs(regclass, motion_features, integer, integer, bigint[], double precision, double precision) IS
    'The k best runs of repetitions of a query clip in a segments table: the best hits of motion_search (hits of them, default 3 k; takes and length_ratio as there), each take''s in order of their start, joined into one run while each starts at most gap_ratio (default 1) times the shorter of it and the hit before it after that hit ends. A run spans its first hit''s start to its last hit''s end, counts its hits as repetitions and scores as its best hit (lower is more similar); runs come best first. A hit of a run of one is motion_search''s hit.';
