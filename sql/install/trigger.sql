-- The ingest trigger: a motion_features column that fills itself from a joint array and a frame
-- rate.

CREATE FUNCTION motion_features_trigger() RETURNS trigger
    LANGUAGE c AS 'MODULE_PATHNAME', 'motion_features_trigger_wrapper';
COMMENT ON FUNCTION motion_features_trigger() IS
    'BEFORE INSERT OR UPDATE ... FOR EACH ROW EXECUTE FUNCTION motion_features_trigger(''joints column'', ''fps column'', ''features column''): computes the features column from the joint array and frame rate on insert and whenever either changes; bad input rejects the row.';
