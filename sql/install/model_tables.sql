-- The learnt models: one row a model in motion.models, one row a tree node in
-- motion.model_nodes. The active model (exactly one, or none) is the one <~> uses.

CREATE SCHEMA motion;
COMMENT ON SCHEMA motion IS 'pg_motion''s own tables: the learnt decision-tree models.';

CREATE TABLE motion.models (
    model_id          serial PRIMARY KEY,
    created_at        timestamptz NOT NULL DEFAULT now(),
    source            text,
    params            jsonb NOT NULL,
    motions           integer,
    classes           integer,
    pairs             integer NOT NULL,
    held_out_pairs    integer,
    held_out_accuracy double precision,
    tree_nodes        integer NOT NULL,
    tree_leaves       integer NOT NULL,
    joint_order       text[] NOT NULL,
    joint_weights     double precision[] NOT NULL,
    training_seconds  double precision,
    is_active         boolean NOT NULL DEFAULT false,
    held_out_queries  integer,
    held_out_precision_at_10 double precision,
    compared_model_id integer,
    compared_precision_at_10 double precision,
    activation        text,
    coordinate_weights smallint[],
    part              text
);
COMMENT ON SEQUENCE motion.models_model_id_seq IS 'Numbers the models.';
CREATE UNIQUE INDEX models_one_active ON motion.models ((coalesce(part, ''))) WHERE is_active;
COMMENT ON TABLE motion.models IS 'Learnt LSID3 decision trees over pairs of motions; the active row of the whole body (part NULL) sets the joint order of <~>, the active row of a part that of queries restricted to it (motion_part).';
COMMENT ON COLUMN motion.models.model_id IS 'Model number: 1 is the default model of the whole body and -1, -2, ... those of the named parts (in motion_part_names() order), installed with the extension; trained models count up from 2.';
COMMENT ON COLUMN motion.models.created_at IS 'When the model was trained.';
COMMENT ON COLUMN motion.models.source IS 'What it was trained on: table and columns.';
COMMENT ON COLUMN motion.models.params IS 'Training parameters: r, pairs, min_leaf, max_depth, accept_share, threshold_slack, seed.';
COMMENT ON COLUMN motion.models.motions IS 'Labelled motions it learnt from.';
COMMENT ON COLUMN motion.models.classes IS 'Distinct labels among them.';
COMMENT ON COLUMN motion.models.pairs IS 'Training pairs (half same-class, half not).';
COMMENT ON COLUMN motion.models.held_out_pairs IS 'Pairs of held-out motions the accuracy was measured on.';
COMMENT ON COLUMN motion.models.held_out_accuracy IS 'Share of held-out pairs the tree classed right (same class or not).';
COMMENT ON COLUMN motion.models.tree_nodes IS 'Nodes of the tree, leaves included.';
COMMENT ON COLUMN motion.models.tree_leaves IS 'Leaves of the tree.';
COMMENT ON COLUMN motion.models.joint_order IS 'The joints in the order the tree asks them (breadth first), then the rest by weight.';
COMMENT ON COLUMN motion.models.joint_weights IS 'Per-joint weights of motion_distance_all, in motion_joint_names() order without the root.';
COMMENT ON COLUMN motion.models.training_seconds IS 'Time the training took.';
COMMENT ON COLUMN motion.models.is_active IS 'Whether <~> uses this model (at most one row for the whole body and one for each part).';
COMMENT ON COLUMN motion.models.held_out_queries IS 'Held-out motions (kept out of training, every class among them) a retrain ranked with this model and with the model it was compared with.';
COMMENT ON COLUMN motion.models.held_out_precision_at_10 IS 'This model''s mean precision at 10 over those queries (motion_model_fit''s measure).';
COMMENT ON COLUMN motion.models.compared_model_id IS 'The model that was active when this one was trained, which the retrain compared it with.';
COMMENT ON COLUMN motion.models.compared_precision_at_10 IS 'That model''s precision at 10 over the same queries.';
COMMENT ON COLUMN motion.models.coordinate_weights IS 'How the re-ranking trajectory DTW weighs each of its 51 coordinates (x, y, z of the 16 joints of motion_joint_names() after the root, then of the root), learnt from the training pairs; they sum to 51 times the uniform weight, 8; NULL is uniform.';
COMMENT ON COLUMN motion.models.part IS 'The part of the body the model compares (a name of motion_part_names(), or joint names joined by +): its tree splits on the part''s joints and its coordinate weights are zero elsewhere. NULL for the whole body.';
COMMENT ON COLUMN motion.models.activation IS 'What the retrain decided and why: activated as not worse than the model it was compared with, kept inactive as worse, or as the caller asked.';

