-- pg_motion 0.12.0 -> 0.13.0: a pair the tree rejects is scored by its trajectory distance too,
-- raised by how sure its leaf is, instead of after every pair the tree accepts; motion_similar
-- tells the tree's decision, which a score below 1 no longer does. motion_model_fit counts the
-- tree's decisions with it, and motion_search_runs joins hits by their gaps alone. The default
-- model's coordinate weights are learnt under the whole body's cap. Stored values, trained models
-- and indexes stay as they are: an index built before answers exactly under the new scores.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.13.0'" to load this file. \quit

CREATE FUNCTION motion_similar(a motion_features, b motion_features) RETURNS boolean
    STABLE STRICT PARALLEL SAFE COST 50 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_similar_wrapper';
COMMENT ON FUNCTION motion_similar(motion_features, motion_features) IS
    'Whether the tree of the model a <~> b compares with calls the pair similar (the leaf it reaches accepts): the tree''s decision alone, from the joints on its path, without the trajectory distance the score pays for. A pair it rejects still has a score, raised by how sure the leaf is.';

COMMENT ON FUNCTION motion_similarity(motion_features, motion_features) IS
    'The cascaded comparison behind <~>: walks the active model''s tree comparing only the joints on the path; every pair scores its trajectory DTW T as T/(1+T) in [0,1), a pair the tree rejects a little more, the surer its leaf (docs/method.md; motion_similar tells which). Lower = more similar.';
COMMENT ON FUNCTION motion_explain(motion_features, motion_features) IS
    'Why a <~> b is what it is: every node visited (joint, distance, threshold, branch), the leaf, the trajectory distance, the score, and the joints never compared.';

CREATE OR REPLACE FUNCTION motion_model_fit(
    source regclass,
    features_column name,
    label_column name,
    queries integer DEFAULT 200,
    part text DEFAULT NULL
) RETURNS TABLE (
    model_id integer,
    labelled_rows bigint,
    classes bigint,
    queries_used bigint,
    precision_at_10 double precision,
    same_class_accepted double precision,
    other_class_rejected double precision
) STABLE PARALLEL RESTRICTED LANGUAGE plpgsql SET search_path = pg_catalog, pg_temp
AS $function$
DECLARE
    query record;
    nearest_labels text[];
    nearest_digests text[];
    kept integer;
    hits integer;
    skipped boolean;
    shares float8 := 0;
    scored integer := 0;
    same bigint := 0;
    same_accepted bigint := 0;
    other bigint := 0;
    other_rejected bigint := 0;
    counts bigint[];
