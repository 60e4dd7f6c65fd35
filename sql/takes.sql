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
    IMMUTABLE PARALLEL SAFE LANGUAGE sql ROWS 500
BEGIN ATOMIC
    SELECT s.start_frame, s.end_frame, s.features
    FROM @extschema@.motion_segments(joints::pg_catalog.float4[], fps::pg_catalog.float4,
        shortest_seconds::pg_catalog.float4, longest_seconds::pg_catalog.float4,
        step::pg_catalog.float4, hop::pg_catalog.float4) s;
END;
COMMENT ON FUNCTION motion_segments(double precision[], double precision, double precision, double precision, double precision, double precision) IS
    'motion_segments for double precision (and numeric or integer) arguments, as client libraries send them: converted to real.';

CREATE FUNCTION motion_segments_trigger() RETURNS trigger
    LANGUAGE plpgsql SET search_path = pg_catalog, @extschema@, pg_temp AS $function$
DECLARE
    usage constant text := 'Use it as: CREATE TRIGGER ... AFTER INSERT OR UPDATE OR DELETE ON takes FOR EACH ROW EXECUTE FUNCTION motion_segments_trigger(''segments table'', ''take id column'', ''joints column'', ''fps column'' [, shortest_seconds, longest_seconds, step, hop])';
    segments regclass;
    ladder real[];
    take_id bigint;
    unchanged boolean;
BEGIN
    IF TG_LEVEL <> 'ROW' OR TG_WHEN <> 'AFTER' OR TG_NARGS NOT BETWEEN 4 AND 8 THEN
        RAISE EXCEPTION 'motion_segments_trigger must run AFTER each row, with 4 to 8 arguments'
            USING ERRCODE = 'invalid_parameter_value', HINT = usage;
    END IF;
    -- An unqualified segments table is the one in the takes table's schema.
    segments := CASE WHEN TG_ARGV[0] LIKE '%.%' THEN TG_ARGV[0]
                     ELSE format('%I.%s', TG_TABLE_SCHEMA, TG_ARGV[0]) END::regclass;
    ladder := ARRAY[TG_ARGV[4], TG_ARGV[5], TG_ARGV[6], TG_ARGV[7]]::real[];
    IF TG_OP IN ('UPDATE', 'DELETE') THEN
        IF TG_OP = 'UPDATE' THEN
            EXECUTE format('SELECT ($1).%1$I IS NOT DISTINCT FROM ($2).%1$I AND ($1).%2$I IS NOT DISTINCT FROM ($2).%2$I'
                           ' AND ($1).%3$I IS NOT DISTINCT FROM ($2).%3$I', TG_ARGV[1], TG_ARGV[2], TG_ARGV[3])
                INTO unchanged USING OLD, NEW;
            IF unchanged THEN
                RETURN NULL;
            END IF;
        END IF;
        EXECUTE format('SELECT ($1).%I', TG_ARGV[1]) INTO take_id USING OLD;
        EXECUTE format('DELETE FROM %s WHERE take_id = $1', segments) USING take_id;
    END IF;
    IF TG_OP IN ('INSERT', 'UPDATE') THEN
        EXECUTE format('SELECT ($1).%I', TG_ARGV[1]) INTO take_id USING NEW;
        EXECUTE format('INSERT INTO %s (take_id, start_frame, end_frame, features)'
                       ' SELECT $2, s.start_frame, s.end_frame, s.features'
                       ' FROM @extschema@.motion_segments(($1).%I, ($1).%I, $3[1], $3[2], $3[3], $3[4]) s',
                       segments, TG_ARGV[2], TG_ARGV[3])
            USING NEW, take_id, ladder;
    END IF;
    RETURN NULL;
END
$function$;
COMMENT ON FUNCTION motion_segments_trigger() IS
    'AFTER INSERT OR UPDATE OR DELETE ... FOR EACH ROW EXECUTE FUNCTION motion_segments_trigger(''segments table'', ''take id column'', ''joints column'', ''fps column'' [, shortest_seconds, longest_seconds, step, hop]) (an unqualified segments table is in the takes table''s schema): keeps a segments table (take_id, start_frame, end_frame, features) in step with a takes table: a new take is cut by motion_segments, a changed take is cut anew, a deleted one loses its segments. Bad input rejects the take.';

