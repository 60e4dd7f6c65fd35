"""Upgrades keep users' data and end where a fresh install is.

- Every earlier release, in the fast tier: its install script (frozen in sql/releases/) installed
  with this build's library and updated with ALTER EXTENSION pg_motion UPDATE leaves the
  extension's objects exactly as a fresh install makes them.
- The previous release, in the slow tier: built from its commit (cached outside the work tree), a
  database it made (stored motions, a GiST index, a trained and active model) is updated in place;
  every value still reads, queries give the same answers through the kept index and a scan, also
  after rows are added to it and after a REINDEX, and the model is still active."""

import contextlib
import os
import pathlib
import shutil
import subprocess

import psycopg
import pytest

from conftest import ROOT, by_index_and_by_scan, generate_motions

# The previous release, by the commit it was built from (its data-carrying update runs in the slow
# tier); every earlier one's install script is frozen in sql/releases/.
PREVIOUS = ("0.13.0", "610e913")
FROZEN = sorted((ROOT / "sql" / "releases").glob("pg_motion--*.sql"))
# Builds of earlier releases, kept across clones and runs.
CACHE = pathlib.Path(os.environ.get("PGM_RELEASE_CACHE",
                                    pathlib.Path(os.environ.get("XDG_CACHE_HOME", pathlib.Path.home() / ".cache"))
                                    / "pg_motion" / "releases"))
PG_CONFIG = os.environ.get("PG_CONFIG", "/usr/lib/postgresql/15/bin/pg_config")


def pg_config(flag):
    return pathlib.Path(subprocess.run([PG_CONFIG, flag], check=True, capture_output=True, text=True).stdout.strip())


def extension_dirs(what):
    libdir, extdir = pg_config("--pkglibdir"), pg_config("--sharedir") / "extension"
    if not os.access(libdir, os.W_OK) or not os.access(extdir, os.W_OK):
        pytest.skip(f"{what} needs write access to {libdir} and {extdir}")
    return libdir, extdir


@pytest.fixture(scope="module")
def release():
    """The previous release built from its commit (tools/package_commit.sh; cached in CACHE)."""
    version, commit = PREVIOUS
    has_commit = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{commit}^{{commit}}"],
                                capture_output=True).returncode == 0
    if not has_commit:
        pytest.skip(f"this clone lacks commit {commit} (release {version}): clone with its history")
    libdir, extdir = extension_dirs(f"installing release {version} beside this build")
    out = CACHE / commit
    out.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run(["bash", str(ROOT / "tools" / "package_commit.sh"), commit, str(out)], check=True)
    return version, out, libdir, extdir


def replace_file(source, target):
    """Puts `source` at `target` by rename, so a backend that has the old file mapped keeps it."""
    staging = target.with_name(f".{target.name}.new")
    shutil.copyfile(source, staging)
    os.replace(staging, target)


# The extension's objects as the catalog describes them: definitions, settings, rights, comments.
CATALOG = """
SELECT pg_describe_object(d.classid, d.objid, 0) AS object,
       CASE d.classid WHEN 'pg_proc'::regclass THEN pg_get_functiondef(d.objid) END AS definition,
       CASE d.classid WHEN 'pg_proc'::regclass THEN (SELECT proacl::text FROM pg_proc WHERE oid = d.objid)
                      WHEN 'pg_class'::regclass THEN (SELECT relacl::text FROM pg_class WHERE oid = d.objid) END AS acl,
       obj_description(d.objid, d.classid::regclass::name) AS comment
FROM pg_depend d JOIN pg_extension e ON e.oid = d.refobjid
WHERE e.extname = 'pg_motion' AND d.deptype = 'e'
UNION ALL
SELECT 'column ' || c.relname || '.' || a.attname, format_type(a.atttypid, a.atttypmod), NULL,
       col_description(c.oid, a.attnum)
FROM pg_class c JOIN pg_namespace n ON n.oid = c.relnamespace JOIN pg_attribute a ON a.attrelid = c.oid
WHERE n.nspname = 'motion' AND c.relkind = 'r' AND a.attnum > 0 AND NOT a.attisdropped
UNION ALL
SELECT 'config dump', array_to_string(ARRAY(SELECT x::regclass::text FROM unnest(extconfig) x), ','),
       array_to_string(extcondition, ','), NULL
FROM pg_extension WHERE extname = 'pg_motion'
ORDER BY 1
"""

