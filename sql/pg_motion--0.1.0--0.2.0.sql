-- pg_motion 0.1.0 -> 0.2.0. Stored values, indexes and models stay as they are (the stored
-- format did not change); functions are hardened, defaults of the parameters move into the
-- library, and training is revoked from PUBLIC.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.2.0'" to load this file. \quit

-- NULL parameters take the library's defaults; NULL joints or fps give NULL.
CREATE OR REPLACE FUNCTION motion_features(
    joints real[],
    fps real,
    lambda_scale real DEFAULT NULL,
    noise_epsilon real DEFAULT NULL,
    speed_threshold_scale real DEFAULT NULL
) RETURNS motion_features
    IMMUTABLE PARALLEL SAFE LANGUAGE c
    AS 'MODULE_PATHNAME', 'motion_features_from_joints_wrapper';
COMMENT ON FUNCTION motion_features(real[], real, real, real, real) IS
    'Features of a clip from world joint positions, real[frames][17][3] or real[frames][51] in motion_joint_names() order, Y up (NULL joints or fps give NULL). lambda_scale (default 1) multiplies every far-rule threshold, noise_epsilon (default 0.03) is the noise-run share (0 turns noise removal off), speed_threshold_scale (default 1) multiplies every speed threshold; NULL takes the default.';

-- Every PL/pgSQL function resolves names in pg_catalog and the extension's schema only.
ALTER FUNCTION motion.activate_model(integer) SET search_path = pg_catalog, @extschema@, pg_temp;

-- The nodes go in by the table's own column names.
CREATE OR REPLACE FUNCTION motion.store_model(tree jsonb, source text, params jsonb, activate boolean)
    RETURNS integer
    VOLATILE LANGUAGE plpgsql SET search_path = pg_catalog, @extschema@, pg_temp AS $$
DECLARE
    new_id integer;
BEGIN
    INSERT INTO motion.models (source, params, motions, classes, pairs, held_out_pairs,
                                  held_out_accuracy, tree_nodes, tree_leaves, joint_order,
                                  joint_weights, training_seconds)
    VALUES (source, params, (tree->>'motions')::int, (tree->>'classes')::int, (tree->>'pairs')::int,
            (tree->>'held_out_pairs')::int, (tree->>'held_out_accuracy')::float8,
            (tree->>'tree_nodes')::int, (tree->>'tree_leaves')::int,
            ARRAY(SELECT jsonb_array_elements_text(tree->'joint_order')),
            ARRAY(SELECT jsonb_array_elements_text(tree->'joint_weights')::float8),
            (tree->>'seconds')::float8)
    RETURNING model_id INTO new_id;
    -- The nodes by the table's own column names (the names the trainer's rows use).
    INSERT INTO motion.model_nodes
    SELECT (jsonb_populate_record(NULL::motion.model_nodes, n || jsonb_build_object('model_id', new_id))).*
    FROM jsonb_array_elements(tree->'nodes') n;
    IF activate THEN
        PERFORM motion.activate_model(new_id);
    END IF;
    RETURN new_id;
END
$$;

-- The features column is checked by identity (a domain over motion_features works); NULL
-- training parameters take the library's defaults.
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
        round(extract(epoch FROM clock_timestamp() - started)::numeric, 2);
END
$$;
COMMENT ON PROCEDURE motion_retrain(regclass, name, name, integer, integer, integer, integer, double precision, double precision, bigint, boolean) IS
    'Learns a new LSID3 tree (r = 0 is ID3) from balanced same-class / different-class pairs of the labelled rows, stores it in motion.models and, unless activate => false, makes it the one <~> uses, in one transaction. Parameters left NULL take their defaults (r 2, pairs 4000, min_leaf 40, max_depth 6, accept_share 0.2, threshold_slack 1.1, seed 1). Reports accuracy on held-out pairs, tree size, joint order and time with a NOTICE.';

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