CREATE TABLE motion.model_nodes (
    model_id          integer NOT NULL REFERENCES motion.models ON DELETE CASCADE,
    node_id           integer NOT NULL,
    joint             text,
    threshold         double precision,
    similar_child     integer,
    dissimilar_child  integer,
    same_class_share  double precision NOT NULL,
    pairs             integer NOT NULL,
    same_class_pairs  integer NOT NULL,
    calls_similar     boolean,
    gain              double precision,
    PRIMARY KEY (model_id, node_id),
    CHECK ((joint IS NULL) = (threshold IS NULL)),
    CHECK ((joint IS NULL) = (calls_similar IS NOT NULL))
);
COMMENT ON TABLE motion.model_nodes IS 'The nodes of every model''s tree; node 0 is the root.';
COMMENT ON COLUMN motion.model_nodes.model_id IS 'The model the node belongs to.';
COMMENT ON COLUMN motion.model_nodes.node_id IS 'Node number within the model, 0 the root; children come after their parent.';
COMMENT ON COLUMN motion.model_nodes.joint IS 'The joint a split compares (NULL for a leaf).';
COMMENT ON COLUMN motion.model_nodes.threshold IS 'A pair goes to similar_child when motion_joint_distance <= threshold.';
COMMENT ON COLUMN motion.model_nodes.similar_child IS 'Child for a joint distance at or below the threshold.';
COMMENT ON COLUMN motion.model_nodes.dissimilar_child IS 'Child for a joint distance above the threshold.';
COMMENT ON COLUMN motion.model_nodes.same_class_share IS 'Share of same-class training pairs that reached the node.';
COMMENT ON COLUMN motion.model_nodes.pairs IS 'Training pairs that reached the node.';
COMMENT ON COLUMN motion.model_nodes.same_class_pairs IS 'Same-class training pairs that reached the node.';
COMMENT ON COLUMN motion.model_nodes.calls_similar IS 'For a leaf: whether the tree calls the pairs reaching it similar (they are then ranked by trajectory DTW).';
COMMENT ON COLUMN motion.model_nodes.gain IS 'For a split: its information gain on the training pairs.';

-- Inserting an active model deactivates the one before it of its part, so "at most one active" holds however
-- a row arrives: through motion.store_model, or through COPY when pg_restore loads a dump. The
-- default models (1 for the whole body, -1, -2, ... for the named parts) come with CREATE
-- EXTENSION: a dump's copy of one only says whether it was active.
CREATE FUNCTION motion.models_keep_one_active() RETURNS trigger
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
CREATE TRIGGER models_keep_one_active BEFORE INSERT ON motion.models
    FOR EACH ROW EXECUTE FUNCTION motion.models_keep_one_active();
COMMENT ON TRIGGER models_keep_one_active ON motion.models IS
    'Keeps at most one model of each part active when rows are inserted (also by pg_restore).';

-- pg_dump keeps the models trained in a database, whether each default one is active (their
-- nodes come with CREATE EXTENSION) and the counter that numbers them; pg_restore puts them back.
SELECT pg_catalog.pg_extension_config_dump('motion.models', '');
SELECT pg_catalog.pg_extension_config_dump('motion.model_nodes', 'WHERE model_id > 1');
SELECT pg_catalog.pg_extension_config_dump('motion.models_model_id_seq', '');

GRANT USAGE ON SCHEMA motion TO PUBLIC;
GRANT SELECT ON motion.models, motion.model_nodes TO PUBLIC;
