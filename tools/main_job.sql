-- The main job's queries, on the table tools/load_motions.py filled.
\pset footer off
\echo 'Motions loaded, per label:'
SELECT label, count(*) AS clips, sum(motion_frame_count(features)) AS frames,
       round(avg(motion_overall_speed(features))::numeric, 2) AS mean_speed
FROM motions GROUP BY label ORDER BY label;

\echo 'Retraining the joint-order tree on them:'
CALL motion_retrain('motions', 'features', 'label');
\echo 'The new model, and the one its held-out clips were ranked with beside it:'
SELECT model_id, is_active, tree_leaves, round(held_out_accuracy::numeric, 3) AS held_out_accuracy,
       round(held_out_precision_at_10::numeric, 3) AS precision_at_10, compared_model_id,
       round(compared_precision_at_10::numeric, 3) AS compared_precision, activation
FROM motion.models ORDER BY model_id DESC LIMIT 1;
SELECT model_id AS active_model, motion_tree_order() AS joint_order FROM motion.models WHERE is_active AND part IS NULL;

\echo 'The ten clips that move most like the first clip of each of three labels:'
SELECT q.label AS query_label, q.name AS query, r.rank, r.name, r.label, round(r.score::numeric, 4) AS score
FROM (SELECT DISTINCT ON (label) id, name, label, features FROM motions
      WHERE label IN (SELECT label FROM motions GROUP BY label ORDER BY count(*) DESC LIMIT 3)
      ORDER BY label, id) q
CROSS JOIN LATERAL (
    SELECT row_number() OVER (ORDER BY m.features <~> q.features) AS rank, m.name, m.label,
           m.features <~> q.features AS score
    FROM motions m ORDER BY m.features <~> q.features LIMIT 10) r
ORDER BY q.label, r.rank;

\echo 'Why the second of them matched (the joints compared, in the tree''s order):'
SELECT jsonb_pretty(motion_explain(q.features, m.features) - 'nodes') AS explanation
FROM (SELECT features FROM motions ORDER BY id LIMIT 1) q,
     LATERAL (SELECT features FROM motions ORDER BY features <~> q.features OFFSET 1 LIMIT 1) m;

\echo 'The same arm motion, whatever the legs do: the five clips whose arms move most like the first wave-left-hand clip''s:'
SELECT m.name, m.label, round((m.features <~> motion_part(q.features, 'arms'))::numeric, 4) AS score
FROM (SELECT features FROM motions WHERE label = 'wave-left-hand' ORDER BY id LIMIT 1) q,
     LATERAL (SELECT name, label, features FROM motions
              ORDER BY features <~> motion_part(q.features, 'arms') OFFSET 1 LIMIT 5) m;
