//! pg_motion: content-based retrieval of 3D human motion capture inside PostgreSQL.
//!
//! - `method`: the paper's method (features, time properties), plain Rust.
//! - `postgres`: the thin pgrx layer (types, functions, error mapping), built with the `pg15`
//!   feature; without it the crate is plain Rust and `cargo test` needs no Postgres.

pub mod error;
pub mod import;
pub mod interrupt;
pub mod limits;
pub mod method;
pub mod rng;

#[cfg(feature = "pg15")]
mod postgres;

#[cfg(feature = "pg15")]
::pgrx::pg_module_magic!(name, version);

#[cfg(test)]
mod source_checks {
    /// Every SPI session the extension opens goes through `src/postgres/spi.rs`, which pins the
    /// search path of the queries run in it.
    #[test]
    fn only_the_spi_module_opens_spi_sessions() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/postgres");
        for entry in std::fs::read_dir(&dir).expect("src/postgres") {
            let path = entry.expect("an entry").path();
            if path.file_name().is_some_and(|n| n == "spi.rs") {
                continue;
            }
            let text = std::fs::read_to_string(&path).expect("a source file");
            for opener in ["Spi::", "SPI_connect"] {
                assert!(
                    !text.contains(opener),
                    "{} opens an SPI session ({opener}) outside spi.rs",
                    path.display()
                );
            }
        }
    }

    /// The module graph has no circles: following `crate::` and `super::` paths (tests aside), no
    /// module depends, directly or through others, on one that depends on it.
    #[test]
    fn modules_depend_on_each_other_one_way() {
        use std::collections::{BTreeMap, BTreeSet};
        let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut files = Vec::new();
        let mut pending = vec![src.clone()];
        while let Some(dir) = pending.pop() {
            for entry in std::fs::read_dir(&dir).expect("a source folder") {
                let path = entry.expect("an entry").path();
                if path.is_dir() {
                    pending.push(path);
                } else if path.extension().is_some_and(|e| e == "rs") {
                    files.push(path);
                }
            }
        }
        let module_of = |path: &std::path::Path| -> String {
            let rel = path.strip_prefix(&src).expect("below src");
            let mut parts: Vec<String> = rel
                .iter()
                .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
                .collect();
            if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
                parts.pop();
            }
            parts.join("::")
        };
        let modules: BTreeSet<String> = files.iter().map(|f| module_of(f)).collect();
        let mut deps: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for file in &files {
            let module = module_of(file);
            let name = file.file_name().unwrap().to_string_lossy().to_string();
            if name == "tests.rs" || name == "test_poses.rs" {
                continue;
            }
            let text = std::fs::read_to_string(file).expect("a source file");
            let code = text.split("#[cfg(test)]\nmod tests").next().unwrap_or("");
            let parent = module.rsplit_once("::").map_or("", |(p, _)| p).to_string();
            let mut found = BTreeSet::new();
            for (prefix, base) in [("crate::", String::new()), ("super::", parent.clone())] {
                for (at, _) in code.match_indices(prefix) {
                    let rest: String = code[at + prefix.len()..]
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                        .collect();
                    let parts: Vec<&str> = rest.split("::").filter(|p| !p.is_empty()).collect();
                    for k in (1..=parts.len()).rev() {
                        let path = parts[..k].join("::");
                        let candidate = if base.is_empty() {
                            path
                        } else {
                            format!("{base}::{path}")
                        };
                        if modules.contains(&candidate) {
                            if candidate != module && !module.starts_with(&format!("{candidate}::"))
                            {
                                found.insert(candidate);
                            }
                            break;
                        }
                    }
                }
            }
            deps.insert(module, found);
        }
        // Depth-first search for a path back to the start, from every module.
        for start in deps.keys() {
            let mut seen = BTreeSet::new();
            let mut stack: Vec<(String, Vec<String>)> = vec![(start.clone(), vec![start.clone()])];
            while let Some((at, path)) = stack.pop() {
                for next in deps.get(&at).into_iter().flatten() {
                    assert!(next != start, "a circle: {} -> {start}", path.join(" -> "));
                    if seen.insert(next.clone()) {
                        let mut longer = path.clone();
                        longer.push(next.clone());
                        stack.push((next.clone(), longer));
                    }
                }
            }
        }
        assert!(deps.len() > 40, "{} modules read", deps.len());
    }
}
