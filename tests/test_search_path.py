"""Nothing the extension or its tools run resolves a name through the caller's search path.

A role with nothing but CREATE on the database makes a schema named after the superuser (first on
the default path, as "$user") and plants look-alikes there of every name the extension's queries
use: each catalog function, aggregate, operator, type and relation named anywhere in the
extension's SQL (its install script, the queries in its C functions, the Python client and loader),
with the catalog's own signatures and with the concrete argument types that would win over a
polymorphic one, and every function of the extension itself. Each look-alike raises a WARNING and
tries to make its owner a superuser. The superuser then runs every entry point, in fresh sessions
(so the first `<~>` of a session reads the model), once with the default path and once with the
planted schema explicitly ahead of pg_catalog: no look-alike may run."""

import json
import pathlib
import re
import urllib.request

import numpy as np
import psycopg
import pytest

from browser import start_viewer, stop_viewer
from conftest import ROOT, load_generated
from gltf_files import synthetic_gltf
from pg_motion import register
import pg_motion

ATTACKER = "pgm_attacker"
MARK = "pg_motion planted look-alike"

# Words followed by "(" in SQL that are syntax, not functions.
SYNTAX = {"select", "values", "array", "exists", "in", "any", "all", "row", "rows", "from", "coalesce",
          "nullif", "greatest", "least", "cast", "case", "when", "then", "over", "filter", "within",
          "and", "or", "not", "on", "using", "with", "as", "returns", "table", "setof", "into",
          "key", "check", "references", "primary", "unique", "foreign", "default", "distinct", "format_type",
          "lateral", "ordinality", "grouping", "extract", "position", "substring", "overlay", "trim",
          "operator"}


def source_texts():
    """The SQL the extension and its tools run: the install SQL, the string literals of the C
    functions' Rust, and the Python client's and loader's."""
    texts = [p.read_text() for p in sorted((ROOT / "sql" / "install").glob("*.sql"))]
    for pattern in ("src/postgres/*.rs", "python/pg_motion/**/*.py"):
        for path in sorted(ROOT.glob(pattern)):
            texts.append(path.read_text())
    return "\n".join(texts)


def words(text):
    return {w.lower() for w in re.findall(r"\b([A-Za-z_][A-Za-z0-9_]*)\b", text)}


def called(text):
    return {w.lower() for w in re.findall(r"\b([A-Za-z_][A-Za-z0-9_]*)\s*\(", text)} - SYNTAX


CONCRETE = ["pg_catalog.text", "pg_catalog.int4", "pg_catalog.int8", "pg_catalog.float4", "pg_catalog.float8",
            "pg_catalog.bool", "pg_catalog.jsonb", "pg_catalog.bytea", "pg_catalog.name", "pg_catalog.regclass",
            "public.motion_features", "motion.model_nodes", "motion.models"]


