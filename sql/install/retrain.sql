-- Retraining: CALL motion_retrain(source, features_column, label_column, ...) learns a new tree
-- from labelled rows, writes it to motion.models / model_nodes and activates it, all in the
-- caller's transaction: a query running beside it sees the old model or the new one, whole.
-- Training parameters left NULL take their defaults, kept with their ranges in one place
-- (TrainParams in src/method/tree/mod.rs).

CREATE FUNCTION motion.train_model(
    features motion_features[], labels text[], r integer, pairs integer, min_leaf integer,
    max_depth integer, accept_share double precision, threshold_slack double precision, seed bigint,
    compare_with integer DEFAULT NULL, part text DEFAULT NULL
) RETURNS jsonb
    VOLATILE PARALLEL RESTRICTED LANGUAGE c AS 'MODULE_PATHNAME', 'motion_train_model_part_wrapper';
COMMENT ON FUNCTION motion.train_model(motion_features[], text[], integer, integer, integer, integer, double precision, double precision, bigint, integer, text) IS
    'Learns a tree from motions and their labels and returns it as jsonb (nodes, joint order, weights, held-out accuracy), with its check: its precision at 10 on held-out motions, and that of model compare_with on the same queries; motion_retrain stores it. With part (a name of motion_part_names(), or joint names joined by +), the tree and the weights are of that part''s joints alone, and without compare_with it is compared with the part''s untrained ranking.';

CREATE FUNCTION motion.part_name(part text) RETURNS text
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_part_name_wrapper';
COMMENT ON FUNCTION motion.part_name(text) IS
    'The name motion.models.part stores a part under: a name of motion_part_names(), or the joints of a list joined by + in motion_joint_names() order. An unknown part is 22023.';

CREATE FUNCTION motion.insert_model(model_id integer, tree jsonb, source text, params jsonb)
    RETURNS integer
    VOLATILE LANGUAGE plpgsql SET search_path = pg_catalog, pg_temp AS $$
DECLARE
    tree_joint_order text[] := ARRAY(SELECT jsonb_array_elements_text(tree->'joint_order'));
    tree_joint_weights float8[] := ARRAY(SELECT jsonb_array_elements_text(tree->'joint_weights')::float8);
    tree_coordinate_weights smallint[] := CASE WHEN tree ? 'coordinate_weights'
        THEN ARRAY(SELECT jsonb_array_elements_text(tree->'coordinate_weights')::smallint) END;
BEGIN
    -- Plain values: Citus refuses subqueries in an INSERT into a reference table.
    INSERT INTO motion.models (model_id, source, params, motions, classes, pairs, held_out_pairs,
                                  held_out_accuracy, tree_nodes, tree_leaves, joint_order,
                                  joint_weights, training_seconds, held_out_queries,
                                  held_out_precision_at_10, compared_model_id,
                                  compared_precision_at_10, activation, coordinate_weights, part)
    VALUES (insert_model.model_id, source, params, (tree->>'motions')::int, (tree->>'classes')::int,
            (tree->>'pairs')::int, (tree->>'held_out_pairs')::int, (tree->>'held_out_accuracy')::float8,
            (tree->>'tree_nodes')::int, (tree->>'tree_leaves')::int, tree_joint_order, tree_joint_weights,
            (tree->>'seconds')::float8, (tree->'check'->>'queries')::int,
            (tree->'check'->>'precision_at_10')::float8, (tree->'check'->>'compared_model_id')::int,
            (tree->'check'->>'compared_precision_at_10')::float8, tree->>'activation',
            tree_coordinate_weights, tree->>'part');
    -- The nodes by the table's own column names (the names the trainer's rows use).
    INSERT INTO motion.model_nodes
    SELECT (jsonb_populate_record(NULL::motion.model_nodes, n || jsonb_build_object('model_id', insert_model.model_id))).*
    FROM jsonb_array_elements(tree->'nodes') n;
    RETURN insert_model.model_id;
END
$$;
COMMENT ON FUNCTION motion.insert_model(integer, jsonb, text, jsonb) IS
    'Writes a tree returned by motion.train_model into the model tables under the given number, inactive.';

CREATE FUNCTION motion.store_model(tree jsonb, source text, params jsonb, activate boolean)
    RETURNS integer
    VOLATILE LANGUAGE plpgsql SET search_path = pg_catalog, pg_temp AS $$
DECLARE
    new_id integer := pg_catalog.nextval('motion.models_model_id_seq'::pg_catalog.regclass);
BEGIN
    PERFORM motion.insert_model(new_id, tree, source, params);
    IF activate THEN
        PERFORM motion.activate_model(new_id);
    END IF;
    RETURN new_id;
END
$$;
COMMENT ON FUNCTION motion.store_model(jsonb, text, jsonb, boolean) IS
    'Writes a tree returned by motion.train_model into the model tables under the next model number; activates it if asked.';