ANSWERS = ("SELECT q.id, array_agg(r.id ORDER BY r.d, r.id) FROM up q, LATERAL (SELECT m.id, m.features <~> q.features d"
           " FROM up m ORDER BY m.features <~> q.features LIMIT 5) r WHERE q.id % 4 = 1 GROUP BY q.id ORDER BY q.id")
# The default model of the whole body as it ranks: its tree, its coordinate weights and its check.
DEFAULT_MODEL = ("SELECT m.coordinate_weights, m.held_out_precision_at_10, m.joint_order, m.joint_weights,"
                 " (SELECT array_agg(n.threshold ORDER BY n.node_id) FROM motion.model_nodes n WHERE n.model_id = 1)"
                 " FROM motion.models m WHERE m.model_id = 1")
# Every query's pairs with a tenth of the rows: the tree's decision (motion_explain's, in every
# release) and the score.
DECISIONS = ("SELECT q.id, m.id, (motion_explain(m.features, q.features)->>'similar')::boolean,"
             " m.features <~> q.features FROM up q, up m WHERE q.id % 4 = 1 AND m.id % 10 = 3 ORDER BY 1, 2")


def load_with_sql(conn, folder, table, per_class, seed):
    """Generated clips into a fresh `table` with nothing but SQL every release has (the bulk
    loader is this release's and calls functions earlier ones lack)."""
    generate_motions.generate(folder, per_class=per_class, seed=seed)
    labels = dict(line.split("\t")[:2] for line in (folder / "labels.tsv").read_text().splitlines()[1:] if line)
    conn.execute(f"CREATE TABLE {table} (id bigserial PRIMARY KEY, name text, label text, fps real, joints real[],"
                 " features motion_features)")
    for path in sorted(folder.glob("*.bvh")):
        conn.execute(f"INSERT INTO {table} (name, label, fps, joints, features)"
                     " SELECT %s, %s, (c).fps, (c).joints, motion_features((c).joints, (c).fps)"
                     " FROM motion_joints_from_bvh(%s) c", (path.stem, labels[path.name], path.read_text()))


def fresh_database(name):
    with psycopg.connect(dbname="postgres", autocommit=True) as admin:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{name}"')


def drop_database(name):
    with psycopg.connect(dbname="postgres", autocommit=True) as admin:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def assert_catalog_of_a_fresh_install(upgraded_catalog, fresh):
    """Installs the current version afresh in database `fresh` and checks that an updated
    extension's catalog (CATALOG's rows) is that one, object for object."""
    fresh_database(fresh)
    with psycopg.connect(dbname=fresh, autocommit=True) as c:
        c.execute("CREATE EXTENSION pg_motion")
        fresh_catalog = c.execute(CATALOG).fetchall()
    missing = sorted(set(fresh_catalog) - set(upgraded_catalog))
    extra = sorted(set(upgraded_catalog) - set(fresh_catalog))
    assert (missing, extra) == ([], []), "the update scripts leave the extension as a fresh install makes it"


@contextlib.contextmanager
def frozen_release(frozen, name):
    """A connection to a fresh database `name` holding the release whose install script is
    `frozen` (sql/releases/), installed with this build's library; the script and the database
    are gone afterwards."""
    version = frozen.stem.split("--")[1]
    _, extdir = extension_dirs(f"installing the frozen script of {version}")
    installed = extdir / frozen.name
    shutil.copyfile(frozen, installed)
    try:
        fresh_database(name)
        with psycopg.connect(dbname=name, autocommit=True) as c:
            c.execute(f"CREATE EXTENSION pg_motion VERSION '{version}'")
            yield c
    finally:
        installed.unlink(missing_ok=True)
        drop_database(name)


