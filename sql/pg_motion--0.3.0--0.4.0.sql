-- pg_motion 0.3.0 -> 0.4.0. Stored values, models and indexes stay as they are. Long takes
-- become searchable: motion_segments cuts a take into windows, motion_segments_trigger keeps a
-- segments table in step with a takes table, motion_search finds the best non-overlapping hits.
-- motion_model_fit reports how well the active model fits a labelled table, and motion_retrain's
-- NOTICE says when to retrain.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.4.0'" to load this file. \quit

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

-- Models.
CREATE FUNCTION motion_model_fit(
    source regclass,
    features_column name,
    label_column name,
    queries integer DEFAULT 200
) RETURNS TABLE (
    model_id integer,
    labelled_rows bigint,
    classes bigint,
    queries_used bigint,
    precision_at_10 double precision,
    same_class_accepted double precision,
    other_class_rejected double precision
) STABLE PARALLEL RESTRICTED LANGUAGE plpgsql SET search_path = pg_catalog, @extschema@, pg_temp
AS $function$
BEGIN
    IF queries IS NULL OR queries NOT BETWEEN 1 AND 100000 THEN
        RAISE EXCEPTION 'motion_model_fit: queries must be from 1 to 100000, not %', coalesce(queries::text, 'NULL')
            USING ERRCODE = 'invalid_parameter_value';
    END IF;
    model_id := (SELECT m.model_id FROM motion.models m WHERE m.is_active);
    EXECUTE format('SELECT count(*), count(DISTINCT %2$I) FROM %3$s WHERE %1$I IS NOT NULL AND %2$I IS NOT NULL',
                   features_column, label_column, source)
        INTO labelled_rows, classes;
    -- The queries: a fixed sample of the labelled rows (by content, so the same rows give the same
    -- figures); each is compared with every other labelled row.
    EXECUTE format($q$
        WITH q AS (
            SELECT ctid AS row_at, %1$I AS f, %2$I::text AS l FROM %3$s
            WHERE %1$I IS NOT NULL AND %2$I IS NOT NULL
            ORDER BY md5(@extschema@.motion_features_send(%1$I)), ctid LIMIT $1)
        SELECT count(*), avg(top.share),
               sum(pairs.same_accepted)::float8 / nullif(sum(pairs.same), 0),
               sum(pairs.other_rejected)::float8 / nullif(sum(pairs.other), 0)
        FROM q,
        LATERAL (SELECT avg((x.l = q.l)::int) AS share FROM (
            SELECT s.%2$I::text AS l FROM %3$s s
            WHERE s.ctid <> q.row_at AND s.%1$I IS NOT NULL AND s.%2$I IS NOT NULL
            ORDER BY s.%1$I OPERATOR(@extschema@.<~>) q.f LIMIT 10) x) top,
        LATERAL (SELECT
            count(*) FILTER (WHERE same) AS same,
            count(*) FILTER (WHERE same AND d < 1) AS same_accepted,
            count(*) FILTER (WHERE NOT same) AS other,
            count(*) FILTER (WHERE NOT same AND d >= 1) AS other_rejected
          FROM (SELECT s.%2$I::text = q.l AS same, s.%1$I OPERATOR(@extschema@.<~>) q.f AS d FROM %3$s s
                WHERE s.ctid <> q.row_at AND s.%1$I IS NOT NULL AND s.%2$I IS NOT NULL) y) pairs
        $q$, features_column, label_column, source)
        INTO queries_used, precision_at_10, same_class_accepted, other_class_rejected USING queries;
    RETURN NEXT;
END
$function$;
COMMENT ON FUNCTION motion_model_fit(regclass, name, name, integer) IS
    'How well the active model fits a table''s labelled rows: for a fixed sample of up to queries rows (default 200), the share of its 10 nearest other rows under <~> that have its label (precision_at_10), and over its pairs with every other labelled row the share of same-label pairs the tree accepts (score below 1) and of other-label pairs it rejects. Costs queries x rows comparisons. Compare the figures before and after CALL motion_retrain(..., activate => false) and motion.activate_model.';

