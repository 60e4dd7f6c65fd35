-- The motion_features type: a versioned binary value (see src/method/value/format.rs for the layout)
-- with a JSON text form that parses back to the same bytes.

CREATE TYPE motion_features;

CREATE FUNCTION motion_features_in(cstring, oid, integer) RETURNS motion_features
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_features_in_wrapper';
CREATE FUNCTION motion_features_out(motion_features) RETURNS cstring
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_features_out_wrapper';
CREATE FUNCTION motion_features_recv(internal, oid, integer) RETURNS motion_features
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_features_recv_wrapper';
CREATE FUNCTION motion_features_send(motion_features) RETURNS bytea
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_features_send_wrapper';

CREATE TYPE motion_features (
    INPUT = motion_features_in,
    OUTPUT = motion_features_out,
    RECEIVE = motion_features_recv,
    SEND = motion_features_send,
    INTERNALLENGTH = VARIABLE,
    ALIGNMENT = int4,
    -- Codes compress well (long runs); EXTENDED lets large clips compress and move out of line.
    STORAGE = extended
);

COMMENT ON TYPE motion_features IS
    'Spatial transformation features of one motion clip (Xiang et al. 2007): a space code per joint and frame, run lengths, space transformation speed and noise share per joint. Text form: JSON.';
COMMENT ON FUNCTION motion_features_in(cstring, oid, integer) IS 'Text input of motion_features: the JSON that motion_features_out writes.';
COMMENT ON FUNCTION motion_features_out(motion_features) IS 'Text output of motion_features: JSON with runs "SPACExFRAMES" per joint.';
COMMENT ON FUNCTION motion_features_recv(internal, oid, integer) IS 'Binary input of motion_features (COPY BINARY, binary protocol); every field is validated.';
COMMENT ON FUNCTION motion_features_send(motion_features) IS 'Binary output of motion_features: the versioned on-disk format.';

CREATE FUNCTION motion_features_eq(motion_features, motion_features) RETURNS boolean
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_features_eq_wrapper';
CREATE FUNCTION motion_features_ne(motion_features, motion_features) RETURNS boolean
    IMMUTABLE STRICT PARALLEL SAFE LANGUAGE c AS 'MODULE_PATHNAME', 'motion_features_ne_wrapper';
COMMENT ON FUNCTION motion_features_eq(motion_features, motion_features) IS 'True when two values are identical (same codes, same parameters).';
COMMENT ON FUNCTION motion_features_ne(motion_features, motion_features) IS 'True when two values differ.';

CREATE OPERATOR = (
    LEFTARG = motion_features, RIGHTARG = motion_features, FUNCTION = motion_features_eq,
    COMMUTATOR = =, NEGATOR = <>, RESTRICT = eqsel, JOIN = eqjoinsel
);
CREATE OPERATOR <> (
    LEFTARG = motion_features, RIGHTARG = motion_features, FUNCTION = motion_features_ne,
    COMMUTATOR = <>, NEGATOR = =, RESTRICT = neqsel, JOIN = neqjoinsel
);
COMMENT ON OPERATOR = (motion_features, motion_features) IS 'Identical motion_features values.';
COMMENT ON OPERATOR <> (motion_features, motion_features) IS 'Different motion_features values.';
