-- Per-joint distance, the cascaded similarity operator <~>, the all-joint baseline, and the
-- functions that show why two motions compare as they do.

CREATE FUNCTION motion_joint_distance(a motion_features, b motion_features, joint text)
    RETURNS double precision
    IMMUTABLE STRICT PARALLEL SAFE COST 25 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_joint_distance_wrapper';
COMMENT ON FUNCTION motion_joint_distance(motion_features, motion_features, text) IS
    'Distance of one joint of two motions, in [0, 1]: banded DTW over the joint''s space codes (Hamming cost) and its space transformation speed, blended with banded DTW over the joint''s body-normalised trajectory.';

CREATE FUNCTION motion_joint_lower_bound(a motion_features, b motion_features, joint text)
    RETURNS double precision
    IMMUTABLE STRICT PARALLEL SAFE COST 10 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_joint_lower_bound_wrapper';
COMMENT ON FUNCTION motion_joint_lower_bound(motion_features, motion_features, text) IS
    'A cheap exact lower bound of motion_joint_distance (LB_Keogh with OR / AND envelopes of the codes, the exact speed term, no credit for the trajectory part), about a third of its cost: WHERE motion_joint_lower_bound(f, q, j) <= r AND motion_joint_distance(f, q, j) <= r skips most exact comparisons.';

-- COST: a comparison takes 3-5 microseconds, some 150 times a plain operator (cpu_operator_cost);
-- saying so lets the planner weigh index and parallel plans honestly (1000 overstated it enough
-- to make every scan of a few thousand rows pay for JIT compilation).
CREATE FUNCTION motion_similarity(a motion_features, b motion_features) RETURNS double precision
    STABLE STRICT PARALLEL SAFE COST 150 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_similarity_wrapper';
COMMENT ON FUNCTION motion_similarity(motion_features, motion_features) IS
    'The cascaded comparison behind <~>: walks the active model''s tree comparing only the joints on the path; every pair scores its trajectory DTW T as T/(1+T) in [0,1), a pair the tree rejects a little more, the surer its leaf (docs/method.md; motion_similar tells which). Lower = more similar.';

CREATE OPERATOR <~> (
    LEFTARG = motion_features, RIGHTARG = motion_features,
    FUNCTION = motion_similarity, COMMUTATOR = <~>
);
COMMENT ON OPERATOR <~> (motion_features, motion_features) IS
    'Cascaded motion similarity under the active model: lower = more similar; ORDER BY features <~> query LIMIT k.';

CREATE FUNCTION motion_distance_all(a motion_features, b motion_features) RETURNS double precision
    STABLE STRICT PARALLEL SAFE COST 400 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_distance_all_wrapper';
COMMENT ON FUNCTION motion_distance_all(motion_features, motion_features) IS
    'The paper''s weighted all-joint baseline: sum of w_j * motion_joint_distance over all 16 joints / sum of w_j, weights from the active model. For comparisons with <~>.';

CREATE FUNCTION motion_explain(a motion_features, b motion_features) RETURNS jsonb
    STABLE STRICT PARALLEL SAFE COST 150 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_explain_wrapper';
COMMENT ON FUNCTION motion_explain(motion_features, motion_features) IS
    'Why a <~> b is what it is: every node visited (joint, distance, threshold, branch), the leaf, the trajectory distance, the score, and the joints never compared.';

CREATE FUNCTION motion_similar(a motion_features, b motion_features) RETURNS boolean
    STABLE STRICT PARALLEL SAFE COST 50 LANGUAGE c AS 'MODULE_PATHNAME', 'motion_similar_wrapper';
COMMENT ON FUNCTION motion_similar(motion_features, motion_features) IS
    'Whether the tree of the model a <~> b compares with calls the pair similar (the leaf it reaches accepts): the tree''s decision alone, from the joints on its path, without the trajectory distance the score pays for. A pair it rejects still has a score, raised by how sure the leaf is.';

-- Parts of the body: a query restricted to some joints compares those alone, by its part's model.
CREATE FUNCTION motion_part(features motion_features, part text) RETURNS motion_features
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_part_named_wrapper';
COMMENT ON FUNCTION motion_part(motion_features, text) IS
    'The value as a query of a part of the body (motion_part_names()): ORDER BY features <~> motion_part(q, ''arms'') LIMIT 10 compares the arms alone, through the index, by the active model of the part (or, where the part has none, by the trajectory of its joints alone). An unknown name is 22023, its HINT lists the parts.';

CREATE FUNCTION motion_part(features motion_features, joints text[]) RETURNS motion_features
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_part_joints_wrapper';
COMMENT ON FUNCTION motion_part(motion_features, text[]) IS
    'The value as a query of these joints (names of motion_joint_names(), any case): compares them alone, as motion_part(features, part) does for a named part.';

CREATE FUNCTION motion_part_names() RETURNS TABLE (part text, joints text[])
    IMMUTABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_part_names_wrapper';
COMMENT ON FUNCTION motion_part_names() IS
    'The named parts of the body motion_part takes, with their joints; the lower body holds the root (where the body travels).';

CREATE FUNCTION motion_tree_order() RETURNS text[]
    STABLE PARALLEL SAFE LANGUAGE sql
    AS $$ SELECT joint_order FROM motion.models WHERE is_active AND part IS NULL $$;
COMMENT ON FUNCTION motion_tree_order() IS
    'The active model''s joints by how much they decide similarity: in the order its tree asks them, then the rest by weight. NULL without an active model.';

CREATE FUNCTION motion_tree_dot(model_id integer DEFAULT NULL) RETURNS text
    STABLE PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_tree_dot_wrapper';
COMMENT ON FUNCTION motion_tree_dot(integer) IS
    'Graphviz text of a model''s tree (the active model''s by default): dot -Tpng to draw it.';

CREATE FUNCTION motion_similarity_counters() RETURNS TABLE (evaluations bigint, index_entries bigint)
    VOLATILE PARALLEL RESTRICTED LANGUAGE c AS 'MODULE_PATHNAME', 'motion_similarity_counters_wrapper';
COMMENT ON FUNCTION motion_similarity_counters() IS
    'The work this backend has done since it started: exact <~> evaluations (the tree walked for a pair) and index entries whose lower bound it computed. Take the difference around a query to see its work; parallel workers count in their own backends.';
