-- pg_motion 0.9.0 -> 0.10.0: a default model for each named part of the body, numbered -1, -2, ...
-- (motion_part_names() order), installed active for every part that has no active model yet; a
-- model a database trained for a part stays the one its queries use. Stored values, models and
-- indexes stay as they are. Queries from three tracked points need no new object: motion_features
-- makes them from joint arrays with NaN for every joint but the head and wrists.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.10.0'" to load this file. \quit

COMMENT ON FUNCTION motion_features(real[], real, real, real, real) IS
    'Features of a clip from world joint positions, real[frames][17][3] or real[frames][51] in motion_joint_names() order, Y up (NULL joints or fps give NULL); with NaN for every joint but the head and wrists (the floor at height 0), a query of three tracked points. lambda_scale (default 1) multiplies every far-rule threshold, noise_epsilon (default 0.03) is the noise-run share (0 turns noise removal off), speed_threshold_scale (default 1) multiplies every speed threshold; NULL takes the default.';

COMMENT ON COLUMN motion.models.model_id IS 'Model number: 1 is the default model of the whole body and -1, -2, ... those of the named parts (in motion_part_names() order), installed with the extension; trained models count up from 2.';

CREATE OR REPLACE FUNCTION motion.models_keep_one_active() RETURNS trigger
    LANGUAGE plpgsql SET search_path = pg_catalog, pg_temp AS $$
BEGIN
    IF NEW.is_active THEN
        UPDATE motion.models m SET is_active = false
        WHERE m.is_active AND m.model_id <> NEW.model_id AND m.part IS NOT DISTINCT FROM NEW.part;
    END IF;
    IF NEW.model_id <= 1 AND EXISTS (SELECT 1 FROM motion.models m WHERE m.model_id = NEW.model_id) THEN
        UPDATE motion.models m SET is_active = NEW.is_active WHERE m.model_id = NEW.model_id;
        RETURN NULL;
    END IF;
    RETURN NEW;
END
$$;
COMMENT ON FUNCTION motion.models_keep_one_active() IS
    'Trigger function: a model inserted as active deactivates the others of its part; a restored copy of a default model (numbered 1 or below) only sets whether it is active.';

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

CREATE OR REPLACE FUNCTION motion.store_model(tree jsonb, source text, params jsonb, activate boolean)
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

REVOKE EXECUTE ON FUNCTION motion.install_default_part_models() FROM PUBLIC;

SELECT motion.install_default_part_models();