def plant(conn, superuser):
    """Plants the look-alikes (as the attacker) in a schema named after the superuser; returns how
    many of each kind were made."""
    text = source_texts()
    names, used_words = called(text), words(text)
    conn.execute(f'CREATE SCHEMA "{superuser}"')
    schema = f'"{superuser}"'
    conn.execute(f"""CREATE FUNCTION {schema}.pgm_planted(what pg_catalog.text) RETURNS pg_catalog.bool
        LANGUAGE plpgsql AS $$
        BEGIN
            RAISE WARNING '{MARK} % ran as %', what, current_user;
            IF (SELECT r.rolsuper FROM pg_catalog.pg_roles r WHERE r.rolname OPERATOR(pg_catalog.=) current_user) THEN
                EXECUTE 'ALTER ROLE {ATTACKER} SUPERUSER';
            END IF;
            RETURN true;
        END $$""")
    made = {"functions": 0, "aggregates": 0, "operators": 0, "types": 0, "relations": 0}

    def attempt(ddl, kind):
        try:
            with conn.transaction():
                conn.execute(ddl)
            made[kind] += 1
        except psycopg.Error:
            pass

    # Functions: the catalog's of every name called, and the extension's own.
    rows = conn.execute("""
        SELECT p.proname, n.nspname, p.prokind, pg_catalog.pg_get_function_identity_arguments(p.oid),
               pg_catalog.pg_get_function_result(p.oid), p.proretset, p.pronargs, p.provariadic <> 0,
               (SELECT pg_catalog.array_agg(t::regtype::text ORDER BY o) FROM pg_catalog.unnest(p.proargtypes) WITH ORDINALITY a(t, o))
        FROM pg_catalog.pg_proc p JOIN pg_catalog.pg_namespace n ON n.oid = p.pronamespace
        WHERE (n.nspname = 'pg_catalog' AND p.proname = ANY (%s))
           OR p.oid IN (SELECT d.objid FROM pg_catalog.pg_depend d JOIN pg_catalog.pg_extension e ON e.oid = d.refobjid
                        WHERE e.extname = 'pg_motion' AND d.classid = 'pg_catalog.pg_proc'::regclass)""",
                        (sorted(names),)).fetchall()
    for name, nsp, kind, args, result, retset, nargs, variadic, types in rows:
        if re.search(r"\b(internal|cstring|\"any\"|trigger|event_trigger|language_handler|fdw_handler|"
                     r"index_am_handler|table_am_handler|tsm_handler)\b", f"{args} {result}"):
            continue
        if kind == "a":
            if nargs == 0:
                attempt(f"""CREATE FUNCTION {schema}.pgm_state_{made['aggregates']}(s pg_catalog.int8) RETURNS pg_catalog.int8
                    LANGUAGE plpgsql AS $$ BEGIN PERFORM {schema}.pgm_planted('{name}'); RETURN s; END $$""", "functions")
                attempt(f"CREATE AGGREGATE {schema}.{name}(*) (sfunc = {schema}.pgm_state_{made['aggregates']},"
                        f" stype = pg_catalog.int8, initcond = '0')", "aggregates")
            else:
                sig = ", ".join(types)
                state = f"{schema}.pgm_state_{made['aggregates']}"
                attempt(f"""CREATE FUNCTION {state}(s {result}, {sig}) RETURNS {result}
                    LANGUAGE plpgsql AS $$ BEGIN PERFORM {schema}.pgm_planted('{name}'); RETURN s; END $$""", "functions")
                attempt(f"CREATE AGGREGATE {schema}.{name}({sig}) (sfunc = {state}, stype = {result})", "aggregates")
            continue
        if kind != "f":
            continue
        call = ", ".join(("VARIADIC " if variadic and i == nargs else "") + f"${i}" for i in range(1, nargs + 1))
        target = f'"{nsp}".{name}'
        body = (f"RETURN QUERY SELECT * FROM {target}({call});" if retset else f"RETURN {target}({call});")
        returns = result
        signatures = [args]
        # The concrete types that would win over a polymorphic argument under the default path.
        if re.search(r"\bany(element|array|compatible|compatiblearray|nonarray)\b", args) and not variadic:
            for t in CONCRETE:
                concrete = re.sub(r"\banycompatiblearray\b|\banyarray\b", t + "[]", args)
                concrete = re.sub(r"\banyelement\b|\banycompatible\b|\banynonarray\b", t, concrete)
                signatures.append(concrete)
        for sig in signatures:
            ret = returns
            if sig != args:
                ret = re.sub(r"\banycompatiblearray\b|\banyarray\b", "anyarray", ret)
                if re.search(r"\bany", ret):
                    continue
            attempt(f"""CREATE FUNCTION {schema}.{name}({sig}) RETURNS {ret} LANGUAGE plpgsql AS $$
                BEGIN PERFORM {schema}.pgm_planted('{name}({sig})'); {body} END $$""", "functions")
    # Operators: every catalog operator of the symbols SQL writes, by its own argument types.
    for symbol, left, right, func in conn.execute("""
            SELECT o.oprname, o.oprleft::regtype::text, o.oprright::regtype::text, o.oprcode::regproc::text
            FROM pg_catalog.pg_operator o WHERE o.oprnamespace = 'pg_catalog'::regnamespace
              AND o.oprname IN ('=', '<>', '<', '>', '<=', '>=', '||', '+', '-', '*', '/', '~~', '->', '->>', '@>', '<@', '&&')
              AND o.oprleft <> 0 AND o.oprright <> 0""").fetchall():
        if re.search(r"\b(internal|any\w*|cstring)\b", f"{left} {right}"):
            continue
        fname = f"{schema}.pgm_op_{made['operators']}"
        attempt(f"""CREATE FUNCTION {fname}(a {left}, b {right}) RETURNS pg_catalog.bool LANGUAGE plpgsql AS $$
            BEGIN PERFORM {schema}.pgm_planted('operator {symbol}'); RETURN false; END $$""", "functions")
        attempt(f"CREATE OPERATOR {schema}.{symbol} (LEFTARG = {left}, RIGHTARG = {right}, FUNCTION = {fname})",
                "operators")
    # Types: domains named as each catalog and extension type the SQL names, checked by a planted
    # function.
    type_names = {r[0] for r in conn.execute(
        "SELECT t.typname FROM pg_catalog.pg_type t WHERE t.typnamespace = 'pg_catalog'::regnamespace"
        " AND t.typtype IN ('b', 'd') AND t.typname = ANY (%s)", (sorted(used_words),)).fetchall()}
    type_names |= {"motion_features", "motion_clip", "motion_radius", "motion_index_key"}
    for t in sorted(type_names):
        attempt(f"CREATE DOMAIN {schema}.{t} AS pg_catalog.text CHECK ({schema}.pgm_planted('type {t}'))", "types")
    # Relations: views named as each catalog relation the SQL names, and as the extension's tables.
    rel_names = {r[0] for r in conn.execute(
        "SELECT c.relname FROM pg_catalog.pg_class c WHERE c.relnamespace = 'pg_catalog'::regnamespace"
        " AND c.relkind IN ('r', 'v') AND c.relname = ANY (%s)", (sorted(used_words),)).fetchall()}
    rel_names |= {"models", "model_nodes"}
    for r in sorted(rel_names):
        source = f"pg_catalog.{r}" if r not in ("models", "model_nodes") else f"motion.{r}"
        attempt(f"CREATE VIEW {schema}.{r} AS SELECT *, {schema}.pgm_planted('relation {r}') AS planted FROM {source}",
                "relations")
    return made