CREATE FUNCTION motion.activate_model(model_id integer) RETURNS void
    VOLATILE LANGUAGE plpgsql SET search_path = pg_catalog, pg_temp AS $$
BEGIN
    -- One activation at a time: a second retrain waits here, then sees the first one's model.
    LOCK TABLE motion.models IN SHARE ROW EXCLUSIVE MODE;
    IF NOT EXISTS (SELECT 1 FROM motion.models m WHERE m.model_id = activate_model.model_id) THEN
        RAISE EXCEPTION 'pg_motion has no model %', activate_model.model_id USING ERRCODE = '42704';
    END IF;
    UPDATE motion.models m SET is_active = false
    WHERE m.is_active AND m.model_id <> activate_model.model_id
      AND m.part IS NOT DISTINCT FROM (SELECT n.part FROM motion.models n WHERE n.model_id = activate_model.model_id);
    UPDATE motion.models m SET is_active = true WHERE m.model_id = activate_model.model_id;
END
$$;
COMMENT ON FUNCTION motion.activate_model(integer) IS
    'Makes a model the one <~> uses for its part, or for the whole body (statements that started before keep the model they began with).';

CREATE PROCEDURE motion_retrain(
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
    activate boolean DEFAULT NULL,
    part text DEFAULT NULL
) LANGUAGE plpgsql SET search_path = pg_catalog, pg_temp AS $$
DECLARE
    started timestamptz := clock_timestamp();
    active_id integer;
    new_precision float8;
    old_precision float8;
    activating boolean;
    decision text;
    feature_type regtype;
    base_type regtype;
    total bigint;
    null_labels bigint;
    null_features bigint;
    feats @extschema@.motion_features[];
    labels text[];
    tree jsonb;
    new_id integer;
    compared text;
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
    -- On a Citus cluster the rows are read over one connection per node: the model tables are
    -- reference tables tied by a foreign key, and Citus writes them only in a transaction that has
    -- not read a distributed table over several connections to a node (the rest of the caller's
    -- transaction keeps the setting).
    IF EXISTS (SELECT 1 FROM pg_extension e WHERE e.extname = 'citus') THEN
        PERFORM set_config('citus.multi_shard_modify_mode', 'sequential', true);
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
    EXECUTE format('SELECT array_agg(%1$I ORDER BY %2$I::text, md5(@extschema@.motion_features_send(%1$I))),'
                   ' array_agg(%2$I::text ORDER BY %2$I::text, md5(@extschema@.motion_features_send(%1$I))) FROM %3$s',
                   features_column, label_column, source)
        INTO feats, labels;
    -- The new tree, checked against the active model of its part on the same held-out motions.
    -- The part by the name models store it under (an unknown one is refused here, 22023).
    part := motion.part_name(part);
    active_id := (SELECT m.model_id FROM motion.models m WHERE m.is_active AND m.part IS NOT DISTINCT FROM motion_retrain.part);
    tree := motion.train_model(coalesce(feats, '{}'), coalesce(labels, '{}'), r, pairs, min_leaf,
                                  max_depth, accept_share, threshold_slack, seed, active_id, part);
    new_precision := (tree->'check'->>'precision_at_10')::float8;
    compared := coalesce('model ' || active_id, 'the untrained ranking of part ' || part);
    old_precision := (tree->'check'->>'compared_precision_at_10')::float8;
    IF activate IS NOT NULL THEN
        activating := activate;
        decision := CASE WHEN activate THEN 'activated, as asked' ELSE 'not activated, as asked' END;
    ELSIF old_precision IS NULL OR new_precision IS NULL THEN
        activating := true;
        decision := CASE WHEN active_id IS NULL THEN 'activated: no model was active'
                         ELSE 'activated: the held-out motions could not rank either model' END;
    ELSIF new_precision >= old_precision THEN
        activating := true;
        decision := format('activated: not worse than %s on the held-out motions', compared);
    ELSE
        activating := false;
        decision := format('not activated: worse than %s on the held-out motions, which stays %s', compared,
                           CASE WHEN active_id IS NULL THEN 'in use' ELSE 'active' END);
    END IF;
    tree := tree || jsonb_build_object('activation', decision);
    -- The parameters as training used them, defaults filled in.
    new_id := motion.store_model(tree, format('%s (%I, %I)', source, features_column, label_column),
                                    tree->'params', activating);
    RAISE NOTICE 'motion_retrain: model % %; held-out precision at 10 % against % for % (% queries), from % motions in % classes: held-out pair accuracy %, % leaves (% nodes), joint order %, % s%',
        new_id, decision, coalesce(round(new_precision::numeric, 3)::text, 'none'),
        coalesce(round(old_precision::numeric, 3)::text, 'none'), coalesce(compared, '(none active)'),
        tree->'check'->>'queries', tree->>'motions', tree->>'classes',
        round((tree->>'held_out_accuracy')::numeric, 3), tree->>'tree_leaves', tree->>'tree_nodes',
        array_to_string(ARRAY(SELECT jsonb_array_elements_text(tree->'joint_order')), ' > '),
        round(extract(epoch FROM clock_timestamp() - started)::numeric, 2),
        coalesce('; a model of part ' || part || ', for queries restricted to it (motion_part)', '')
        USING HINT = CASE WHEN activating THEN
            'Retrain when the library gains performers, rigs, frame rates or classes the model was not trained on; motion_model_fit tells how well the active model fits a labelled table.'
            ELSE format('SELECT motion.activate_model(%s) uses it anyway; CALL motion_retrain(..., activate => true) activates without the check.', new_id) END;