BEGIN
    IF queries IS NULL OR queries NOT BETWEEN 1 AND 100000 THEN
        RAISE EXCEPTION 'motion_model_fit: queries must be from 1 to 100000, not %', coalesce(queries::text, 'NULL')
            USING ERRCODE = 'invalid_parameter_value';
    END IF;
    part := motion.part_name(part);
    model_id := (SELECT m.model_id FROM motion.models m WHERE m.is_active AND m.part IS NOT DISTINCT FROM motion_model_fit.part);
    EXECUTE format('SELECT count(*), count(DISTINCT %2$I) FROM %3$s WHERE %1$I IS NOT NULL AND %2$I IS NOT NULL',
                   features_column, label_column, source)
        INTO labelled_rows, classes;
    queries_used := 0;
    -- The queries: a fixed sample of the labelled rows (by content, so the same rows give the same
    -- figures), each compared with every other labelled row. One query at a time, each a plain
    -- scan with the query as a parameter, so that a Citus table answers it on its shards. The
    -- query's own row is among its nearest and among its pairs: one copy of it is left out of each.
    FOR query IN EXECUTE format(
        'SELECT %1$I AS f, %2$I::text AS l, md5(@extschema@.motion_features_send(%1$I)) AS digest FROM %3$s'
        ' WHERE %1$I IS NOT NULL AND %2$I IS NOT NULL ORDER BY 3, 2 LIMIT $1',
        features_column, label_column, source) USING queries
    LOOP
        -- A part's queries are the rows restricted to it (their digests are the rows').
        IF part IS NOT NULL THEN
            query.f := @extschema@.motion_part(query.f, part);
        END IF;
        queries_used := queries_used + 1;
        EXECUTE format($q$
            SELECT array_agg(x.l ORDER BY x.d), array_agg(x.digest ORDER BY x.d) FROM (
                SELECT s.%2$I::text AS l, md5(@extschema@.motion_features_send(s.%1$I)) AS digest,
                       s.%1$I OPERATOR(@extschema@.<~>) $1 AS d
                FROM %3$s s WHERE s.%1$I IS NOT NULL AND s.%2$I IS NOT NULL
                ORDER BY s.%1$I OPERATOR(@extschema@.<~>) $1 LIMIT 11) x
            $q$, features_column, label_column, source)
            INTO nearest_labels, nearest_digests USING query.f;
        kept := 0;
        hits := 0;
        skipped := false;
        FOR i IN 1 .. coalesce(array_length(nearest_labels, 1), 0) LOOP
            IF NOT skipped AND nearest_digests[i] = query.digest THEN
                skipped := true;
                CONTINUE;
            END IF;
            EXIT WHEN kept = 10;
            kept := kept + 1;
            hits := hits + (nearest_labels[i] = query.l)::int;
        END LOOP;
        IF kept > 0 THEN
            shares := shares + hits::float8 / kept;
            scored := scored + 1;
        END IF;
        EXECUTE format($q$
            SELECT ARRAY[count(*) FILTER (WHERE y.same), count(*) FILTER (WHERE y.same AND y.similar),
                         count(*) FILTER (WHERE NOT y.same), count(*) FILTER (WHERE NOT y.same AND NOT y.similar)]
            FROM (SELECT s.%2$I::text = $2 AS same, @extschema@.motion_similar(s.%1$I, $1) AS similar
                  FROM %3$s s WHERE s.%1$I IS NOT NULL AND s.%2$I IS NOT NULL) y
            $q$, features_column, label_column, source)
            INTO counts USING query.f, query.l;
        same := same + counts[1] - 1;
        same_accepted := same_accepted + counts[2] - @extschema@.motion_similar(query.f, query.f)::int;
        other := other + counts[3];
        other_rejected := other_rejected + counts[4];
    END LOOP;
    precision_at_10 := shares / nullif(scored, 0);
    same_class_accepted := same_accepted::float8 / nullif(same, 0);
    other_class_rejected := other_rejected::float8 / nullif(other, 0);
    RETURN NEXT;
END
$function$;
COMMENT ON FUNCTION motion_model_fit(regclass, name, name, integer, text) IS
    'How well the active model (of part, a name of motion_part_names() or joint names joined by +, if given) fits a table''s labelled rows: for a fixed sample of up to queries rows (default 200), the share of its 10 nearest other rows under <~> that have its label (precision_at_10), and over its pairs with every other labelled row the share of same-label pairs the tree calls similar (motion_similar) and of other-label pairs it does not. Costs queries x rows comparisons. Compare the figures before and after CALL motion_retrain(..., activate => false) and motion.activate_model.';

CREATE OR REPLACE FUNCTION motion_search_runs(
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

-- The default model's coordinate weights, learnt as a fresh install's are (under the whole body's
-- cap, LEARNT_WEIGHT_CAP in src/method/tree/ranking.rs; the same tree): model 1 takes them, and
-- their check, where it still holds the weights 0.12.0 installed it with. Its written time moves
-- with them, so that a backend that read it before reads it again.
UPDATE motion.models
SET coordinate_weights = '{1,48,10,1,48,10,2,7,3,1,10,3,1,10,4,1,9,4,1,10,3,1,9,3,1,2,6,1,3,7,5,2,7,4,4,6,3,7,6,3,6,6,2,23,4,2,15,4,20,11,48}',
    held_out_precision_at_10 = 0.9735,
    created_at = pg_catalog.now()
WHERE model_id = 1
  AND coordinate_weights = '{1,64,8,1,64,8,2,6,2,1,8,3,1,8,3,1,7,3,1,8,3,1,7,3,1,2,5,1,3,6,4,1,5,3,3,5,2,6,5,2,5,5,2,19,3,2,12,3,16,9,64}';