@pytest.mark.parametrize("frozen", FROZEN, ids=lambda p: p.stem.split("--")[1])
def test_every_release_updates_to_the_catalog_of_a_fresh_install(database, frozen):
    version = frozen.stem.split("--")[1]
    tag = version.replace(".", "_")
    fresh = f"{database}_fresh_{tag}"
    try:
        with frozen_release(frozen, f"{database}_chain_{tag}") as c:
            c.execute("ALTER EXTENSION pg_motion UPDATE")
            upgraded_catalog = c.execute(CATALOG).fetchall()
            upgraded_default = c.execute(DEFAULT_MODEL).fetchall()
        assert_catalog_of_a_fresh_install(upgraded_catalog, fresh)
        if version == PREVIOUS[0]:
            # The previous release's default model, untouched, becomes the one a fresh install has.
            with psycopg.connect(dbname=fresh, autocommit=True) as c:
                assert upgraded_default == c.execute(DEFAULT_MODEL).fetchall()
    finally:
        drop_database(fresh)


def test_an_update_keeps_a_default_model_its_user_changed(database, tmp_path):
    """Where model 1 no longer holds the weights the previous release installed it with (its
    owner set their own), the update leaves it as it found it: an update changes only what the
    release shipped, never what a user made of it."""
    frozen = ROOT / "sql" / "releases" / f"pg_motion--{PREVIOUS[0]}.sql"
    own = ("SELECT coordinate_weights, held_out_precision_at_10, created_at FROM motion.models"
           " WHERE model_id = 1")
    with frozen_release(frozen, f"{database}_own_default") as c:
        # Every coordinate at the mean weight: the unweighted distance, a valid model's.
        c.execute("UPDATE motion.models SET coordinate_weights = array_fill(8, ARRAY[51]),"
                  " held_out_precision_at_10 = 0.5 WHERE model_id = 1")
        before = c.execute(own).fetchone()
        c.execute("ALTER EXTENSION pg_motion UPDATE")
        assert c.execute(own).fetchone() == before
        # And it still ranks with them: every clip nearest itself.
        load_with_sql(c, tmp_path / "clips", "own", per_class=2, seed=3)
        nearest = c.execute("SELECT q.id, (SELECT m.id FROM own m ORDER BY m.features <~> q.features LIMIT 1)"
                            " FROM own q ORDER BY q.id").fetchall()
        assert nearest and all(q == m for q, m in nearest)


def test_every_earlier_release_is_frozen_and_every_update_has_a_script():
    """Each version an update script starts from has its install script frozen, so that the chain
    test above covers it; a release adds its own when the next one begins (CONTRIBUTING.md)."""
    versions = {p.stem.split("--")[1] for p in FROZEN}
    starts = {p.stem.split("--")[1] for p in (ROOT / "sql").glob("pg_motion--*--*.sql")}
    assert starts <= versions and PREVIOUS[0] in versions