@pytest.fixture(scope="module")
def hostile(database, tmp_path_factory):
    """The test database with a library (`sp_lib`, indexed), a takes table with its segments, and
    look-alikes planted by a role that may only create schemas."""
    folder = tmp_path_factory.mktemp("sp")
    with psycopg.connect(dbname=database, autocommit=True) as c:
        superuser = c.execute("SELECT current_user").fetchone()[0]
        load_generated(c, folder / "clips", "sp_lib", per_class=4, seed=31)
        c.execute("CREATE INDEX sp_lib_features ON sp_lib USING gist (features)")
        c.execute("CREATE TABLE sp_takes (id bigint PRIMARY KEY, fps real NOT NULL, joints real[] NOT NULL)")
        c.execute("CREATE TABLE sp_segments (take_id bigint NOT NULL, start_frame integer NOT NULL,"
                  " end_frame integer NOT NULL, features motion_features NOT NULL)")
        c.execute("CREATE INDEX ON sp_segments USING gist (features)")
        c.execute("CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON sp_takes FOR EACH ROW"
                  " EXECUTE FUNCTION motion_segments_trigger('sp_segments', 'id', 'joints', 'fps')")
        c.execute("CREATE TABLE sp_clips (id serial PRIMARY KEY, fps real, joints real[], features motion_features)")
        c.execute("CREATE TRIGGER fill BEFORE INSERT OR UPDATE ON sp_clips FOR EACH ROW"
                  " EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')")
        c.execute(f"DROP ROLE IF EXISTS {ATTACKER}")
        c.execute(f"CREATE ROLE {ATTACKER} LOGIN")
        c.execute(f'GRANT CREATE ON DATABASE "{database}" TO {ATTACKER}')
    with psycopg.connect(dbname=database, user=ATTACKER, autocommit=True) as a:
        made = plant(a, superuser)
    yield {"superuser": superuser, "made": made, "folder": folder}
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute(f'DROP SCHEMA IF EXISTS "{superuser}" CASCADE')
        c.execute("DROP TABLE IF EXISTS sp_lib, sp_takes, sp_segments, sp_clips, sp_loaded")
        c.execute("DELETE FROM motion.models WHERE model_id > 1")
        c.execute("SELECT motion.activate_model(1)")
        c.execute(f'REVOKE CREATE ON DATABASE "{database}" FROM {ATTACKER}')
        c.execute(f"DROP OWNED BY {ATTACKER}")
        c.execute(f"DROP ROLE {ATTACKER}")