END
$$;
COMMENT ON PROCEDURE motion_retrain(regclass, name, name, integer, integer, integer, integer, double precision, double precision, bigint, boolean, text) IS
    'Learns a new LSID3 tree (r = 0 is ID3) from balanced same-class / different-class pairs of the labelled rows (a share of each class held out), ranks the held-out rows with it and with the active model, stores it in motion.models and makes it the one <~> uses where it is not worse (activate => true: always; false: never), in one transaction. Parameters left NULL take their defaults (r 2, pairs 4000, min_leaf 40, max_depth 6, accept_share 0.2, threshold_slack 1.1, seed 1). Reports both models'' held-out precision at 10, the decision, accuracy on held-out pairs, tree size, joint order and time with a NOTICE. With part (a name of motion_part_names(), or joint names joined by +), the tree splits on that part''s joints alone and is compared with, and replaces, the part''s active model: queries restricted to the part (motion_part) then use it.';

CREATE FUNCTION motion_model_fit(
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

-- The default models of the named parts, numbered -1, -2, ... in motion_part_names() order: like
-- model 1 they come with the extension (CREATE EXTENSION and ALTER EXTENSION UPDATE), so a dump
-- leaves their nodes out (numbers below 2) and keeps only whether each is active.
CREATE FUNCTION motion.default_part_models() RETURNS text
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_default_part_models_wrapper';
COMMENT ON FUNCTION motion.default_part_models() IS
    'The default models of the named parts as the extension ships them (a JSON list written by tools/train_default_model.py).';

CREATE FUNCTION motion.install_default_part_models() RETURNS integer
    VOLATILE LANGUAGE plpgsql SET search_path = pg_catalog, pg_temp AS $$
DECLARE
    m jsonb;
    installed integer := 0;
BEGIN
    FOR m IN SELECT x.value FROM pg_catalog.jsonb_array_elements(motion.default_part_models()::jsonb) x LOOP
        CONTINUE WHEN EXISTS (SELECT 1 FROM motion.models o WHERE o.model_id = (m->>'model_id')::int);
        PERFORM motion.insert_model((m->>'model_id')::int, m->'tree', m->>'source', m->'params');
        -- Active where it ranked the held-out motions no worse than the part's untrained ranking
        -- (the check a retrain makes), unless the database already uses a model for the part.
        UPDATE motion.models o SET is_active = true
        WHERE o.model_id = (m->>'model_id')::int
          AND o.held_out_precision_at_10 >= o.compared_precision_at_10
          AND NOT EXISTS (SELECT 1 FROM motion.models a WHERE a.is_active AND a.part = m->>'part');
        installed := installed + 1;
    END LOOP;
    RETURN installed;
END
$$;
COMMENT ON FUNCTION motion.install_default_part_models() IS
    'Adds the default models of the named parts that the database lacks, each active where its held-out check is not worse than the part''s untrained ranking and no other model of its part is; returns how many it added.';

-- Training and writing models is for the roles that own the model tables: the extension's owner
-- grants it to others (README, "Security").
REVOKE EXECUTE ON FUNCTION motion.train_model(motion_features[], text[], integer, integer, integer, integer, double precision, double precision, bigint, integer, text) FROM PUBLIC;
REVOKE EXECUTE ON FUNCTION motion.store_model(jsonb, text, jsonb, boolean) FROM PUBLIC;
REVOKE EXECUTE ON FUNCTION motion.install_default_part_models() FROM PUBLIC;
-- motion.insert_model stays executable: motion.store_model calls it with its caller's rights,
-- and writing the model tables needs their INSERT privilege, which the owner grants.
REVOKE EXECUTE ON FUNCTION motion.activate_model(integer) FROM PUBLIC;
REVOKE EXECUTE ON PROCEDURE motion_retrain(regclass, name, name, integer, integer, integer, integer, double precision, double precision, bigint, boolean, text) FROM PUBLIC;
