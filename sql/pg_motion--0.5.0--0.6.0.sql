-- pg_motion 0.5.0 -> 0.6.0. No SQL object changes: the release reads BVH and AMC files faster
-- (motion_joints_from_bvh and motion_joints_from_amc give the same joints, to the rounding of
-- their last bits) and builds joint arrays in place. Stored values, models and indexes stay as
-- they are; the update only records the new version.
\echo Use "ALTER EXTENSION pg_motion UPDATE TO '0.6.0'" to load this file. \quit