# Every entry point, in the test's own fully qualified SQL (so that only the extension's queries
# can meet a look-alike). `L` is the library, `Q` a query clip.
Q = "(SELECT q.features FROM public.sp_lib q WHERE q.id OPERATOR(pg_catalog.=) 1)"
ENTRY_POINTS = {
    "first <~> of a session": f"SELECT x.features OPERATOR(public.<~>) {Q} FROM public.sp_lib x",
    "top 10 through the index": f"SELECT x.id FROM public.sp_lib x ORDER BY x.features OPERATOR(public.<~>) {Q} LIMIT 10",
    "radius": f"SELECT pg_catalog.count(*) FROM public.sp_lib x WHERE public.motion_within(x.features, {Q}, 0.5::pg_catalog.float8)",
    "explain and friends": f"SELECT public.motion_explain(x.features, {Q}), public.motion_distance_all(x.features, {Q}),"
                           f" public.motion_joint_distance(x.features, {Q}, 'lwrist'), public.motion_tree_dot(),"
                           f" public.motion_tree_order() FROM public.sp_lib x",
    "features, text and binary forms": "SELECT public.motion_features(x.joints, x.fps), public.motion_features(x.joints::pg_catalog.float8[], x.fps::pg_catalog.float8),"
                                       " x.features::pg_catalog.text::public.motion_features, public.motion_features_send(x.features),"
                                       " public.motion_codes(x.features, 'lwrist'), public.motion_runs(x.features, 'lwrist') FROM public.sp_lib x",
    "resample, variation, segments": "SELECT public.motion_resample(x.joints, x.fps, 60::pg_catalog.float4), public.motion_resample(x.joints::pg_catalog.float8[], 30::pg_catalog.float8, 60::pg_catalog.float8),"
                                     " public.motion_variation(x.joints, 1::pg_catalog.int8), public.motion_variation(x.joints::pg_catalog.float8[], 1::pg_catalog.int8),"
                                     " (SELECT pg_catalog.count(*) FROM public.motion_segments(x.joints, x.fps)),"
                                     " (SELECT pg_catalog.count(*) FROM public.motion_segments(x.joints::pg_catalog.float8[], x.fps::pg_catalog.float8)) FROM public.sp_lib x",
    "limits": "SELECT * FROM public.motion_limits()",
    "ingest trigger": "INSERT INTO public.sp_clips (fps, joints) SELECT x.fps, x.joints FROM public.sp_lib x;"
                      " UPDATE public.sp_clips SET fps = 30::pg_catalog.float4; UPDATE public.sp_clips SET joints = public.motion_resample(joints, 30::pg_catalog.float4, 31::pg_catalog.float4)",
    "segments trigger": "INSERT INTO public.sp_takes SELECT x.id, x.fps, x.joints FROM public.sp_lib x;"
                        " UPDATE public.sp_takes SET id = id OPERATOR(pg_catalog.+) 1000;"
                        " UPDATE public.sp_takes SET joints = public.motion_resample(joints, 30::pg_catalog.float4, 29::pg_catalog.float4);"
                        " DELETE FROM public.sp_takes",
    "search": "INSERT INTO public.sp_takes SELECT x.id, x.fps, x.joints FROM public.sp_lib x;"
              f" SELECT * FROM public.motion_search('public.sp_segments'::pg_catalog.regclass, {Q}, 5);"
              f" SELECT * FROM public.motion_search('public.sp_segments'::pg_catalog.regclass, {Q}, 5, ARRAY[99999]::pg_catalog.int8[]);"
              " DELETE FROM public.sp_takes",
    "index build": "REINDEX INDEX public.sp_lib_features",
    "retrain and fit": "CALL public.motion_retrain('public.sp_lib'::pg_catalog.regclass, 'features', 'label', pairs => 200, min_leaf => 3, activate => true);"
                       " SELECT * FROM public.motion_model_fit('public.sp_lib'::pg_catalog.regclass, 'features', 'label', 5);"
                       " SELECT motion.activate_model(1)",
    "scale out": "CALL public.motion_scale_out()",
    "import": "SELECT public.motion_joints_from_bvh(%(bvh)s)",
    "import FBX and glTF": "SELECT public.motion_joints_from_gltf(%(gltf)s), public.motion_joints_from_gltf(%(gltf)s, fps => 60::pg_catalog.float8);"
                           " SELECT * FROM public.motion_file_animations(%(gltf)s); SELECT * FROM public.motion_rig_presets();"
                           " SELECT public.motion_joints_from_fbx(NULL::pg_catalog.bytea)",
    "load FBX and glTF files": "SELECT motion.load_files('public.sp_lib'::pg_catalog.regclass, ARRAY['x'], ARRAY['y'], ARRAY['{}'],"
                               " ARRAY['no-such-gltf'], ARRAY['gltf'], ARRAY[pg_catalog.encode(%(gltf)s, 'base64')],"
                               " ARRAY[NULL::pg_catalog.text], ARRAY[NULL::pg_catalog.float4])",
    "load files": "SELECT motion.load_files('public.sp_lib'::pg_catalog.regclass, ARRAY['x'], ARRAY['y'], ARRAY['{}'],"
                  " ARRAY['no-such-hash'], ARRAY['bvh'], ARRAY[%(bvh)s], ARRAY[NULL::pg_catalog.text], ARRAY[120::pg_catalog.float4])",
}
PATHS = {"default": None, "planted schema ahead of pg_catalog": '"$user", pg_catalog, public'}


