-- pg_motion 0.1.0 -> 0.2.0: stored values, indexes and models are kept as they are (the on-disk
-- format did not change); functions are hardened and training is revoked from PUBLIC.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.2.0'" to load this file. \quit

-- Every PL/pgSQL function resolves names in pg_catalog and the extension's schema only.
ALTER FUNCTION motion.store_model(jsonb, text, jsonb, boolean) SET search_path = pg_catalog, @extschema@, pg_temp;
ALTER FUNCTION motion.activate_model(integer) SET search_path = pg_catalog, @extschema@, pg_temp;

-- The features column is checked by identity (a domain over motion_features works).
CREATE OR REPLACE PROCEDURE motion_retrain(
    source regclass,
    features_column name,
    label_column name,
    r integer DEFAULT 2,
    pairs integer DEFAULT 4000,
    min_leaf integer DEFAULT 40,
    max_depth integer DEFAULT 6,
    accept_share double precision DEFAULT 0.2,
    threshold_slack double precision DEFAULT 1.1,
    seed bigint DEFAULT 1,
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
    params jsonb := jsonb_build_object('r', r, 'pairs', pairs, 'min_leaf', min_leaf,
        'max_depth', max_depth, 'accept_share', accept_share, 'threshold_slack', threshold_slack,
        'seed', seed);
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
    new_id := motion.store_model(tree, format('%s (%I, %I)', source, features_column, label_column),
                                    params, activate);
    RAISE NOTICE 'motion_retrain: model % from % motions in % classes: held-out accuracy %, % leaves (% nodes), joint order %, % s',
        new_id, tree->>'motions', tree->>'classes',
        round((tree->>'held_out_accuracy')::numeric, 3), tree->>'tree_leaves', tree->>'tree_nodes',
        array_to_string(ARRAY(SELECT jsonb_array_elements_text(tree->'joint_order')), ' > '),
        round(extract(epoch FROM clock_timestamp() - started)::numeric, 2);
END
$$;

-- A restored copy of the default model only says whether it was active; the dump now keeps it.
CREATE OR REPLACE FUNCTION motion.models_keep_one_active() RETURNS trigger
    LANGUAGE plpgsql SET search_path = pg_catalog, @extschema@, pg_temp AS $$
BEGIN
    IF NEW.is_active THEN
        UPDATE motion.models m SET is_active = false WHERE m.is_active AND m.model_id <> NEW.model_id;
    END IF;
    IF NEW.model_id = 1 AND EXISTS (SELECT 1 FROM motion.models m WHERE m.model_id = 1) THEN
        UPDATE motion.models m SET is_active = NEW.is_active WHERE m.model_id = 1;
        RETURN NULL;
    END IF;
    RETURN NEW;
END
$$;
COMMENT ON FUNCTION motion.models_keep_one_active() IS
    'Trigger function: a model inserted as active deactivates the others; a restored copy of the default model only sets whether it is active.';
SELECT pg_catalog.pg_extension_config_dump('motion.models', '');

-- Qualified, so that a schema ahead of the extension's on the search_path cannot stand in.
CREATE OR REPLACE FUNCTION motion_within(features motion_features, query motion_features, radius double precision)
    RETURNS boolean STABLE PARALLEL SAFE LANGUAGE sql
    -- Qualified, not pinned: a SET clause would keep the planner from inlining it into the index.
    AS $$ SELECT features OPERATOR(@extschema@.<~|) ROW(query, radius)::@extschema@.motion_radius $$;

REVOKE EXECUTE ON FUNCTION motion.train_model(motion_features[], text[], integer, integer, integer, integer, double precision, double precision, bigint) FROM PUBLIC;
REVOKE EXECUTE ON FUNCTION motion.store_model(jsonb, text, jsonb, boolean) FROM PUBLIC;
REVOKE EXECUTE ON FUNCTION motion.activate_model(integer) FROM PUBLIC;
REVOKE EXECUTE ON PROCEDURE motion_retrain(regclass, name, name, integer, integer, integer, integer, double precision, double precision, bigint, boolean) FROM PUBLIC;
