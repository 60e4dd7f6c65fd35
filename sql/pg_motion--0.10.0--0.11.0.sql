-- pg_motion 0.10.0 -> 0.11.0: motion_search_runs, the runs of repetitions among a query's hits in
-- long takes; the operator ~@ (how long a motion lasts), which the GiST operator family gains, so
-- that motion_search compares no window of another length exactly. Stored values, models and
-- indexes stay as they are (an index answers ~@ at once); windows are cut faster, to the same
-- bytes.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.11.0'" to load this file. \quit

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

ALTER OPERATOR FAMILY motion_features_ops USING gist
    ADD OPERATOR 3 ~@ (motion_features, double precision[]);
COMMENT ON FUNCTION motion_gist_consistent(internal, motion_features, smallint, oid, internal) IS 'GiST support: for <~|, whether an entry''s lower bound is below the radius; for ~@, always (keys hold no duration); rows are rechecked.';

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
    -- The best hits, each take's in order of their start; a hit starts a new run when it or the
    -- hit before it is one the tree rejects (a score from 1), or when the gap from that hit's end
    -- is more than gap_ratio times the shorter of the two.
    RETURN QUERY
    WITH h AS (
        SELECT s.take_id, s.start_frame, s.end_frame, s.score,
               lag(s.end_frame) OVER w AS previous_end,
               lag(s.end_frame - s.start_frame) OVER w AS previous_length,
               lag(s.score) OVER w AS previous_score
        -- Three hits a run and gaps up to the shorter hit's length: the most runs counted exactly
        -- on HDM05 takes of repetitions (bench/results/takes_runs_tuning.md).
        FROM @extschema@.motion_search(segments, query, coalesce(hits, least(3 * k, 10000)),
                                       takes, length_ratio) s
        WINDOW w AS (PARTITION BY s.take_id ORDER BY s.start_frame)
    ), numbered AS (
        SELECT h.*, sum(CASE WHEN h.previous_end IS NULL OR h.score >= 1 OR h.previous_score >= 1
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
    'The k best runs of repetitions of a query clip in a segments table: the best hits of motion_search (hits of them, default 3 k; takes and length_ratio as there), each take''s in order of their start, joined into one run while each is one the tree accepts (a score below 1) and starts at most gap_ratio (default 1) times the shorter of it and the hit before it after that hit ends. A run spans its first hit''s start to its last hit''s end, counts its hits as repetitions and scores as its best hit (lower is more similar); runs come best first. A hit of a run of one is motion_search''s hit.';