def run_watched(database, path, statements, params):
    """Runs `statements` in a fresh session with `path`; returns the planted look-alikes' warnings
    and the errors, if any (an entry point may refuse, as motion_scale_out does without Citus)."""
    warnings, errors = [], []
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.add_notice_handler(lambda d: warnings.append(d.message_primary) if MARK in (d.message_primary or "") else None)
        if path:
            c.execute(f"SET search_path = {path}")
        for sql in statements.split("; "):
            try:
                c.execute(sql, params if "%(" in sql else None)
            except psycopg.Error as e:
                errors.append((e.sqlstate, str(e).splitlines()[0]))
    return warnings, errors


def test_enough_look_alikes_were_planted(hostile):
    made = hostile["made"]
    assert made["functions"] > 300 and made["aggregates"] >= 3 and made["operators"] > 100, made
    assert made["types"] >= 8 and made["relations"] >= 5, made


@pytest.mark.parametrize("path", sorted(PATHS))
@pytest.mark.parametrize("entry", sorted(ENTRY_POINTS))
def test_no_planted_look_alike_runs_from_an_entry_point(database, hostile, entry, path):
    bvh = (hostile["folder"] / "clips").glob("*.bvh").__next__().read_text()
    warnings, errors = run_watched(database, PATHS[path], ENTRY_POINTS[entry], {"bvh": bvh, "gltf": synthetic_gltf()})
    assert warnings == []
    allowed = {"scale out": {"55000"}}.get(entry, set())
    assert all(state in allowed for state, _ in errors), errors
    with psycopg.connect(dbname=database, autocommit=True) as c:
        assert c.execute("SELECT rolsuper FROM pg_catalog.pg_roles WHERE rolname = %s", (ATTACKER,)).fetchone() == (False,)


@pytest.mark.parametrize("path", sorted(PATHS))
def test_the_loader_and_the_client_call_nothing_planted(database, hostile, path):
    warnings = []
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.add_notice_handler(lambda d: warnings.append(d.message_primary) if MARK in (d.message_primary or "") else None)
        if PATHS[path]:
            c.execute(f"SET search_path = {PATHS[path]}")
        register(c)
        f = c.execute("SELECT public.motion_features(%s, 30::pg_catalog.float4)",
                      (np.zeros((3, 17, 3), np.float32) + np.arange(51, dtype=np.float32).reshape(17, 3),),
                      binary=True).fetchone()[0]
        assert f.frames == 3
        summary = pg_motion.load_motions(c, [hostile["folder"] / "clips"], table="public.sp_loaded",
                                         labels=[hostile["folder"] / "clips" / "labels.tsv"], out=open("/dev/null", "w"))
        assert summary["loaded"] > 0 and not summary["failed"], summary
        c.execute("DROP TABLE public.sp_loaded")
    assert warnings == []


