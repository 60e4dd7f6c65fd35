-- Scaling out on Citus: one set of models on every node.
--
-- A Citus cluster runs <~> on its workers, inside the queries on each shard, and every worker
-- reads the model from its own motion.models. CALL motion_scale_out() on the coordinator makes
-- motion.models and motion.model_nodes reference tables: each node then holds a copy of their
-- one shard, every retrain or activation writes all copies in one distributed transaction, and
-- <~> reads the node's copy (src/postgres/model_tables.rs). Until it has run, <~> refuses to rank
-- on a cluster with workers.
--
-- Citus distributes no table with triggers, and the restore trigger of motion.models
-- (models_keep_one_active) would run on the shards, where it cannot write the other copies: it is
-- dropped, here and on the workers, and motion.activate_model keeps one model active (the unique
-- index models_one_active holds on every copy). The foreign key from model_nodes is dropped on
-- every node first, since Citus makes both tables reference tables one at a time, then added back
-- once between the reference tables.

CREATE PROCEDURE motion_scale_out()
    LANGUAGE plpgsql SET search_path = pg_catalog, pg_temp AS $$
DECLARE
    shared integer;
    failed text;
    messages text := current_setting('client_min_messages');
BEGIN
    IF NOT EXISTS (SELECT 1 FROM pg_extension e WHERE e.extname = 'citus') THEN
        RAISE EXCEPTION 'motion_scale_out: Citus is not installed in this database'
            USING ERRCODE = 'object_not_in_prerequisite_state',
                  HINT = 'CREATE EXTENSION citus on the coordinator and add the workers first; on one server there is nothing to share.';
    END IF;
    IF NOT citus_is_coordinator() THEN
        RAISE EXCEPTION 'motion_scale_out: this node is not the coordinator of its Citus cluster'
            USING ERRCODE = 'object_not_in_prerequisite_state',
                  HINT = 'Connect to the coordinator and run it there.';
    END IF;
    SELECT count(*) INTO shared FROM pg_dist_partition p
    WHERE p.logicalrelid IN ('motion.models'::regclass, 'motion.model_nodes'::regclass)
      AND p.partmethod = 'n' AND p.repmodel = 't';
    IF shared = 2 THEN
        RAISE NOTICE 'motion_scale_out: the model tables are already shared by every node';
        RETURN;
    END IF;
    -- The workers' own copies of the tables are left as Citus' shells of the reference tables:
    -- they take no writes, and their definition follows the coordinator's.
    SELECT string_agg(format('%s:%s: %s', r.nodename, r.nodeport, r.result), '; ') INTO failed
    FROM run_command_on_workers($c$
        ALTER TABLE motion.model_nodes DROP CONSTRAINT IF EXISTS model_nodes_model_id_fkey;
        DROP TRIGGER IF EXISTS models_keep_one_active ON motion.models$c$) r
    WHERE NOT r.success;
    IF failed IS NOT NULL THEN
        RAISE EXCEPTION 'motion_scale_out: the model tables of a worker cannot be prepared: %', failed
            USING ERRCODE = 'object_not_in_prerequisite_state',
                  HINT = 'Every worker needs CREATE EXTENSION pg_motion at the coordinator''s version.';
    END IF;
    ALTER TABLE motion.model_nodes DROP CONSTRAINT IF EXISTS model_nodes_model_id_fkey;
    DROP TRIGGER IF EXISTS models_keep_one_active ON motion.models;
    -- Citus' notices about copying the rows and the local data it leaves behind are about its
    -- own bookkeeping of the tables.
    PERFORM set_config('client_min_messages', 'warning', true);
    PERFORM create_reference_table('motion.models');
    PERFORM create_reference_table('motion.model_nodes');
    PERFORM set_config('client_min_messages', messages, true);
    ALTER TABLE motion.model_nodes ADD CONSTRAINT model_nodes_model_id_fkey
        FOREIGN KEY (model_id) REFERENCES motion.models ON DELETE CASCADE;
    RAISE NOTICE 'motion_scale_out: every node now ranks with the coordinator''s models (model % active)',
        (SELECT m.model_id FROM motion.models m WHERE m.is_active AND m.part IS NULL);
END
$$;
COMMENT ON PROCEDURE motion_scale_out() IS
    'On the coordinator of a Citus cluster: makes motion.models and motion.model_nodes reference tables, so that every node ranks with the same models and every retrain or activation reaches all nodes in one transaction. Run once after CREATE EXTENSION; running it again does nothing.';
REVOKE EXECUTE ON PROCEDURE motion_scale_out() FROM PUBLIC;