@pytest.mark.slow
def test_a_database_of_the_previous_release_updates_in_place_and_keeps_its_data(database, release, tmp_path):
    version, old, libdir, extdir = release
    tag = version.replace(".", "_")
    upgraded, fresh = f"{database}_from_{tag}", f"{database}_fresh"
    current_library = tmp_path / "pg_motion.so"
    shutil.copyfile(libdir / "pg_motion.so", current_library)
    old_script = extdir / f"pg_motion--{version}.sql"
    fresh_database(upgraded)
    try:
        # The release's library and script, for the backends that start now.
        replace_file(old / "lib" / "pg_motion.so", libdir / "pg_motion.so")
        shutil.copyfile(old / "extension" / f"pg_motion--{version}.sql", old_script)
        with psycopg.connect(dbname=upgraded, autocommit=True) as c:
            c.execute(f"CREATE EXTENSION pg_motion VERSION '{version}'")
            load_with_sql(c, tmp_path / "clips", "up", per_class=5, seed=17)
            c.execute("CREATE INDEX up_features ON up USING gist (features)")
            c.execute("COMMENT ON INDEX up_features IS 'kept by upgrades'")
            c.execute("CALL motion_retrain('up', 'features', 'label', pairs => 300, min_leaf => 3, seed => 4, activate => true)")
            c.execute("CALL motion_retrain('up', 'features', 'label', pairs => 300, min_leaf => 3, seed => 5, activate => true,"
                      " part => 'arms')")
            before = {
                "values": c.execute("SELECT id, motion_features_send(features), features::text FROM up ORDER BY id").fetchall(),
                "answers": c.execute(ANSWERS).fetchall(),
                "decisions": c.execute(DECISIONS).fetchall(),
                "active": c.execute("SELECT model_id, created_at FROM motion.models WHERE is_active AND model_id > 1"
                                    " ORDER BY model_id").fetchall(),
                "nodes": c.execute("SELECT * FROM motion.model_nodes WHERE model_id > 1 ORDER BY model_id, node_id").fetchall(),
            }
    finally:
        replace_file(current_library, libdir / "pg_motion.so")
        old_script.unlink(missing_ok=True)
    try:
        with psycopg.connect(dbname=upgraded, autocommit=True) as c:
            c.execute("ALTER EXTENSION pg_motion UPDATE")
            default = c.execute("SELECT default_version FROM pg_available_extensions WHERE name = 'pg_motion'").fetchone()[0]
            now = c.execute("SELECT extversion FROM pg_extension WHERE extname = 'pg_motion'").fetchone()[0]
            assert now == default != version
            assert c.execute("SELECT id, motion_features_send(features), features::text FROM up ORDER BY id").fetchall() \
                == before["values"]
            # The models it trained stay active (the whole body's and the arms') with their nodes; the
            # other named parts have the default models a fresh install has.
            assert c.execute("SELECT model_id, created_at FROM motion.models WHERE is_active AND model_id > 1"
                             " ORDER BY model_id").fetchall() == before["active"]
            assert c.execute("SELECT * FROM motion.model_nodes WHERE model_id > 1 ORDER BY model_id, node_id").fetchall() \
                == before["nodes"]
            names = [p for (p,) in c.execute("SELECT part FROM motion_part_names()")]
            shipped = c.execute("SELECT model_id, part, is_active, held_out_precision_at_10 >= compared_precision_at_10"
                                " FROM motion.models WHERE model_id < 1 ORDER BY model_id DESC").fetchall()
            assert [(i, p) for i, p, _, _ in shipped] == [(-k, p) for k, p in enumerate(names, start=1)]
            assert [on for _, _, on, _ in shipped] == [better and p != "arms" for _, p, _, better in shipped]
            # The index answers as the scan does, and as the release did: the stored values and the
            # models that rank them are the same, and so is every pair's score.
            answers = by_index_and_by_scan(c, ANSWERS)
            assert answers[0] == answers[1] == before["answers"]
            decisions = c.execute(DECISIONS).fetchall()
            assert decisions == before["decisions"]
            assert any(d[2] for d in decisions) and not all(d[2] for d in decisions)
            # The index is still there, under its name and comment, and holds this release's keys.
            assert c.execute("SELECT obj_description('up_features'::regclass, 'pg_class'),"
                             " (SELECT atttypid::regtype::text FROM pg_attribute WHERE attrelid = 'up_features'::regclass)"
                             ).fetchone() == ("kept by upgrades", "motion_index_key")
            upgraded_catalog = c.execute(CATALOG).fetchall()
            # Rows written after the update go into the index built before it, in this build's
            # leaf layout beside the old leaves: it answers as the scan does, and so does the index
            # REINDEX then builds.
            c.execute("INSERT INTO up (name, label, fps, joints, features)"
                      " SELECT name || ' varied', label, fps, motion_variation(joints, id, id % 2 = 0),"
                      " motion_features(motion_variation(joints, id, id % 2 = 0), fps) FROM up WHERE id % 3 = 0")
            mixed = by_index_and_by_scan(c, ANSWERS)
            assert mixed[0] == mixed[1] and mixed[0] != answers[0]
            c.execute("REINDEX INDEX up_features")
            assert by_index_and_by_scan(c, ANSWERS) == mixed
        assert_catalog_of_a_fresh_install(upgraded_catalog, fresh)
    finally:
        drop_database(upgraded)
        drop_database(fresh)