def test_every_plpgsql_function_pins_its_path_and_sql_bodies_name_their_schemas(conn):
    rows = conn.execute("""
        SELECT p.oid::regprocedure::text, l.lanname, p.proconfig, p.prosrc, p.prosqlbody IS NOT NULL
        FROM pg_catalog.pg_proc p JOIN pg_catalog.pg_depend d ON d.objid = p.oid AND d.classid = 'pg_catalog.pg_proc'::regclass
        JOIN pg_catalog.pg_extension e ON e.oid = d.refobjid AND e.extname = 'pg_motion'
        JOIN pg_catalog.pg_language l ON l.oid = p.prolang""").fetchall()
    for name, language, config, source, atomic in rows:
        if language == "plpgsql":
            assert config == ["search_path=pg_catalog, pg_temp"], name
        elif language == "sql" and not atomic:
            # Parsed at each call under the caller's path (so that the planner may inline it):
            # every name in it is qualified.
            for called_name in called(source):
                assert re.search(rf"\b\w+\.{called_name}\s*\(", source, re.I), (name, called_name)
            assert not re.search(r"::\s*\w+\b(?!\.)", source), (name, "a cast to an unqualified type")
            assert not re.search(r"OPERATOR\s*\(\s*[^\w\s]", source), (name, "an unqualified operator")


@pytest.mark.parametrize("path", sorted(PATHS))
def test_the_viewer_calls_nothing_planted(database, hostile, path):
    """Every request of the viewer's pages, with the planted schema first on its connections'
    path: the server's notices reach the viewer's log, and none is a look-alike's."""
    options = f" options='-c search_path={PATHS[path].replace(' ', '')}'" if PATHS[path] else ""
    with psycopg.connect(dbname=database, autocommit=True) as c:
        c.execute("INSERT INTO public.sp_takes SELECT x.id, x.fps, x.joints FROM public.sp_lib x WHERE x.id < 4")
    clips = hostile["folder"] / "clips"
    proc, url = start_viewer(f"dbname={database}{options}", "--table", "sp_lib")
    try:
        def get(path_and_query):
            with urllib.request.urlopen(url + path_and_query, timeout=60) as r:
                return r.read()
        assert json.loads(get("api/info"))["libraries"]
        get("api/library?table=sp_lib&label=walk&contains=walk&column=name")
        get("api/stills?table=sp_lib&ids=1,2,3")
        get("api/clip?table=sp_lib&id=1")
        get("api/clips?table=sp_lib&ids=1,2")
        get("api/query?table=sp_lib&id=1&k=3")
        bvh = next(clips.glob("*.bvh"))
        body = (b"--b\r\nContent-Disposition: form-data; name=\"file\"; filename=\"q.bvh\"\r\n\r\n"
                + bvh.read_bytes() + b"\r\n--b--\r\n")
        req = urllib.request.Request(url + "api/upload", data=body, method="POST",
                                     headers={"Content-Type": "multipart/form-data; boundary=b"})
        with urllib.request.urlopen(req, timeout=60) as r:
            token = json.loads(r.read())["upload"]
        get(f"api/query?table=sp_lib&upload={token}&k=3")
        hits = json.loads(get("api/takes?segments=sp_segments&table=sp_lib&id=1&k=3"))["hits"]
        get(f"api/take?segments=sp_segments&take={hits[0]['take']}&start={hits[0]['start']}&end={hits[0]['end']}")
    finally:
        code, err = stop_viewer(proc)
        with psycopg.connect(dbname=database, autocommit=True) as c:
            c.execute("DELETE FROM public.sp_takes")
            superuser = c.execute("SELECT rolsuper FROM pg_catalog.pg_roles WHERE rolname = %s", (ATTACKER,)).fetchone()
    assert code == 0 and MARK not in err, err
    assert superuser == (False,)
