//! The extension's install script: the hand-written parts in `sql/install/`, in the order they must
//! run (`sql/` itself holds the upgrade scripts, where cargo-pgrx installs them from).

pgrx::extension_sql_file!(
    "../../sql/install/motion_features_type.sql",
    name = "motion_features_type",
    bootstrap
);
pgrx::extension_sql_file!(
    "../../sql/install/feature_functions.sql",
    name = "feature_functions",
    requires = ["motion_features_type"]
);
pgrx::extension_sql_file!(
    "../../sql/install/import_functions.sql",
    name = "import_functions",
    requires = ["feature_functions"]
);
pgrx::extension_sql_file!(
    "../../sql/install/trigger.sql",
    name = "trigger",
    requires = ["import_functions"]
);
pgrx::extension_sql_file!(
    "../../sql/install/model_tables.sql",
    name = "model_tables",
    requires = ["trigger"]
);
pgrx::extension_sql_file!(
    "../../sql/install/loader.sql",
    name = "loader",
    requires = ["model_tables"]
);
pgrx::extension_sql_file!(
    "../../sql/install/similarity.sql",
    name = "similarity",
    requires = ["model_tables"]
);
pgrx::extension_sql_file!(
    "../../sql/install/retrain.sql",
    name = "retrain",
    requires = ["similarity"]
);
pgrx::extension_sql_file!(
    "../../sql/install/default_model.sql",
    name = "default_model",
    requires = ["retrain"]
);
pgrx::extension_sql_file!(
    "../../sql/install/radius.sql",
    name = "radius",
    requires = ["similarity"]
);
pgrx::extension_sql_file!(
    "../../sql/install/gist.sql",
    name = "gist",
    requires = ["radius"]
);
pgrx::extension_sql_file!(
    "../../sql/install/takes.sql",
    name = "takes",
    requires = ["gist"]
);
pgrx::extension_sql_file!(
    "../../sql/install/scale_out.sql",
    name = "scale_out",
    requires = ["retrain", "default_model"]
);