CREATE FUNCTION motion_search(
    segments regclass,
    query motion_features,
    k integer DEFAULT 10,
    takes bigint[] DEFAULT NULL,
    length_ratio double precision DEFAULT 2
) RETURNS TABLE (take_id bigint, start_frame integer, end_frame integer, score double precision)
    STABLE PARALLEL RESTRICTED LANGUAGE plpgsql ROWS 10
    -- The candidates come in order of score, which only the index gives without scoring every
    -- window; the planner cannot know that most windows near the query pass the length filter
    -- (it guesses 0.5%) and would scan and sort instead: 200,000 evaluations instead of 8,000 on
    -- ten hours of takes (bench/results/takes_scale.md).
    SET search_path = pg_catalog, @extschema@, pg_temp
    SET enable_seqscan = off
    AS $function$
DECLARE
    seconds constant double precision :=
        @extschema@.motion_frame_count(query)::double precision / @extschema@.motion_fps(query);
    -- Candidates read before the first check for k hits: at the default ladder some 30 windows
    -- of fitting durations overlap one occurrence.
    candidates bigint := greatest(32 * k, 256);
    n_read bigint;
    clashes boolean;
    hit_take bigint[];
    hit_start integer[];
    hit_end integer[];
    hit_score double precision[];
    r record;
BEGIN
    IF k IS NULL OR k NOT BETWEEN 1 AND 10000 THEN
        RAISE EXCEPTION 'k must be from 1 to 10000, not %', coalesce(k::text, 'NULL')
            USING ERRCODE = 'invalid_parameter_value';
    END IF;
    IF length_ratio IS NULL OR NOT length_ratio BETWEEN 1 AND 100 THEN
        RAISE EXCEPTION 'length_ratio must be from 1 to 100, not %', coalesce(length_ratio::text, 'NULL')
            USING ERRCODE = 'invalid_parameter_value';
    END IF;
    IF query IS NULL THEN
        RETURN;
    END IF;
    -- The windows in order of score, through the index; each one that overlaps no hit so far is
    -- the next hit (the best window of its occurrence). Where the candidates read run out before
    -- k hits, four times as many are read again.
    LOOP
        hit_take := '{}'; hit_start := '{}'; hit_end := '{}'; hit_score := '{}';
        n_read := 0;
        FOR r IN EXECUTE format(
            'SELECT s.take_id::bigint AS take_id, s.start_frame, s.end_frame,'
            '       s.features OPERATOR(@extschema@.<~>) $1 AS score'
            ' FROM %s s'
            ' WHERE ($2 IS NULL OR s.take_id = ANY ($2))'
            '   AND (s.end_frame - s.start_frame) / @extschema@.motion_fps(s.features) BETWEEN $3 AND $4'
            ' ORDER BY s.features OPERATOR(@extschema@.<~>) $1 LIMIT $5', segments)
            USING query, takes, seconds / length_ratio, seconds * length_ratio, candidates
        LOOP
            n_read := n_read + 1;
            clashes := false;
            FOR i IN 1 .. coalesce(array_length(hit_take, 1), 0) LOOP
                IF hit_take[i] = r.take_id AND hit_start[i] < r.end_frame AND r.start_frame < hit_end[i] THEN
                    clashes := true;
                    EXIT;
                END IF;
            END LOOP;
            IF NOT clashes THEN
                hit_take := hit_take || r.take_id;
                hit_start := hit_start || r.start_frame;
                hit_end := hit_end || r.end_frame;
                hit_score := hit_score || r.score;
                EXIT WHEN array_length(hit_take, 1) = k;
            END IF;
        END LOOP;
        EXIT WHEN coalesce(array_length(hit_take, 1), 0) = k OR n_read < candidates;
        candidates := candidates * 4;
    END LOOP;
    IF n_read = 0 THEN
        RAISE NOTICE 'no segment of % lasts from % s to % s (the query''s % s within a factor of %)',
            segments, round((seconds / length_ratio)::numeric, 2), round((seconds * length_ratio)::numeric, 2),
            round(seconds::numeric, 2), length_ratio
            USING HINT = 'Segment the takes with a ladder that covers the query''s duration, or raise length_ratio.';
    END IF;
    RETURN QUERY SELECT * FROM unnest(hit_take, hit_start, hit_end, hit_score);
END
$function$;
COMMENT ON FUNCTION motion_search(regclass, motion_features, integer, bigint[], double precision) IS
    'The k best non-overlapping hits of a query clip in a segments table (take_id, start_frame, end_frame, features; see motion_segments_trigger): its windows that last from 1/length_ratio to length_ratio times the query''s duration (in seconds, so frame rates may differ) are read in order of features <~> query, through its GiST index, and each window that clashes no better hit of its take is a hit, scored by its <~> score (lower is more similar). takes limits the search to those take ids. No window of a fitting duration gives no rows and a NOTICE.';
