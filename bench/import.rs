//! The importers alone, in plain Rust: the shared data's files, already decompressed in memory,
//! to canonical joint positions (and, with `--features`, to motion_features), on one thread.
//! What the server's `motion_joints_from_bvh` / `_amc` and the ingest trigger cost a frame,
//! without Postgres around them.
//!
//!     cargo run --release --no-default-features --example import -- [--data ../shared/data]
//!         [--rounds 3] [--features] [--set bvh|amc] [--out bench/results]
//!
//! Prints frames a second for each set, the best of the rounds; with `--out`, also writes them
//! to `import.md` there.

use std::path::{Path, PathBuf};
use std::time::Instant;

mod shared_files;

use pg_motion::import::{amc, bvh};
use pg_motion::method::value::features::MotionFeatures;
use shared_files::gunzip;

fn files(dir: &Path, suffix: &str) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(suffix))
        .collect();
    out.sort();
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .map(|i| args[i + 1].clone())
    };
    let data = PathBuf::from(value("--data").unwrap_or_else(|| "../shared/data".into()));
    let rounds: usize = value("--rounds").map_or(3, |r| r.parse().unwrap());
    let with_features = args.iter().any(|a| a == "--features");
    let set = value("--set");
    let wanted = |name: &str| set.as_deref().is_none_or(|s| s == name);

    let bvh_texts: Vec<String> = files(&data.join("bandai2"), ".bvh.gz")
        .into_iter()
        .filter(|_| wanted("bvh"))
        .map(|p| gunzip(&p))
        .collect();
    let hdm = data.join("hdm05");
    let amc_texts: Vec<(String, String)> = files(&hdm, ".amc.gz")
        .into_iter()
        .filter(|_| wanted("amc"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            // HDM_bd_01-01_01_120.amc.gz takes HDM_bd.asf.
            let actor = name.split('_').take(2).collect::<Vec<_>>().join("_");
            let asf = std::fs::read_to_string(hdm.join(format!("{actor}.asf"))).unwrap();
            (asf, gunzip(&p))
        })
        .collect();

    let mut report = Vec::new();
    let mut run =
        |name: &str, bytes: usize, import: &dyn Fn(usize) -> Vec<f32>, count: usize| {
            if count == 0 {
                return;
            }
            let mut best = f64::INFINITY;
            let mut frames = 0usize;
            for _ in 0..rounds {
                let started = Instant::now();
                frames = 0;
                for i in 0..count {
                    let positions = import(i);
                    frames += positions.len() / 51;
                    if with_features {
                        let f =
                            MotionFeatures::compute(&positions, 30.0, Default::default()).unwrap();
                        std::hint::black_box(f);
                    }
                }
                best = best.min(started.elapsed().as_secs_f64());
            }
            let line =
                format!(
            "{name}: {count} files, {:.1} MB, {frames} frames, {best:.3} s, {:.0} frames/s{}",
            bytes as f64 / 1e6,
            frames as f64 / best,
            if with_features { " (with features)" } else { "" }
        );
            println!("{line}");
            report.push(line);
        };
    let bvh_bytes = bvh_texts.iter().map(String::len).sum();
    run(
        "BVH (Bandai-2)",
        bvh_bytes,
        &|i| bvh::import(&bvh_texts[i], None).unwrap().positions,
        bvh_texts.len(),
    );
    let amc_bytes = amc_texts.iter().map(|(_, a)| a.len()).sum();
    run(
        "ASF/AMC (HDM05)",
        amc_bytes,
        &|i| {
            amc::import(&amc_texts[i].0, &amc_texts[i].1, 120.0, None)
                .unwrap()
                .positions
        },
        amc_texts.len(),
    );
    if let Some(out) = value("--out") {
        let mut text = String::from("# The importers alone\n\n");
        text += &format!(
            "Command: `cargo run --release --no-default-features --example import -- --rounds {rounds}{}` \
             (one thread, files decompressed in memory first; best of {rounds} rounds).\n\n",
            if with_features { " --features" } else { "" }
        );
        for line in &report {
            text += &format!("- {line}\n");
        }
        std::fs::write(Path::new(&out).join("import.md"), text).unwrap();
    }
}
