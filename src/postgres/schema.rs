//! The extension's SQL, written by hand in `sql/`, in the order it must run.

pgrx::extension_sql_file!(
    "../../sql/motion_features_type.sql",
    name = "motion_features_type",
    bootstrap
);
pgrx::extension_sql_file!(
    "../../sql/feature_functions.sql",
    name = "feature_functions",
    requires = ["motion_features_type"]
);
pgrx::extension_sql_file!(
    "../../sql/import_functions.sql",
    name = "import_functions",
    requires = ["feature_functions"]
);
pgrx::extension_sql_file!(
    "../../sql/trigger.sql",
    name = "trigger",
    requires = ["import_functions"]
);
pgrx::extension_sql_file!(
    "../../sql/model_tables.sql",
    name = "model_tables",
    requires = ["trigger"]
);
pgrx::extension_sql_file!(
    "../../sql/loader.sql",
    name = "loader",
    requires = ["model_tables"]
);
pgrx::extension_sql_file!(
    "../../sql/similarity.sql",
    name = "similarity",
    requires = ["model_tables"]
);
pgrx::extension_sql_file!(
    "../../sql/retrain.sql",
    name = "retrain",
    requires = ["similarity"]
);
pgrx::extension_sql_file!(
    "../../sql/default_model.sql",
    name = "default_model",
    requires = ["retrain"]
);
pgrx::extension_sql_file!(
    "../../sql/radius.sql",
    name = "radius",
    requires = ["similarity"]
);
pgrx::extension_sql_file!("../../sql/gist.sql", name = "gist", requires = ["radius"]);
pgrx::extension_sql_file!("../../sql/takes.sql", name = "takes", requires = ["gist"]);
pgrx::extension_sql_file!(
    "../../sql/scale_out.sql",
    name = "scale_out",
    requires = ["retrain", "default_model"]
);
