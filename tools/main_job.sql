-- The main job's SQL: features of the bundled walk clip, computed in the database.
-- psql -v fixture=PATH/walk_clip.json -f tools/main_job.sql
\set QUIET on
\pset footer off
\set doc `cat :fixture`
CREATE TEMP TABLE clips AS
    SELECT 'bundled walk'::text AS name,
           motion_features(translate(d->>'joints', '[]', '{}')::real[], (d->>'fps')::real) AS features
    FROM (SELECT :'doc'::jsonb AS d) s;
\echo 'Features of the bundled walk clip:'
SELECT name, motion_frame_count(features) AS frames, motion_fps(features) AS fps,
       round(motion_overall_speed(features)::numeric, 2) AS overall_speed
FROM clips;
\echo 'Runs of the left ankle (space code, frames, noise):'
SELECT r.* FROM clips, motion_runs(features, 'lankle') r;
