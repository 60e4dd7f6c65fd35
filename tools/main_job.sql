-- The main job's queries, on the table tools/load_motions.py filled.
\pset footer off
\echo 'Motions loaded, per label:'
SELECT label, count(*) AS clips, sum(motion_frame_count(features)) AS frames,
       round(avg(motion_overall_speed(features))::numeric, 2) AS mean_speed
FROM motions GROUP BY label ORDER BY label;
\echo 'The left ankle of the first clip, as runs of spaces:'
SELECT m.name, r.* FROM (SELECT name, features FROM motions ORDER BY id LIMIT 1) m,
       motion_runs(m.features, 'lankle') r LIMIT 12;