CREATE OR REPLACE PROCEDURE motion_retrain(
    source regclass,
    features_column name,
    label_column name,
    r integer DEFAULT NULL,
    pairs integer DEFAULT NULL,
    min_leaf integer DEFAULT NULL,
    max_depth integer DEFAULT NULL,
    accept_share double precision DEFAULT NULL,
    threshold_slack double precision DEFAULT NULL,
    seed bigint DEFAULT NULL,
    activate boolean DEFAULT true
) LANGUAGE plpgsql SET search_path = pg_catalog, @extschema@, pg_temp AS $$
DECLARE
    started timestamptz := clock_timestamp();
    feature_type regtype;
    base_type regtype;
    total bigint;
    null_labels bigint;
    null_features bigint;
    feats motion_features[];
    labels text[];
    tree jsonb;
    new_id integer;
BEGIN
    IF source IS NULL OR features_column IS NULL OR label_column IS NULL THEN
        RAISE EXCEPTION 'motion_retrain: source, features_column and label_column must not be NULL'
            USING ERRCODE = '22004';
    END IF;
    SELECT a.atttypid::regtype INTO feature_type FROM pg_attribute a
    WHERE a.attrelid = source AND a.attname = features_column AND a.attnum > 0 AND NOT a.attisdropped;
    IF NOT FOUND THEN
        RAISE EXCEPTION 'motion_retrain: % has no column %', source, quote_ident(features_column)
            USING ERRCODE = '42703';
    END IF;
    -- By identity: this extension's type, or a domain over it.
    base_type := feature_type;
    WHILE (SELECT t.typtype FROM pg_type t WHERE t.oid = base_type) = 'd' LOOP
        SELECT t.typbasetype INTO base_type FROM pg_type t WHERE t.oid = base_type;
    END LOOP;
    IF base_type <> '@extschema@.motion_features'::regtype THEN
        RAISE EXCEPTION 'motion_retrain: column % of % is %, not motion_features',
            quote_ident(features_column), source, feature_type USING ERRCODE = '42804';
    END IF;
    PERFORM 1 FROM pg_attribute a
    WHERE a.attrelid = source AND a.attname = label_column AND a.attnum > 0 AND NOT a.attisdropped;
    IF NOT FOUND THEN
        RAISE EXCEPTION 'motion_retrain: % has no column %', source, quote_ident(label_column)
            USING ERRCODE = '42703';
    END IF;
    EXECUTE format('SELECT count(*), count(*) FILTER (WHERE %1$I IS NULL), count(*) FILTER (WHERE %2$I IS NULL) FROM %3$s',
                   label_column, features_column, source)
        INTO total, null_labels, null_features;
    IF null_labels > 0 THEN
        RAISE EXCEPTION 'motion_retrain: % of the % rows of % have a NULL %', null_labels, total, source,
            quote_ident(label_column) USING ERRCODE = '22004',
            HINT = 'Label every row, or train on a view that leaves the unlabelled ones out.';
    END IF;
    IF null_features > 0 THEN
        RAISE EXCEPTION 'motion_retrain: % of the % rows of % have NULL %', null_features, total, source,
            quote_ident(features_column) USING ERRCODE = '22004';
    END IF;
    -- A fixed order (by label, then by content), so the same rows and seed give the same tree
    -- whatever the physical order of the table.
    EXECUTE format('SELECT array_agg(%1$I ORDER BY %2$I::text, md5(motion_features_send(%1$I))),'
                   ' array_agg(%2$I::text ORDER BY %2$I::text, md5(motion_features_send(%1$I))) FROM %3$s',
                   features_column, label_column, source)
        INTO feats, labels;
    tree := motion.train_model(coalesce(feats, '{}'), coalesce(labels, '{}'), r, pairs, min_leaf,
                                  max_depth, accept_share, threshold_slack, seed);
    -- The parameters as training used them, defaults filled in.
    new_id := motion.store_model(tree, format('%s (%I, %I)', source, features_column, label_column),
                                    tree->'params', activate);
    RAISE NOTICE 'motion_retrain: model % from % motions in % classes: held-out accuracy %, % leaves (% nodes), joint order %, % s',
        new_id, tree->>'motions', tree->>'classes',
        round((tree->>'held_out_accuracy')::numeric, 3), tree->>'tree_leaves', tree->>'tree_nodes',
        array_to_string(ARRAY(SELECT jsonb_array_elements_text(tree->'joint_order')), ' > '),
        round(extract(epoch FROM clock_timestamp() - started)::numeric, 2)
        USING HINT = 'Retrain when the library gains performers, rigs, frame rates or classes the model was not trained on; motion_model_fit tells how well the active model fits a labelled table.';
END
$$;
