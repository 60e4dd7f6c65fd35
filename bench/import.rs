//! The importers alone, in plain Rust: the shared data's files, already decompressed in memory,
//! to canonical joint positions (and, with `--features`, to motion_features), on one thread.
//! What the server's `motion_joints_from_bvh` / `_amc` and the ingest trigger cost a frame,
//! without Postgres around them.
//!
//!     cargo run --release --no-default-features --example import -- [--data ../shared/data]
//!         [--rounds 3] [--features] [--set bvh|amc|exports] [--exports DIR] [--out bench/results]
//!
//! `--exports DIR` adds FBX and glTF: DIR holds Blender's exports of Bandai-2 clips, NAME.fbx and
//! NAME.glb for each, imported beside the same clips' BVH in the same run. The figures in
//! bench/results/import.md are of every 14th clip (208):
//!
//!     $PGM_BLENDER_VENV/bin/python tests/blender_export.py DIR \
//!         $(ls ../shared/data/bandai2/*.bvh.gz | awk 'NR % 14 == 1')
//!
//! Prints frames a second for each set, the best of the rounds (which take turns over the sets);
//! with `--out`, also writes them to `import.md` there.

use std::path::{Path, PathBuf};
use std::time::Instant;

mod shared_files;

use pg_motion::import::{amc, bvh, fbx, gltf};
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

    // Blender's exports and the BVH they were made from, by name.
    let exports: Vec<(String, Vec<u8>, Vec<u8>)> = value("--exports")
        .filter(|_| wanted("exports"))
        .map(|dir| {
            files(Path::new(&dir), ".fbx")
                .into_iter()
                .map(|fbx| {
                    let name = fbx.file_stem().unwrap().to_string_lossy().into_owned();
                    let bvh = gunzip(&data.join("bandai2").join(format!("{name}.bvh.gz")));
                    let glb = std::fs::read(fbx.with_extension("glb")).unwrap();
                    (bvh, std::fs::read(&fbx).unwrap(), glb)
                })
                .collect()
        })
        .unwrap_or_default();

    // The faster reading changes no value: every file imports to the same bits both ways.
    for (i, e) in exports.iter().enumerate() {
        let fast = fbx::import(&e.1, None, None).unwrap();
        let ufbx = fbx::import_reading(&e.1, None, None, fbx::Reading::UFBX).unwrap();
        assert_eq!(
            fast, ufbx,
            "FBX file {i} imports differently read as 0.8.0 read it"
        );
    }
    // Frames of each FBX file, for the line that only reads the files.
    let fbx_frames: Vec<usize> = exports
        .iter()
        .map(|e| fbx::import(&e.1, None, None).unwrap().frames())
        .collect();

    // Each set: its name, its bytes, its files, and the import of file i.
    type Import<'a> = Box<dyn Fn(usize) -> Vec<f32> + 'a>;
    let n = exports.len();
    let fbx_bytes = exports.iter().map(|e| e.1.len()).sum();
    let sets: Vec<(&str, usize, usize, Import)> = vec![
        (
            "BVH (Bandai-2)",
            bvh_texts.iter().map(String::len).sum(),
            bvh_texts.len(),
            Box::new(|i| bvh::import(&bvh_texts[i], None).unwrap().positions),
        ),
        (
            "ASF/AMC (HDM05)",
            amc_texts.iter().map(|(_, a)| a.len()).sum(),
            amc_texts.len(),
            Box::new(|i| {
                amc::import(&amc_texts[i].0, &amc_texts[i].1, 120.0, None)
                    .unwrap()
                    .positions
            }),
        ),
        (
            "BVH (the Bandai-2 clips exported below)",
            exports.iter().map(|e| e.0.len()).sum(),
            n,
            Box::new(|i| bvh::import(&exports[i].0, None).unwrap().positions),
        ),
        (
            "FBX (Blender's exports of those clips)",
            fbx_bytes,
            n,
            Box::new(|i| fbx::import(&exports[i].1, None, None).unwrap().positions),
        ),
        (
            "FBX as 0.8.0 read it (ufbx inflating the arrays and evaluating every node's properties)",
            fbx_bytes,
            n,
            Box::new(|i| {
                fbx::import_reading(&exports[i].1, None, None, fbx::Reading::UFBX)
                    .unwrap()
                    .positions
            }),
        ),
        (
            "FBX, the files read and nothing posed (the share of the FBX import that is reading)",
            fbx_bytes,
            n,
            Box::new(|i| {
                std::hint::black_box(fbx::takes(&exports[i].1).unwrap());
                vec![0.0; fbx_frames[i] * 51]
            }),
        ),
        (
            "glTF, binary (Blender's exports of those clips)",
            exports.iter().map(|e| e.2.len()).sum(),
            n,
            Box::new(|i| {
                gltf::import(&exports[i].2, None, None, None)
                    .unwrap()
                    .positions
            }),
        ),
    ];
    let sets: Vec<_> = sets.into_iter().filter(|s| s.2 > 0).collect();

    // The rounds take turns over the sets, so that a spell of this machine running slower falls
    // on every set alike rather than on whichever was timed then; each set's best round counts.
    let mut best = vec![f64::INFINITY; sets.len()];
    let mut frames = vec![0usize; sets.len()];
    for _ in 0..rounds {
        for (k, (_, _, count, import)) in sets.iter().enumerate() {
            let started = Instant::now();
            frames[k] = 0;
            for i in 0..*count {
                let positions = import(i);
                frames[k] += positions.len() / 51;
                if with_features {
                    let f = MotionFeatures::compute(&positions, 30.0, Default::default()).unwrap();
                    std::hint::black_box(f);
                }
            }
            best[k] = best[k].min(started.elapsed().as_secs_f64());
        }
    }
    let mut report = Vec::new();
    for (k, (name, bytes, count, _)) in sets.iter().enumerate() {
        let line = format!(
            "{name}: {count} files, {:.1} MB, {} frames, {:.3} s, {:.0} frames/s{}",
            *bytes as f64 / 1e6,
            frames[k],
            best[k],
            frames[k] as f64 / best[k],
            if with_features {
                " (with features)"
            } else {
                ""
            }
        );
        println!("{line}");
        report.push(line);
    }
    if let Some(out) = value("--out") {
        let mut text = String::from("# The importers alone\n\n");
        text += &format!(
            "Command: `cargo run --release --no-default-features --example import -- --rounds {rounds}{}{}` \
             (one thread, files decompressed in memory first; best of {rounds} rounds taking turns over the sets).\n\n",
            if with_features { " --features" } else { "" },
            if n > 0 { " --exports DIR" } else { "" }
        );
        if n > 0 {
            text += "DIR: Blender's FBX and glTF exports of Bandai-2 clips (`tests/blender_export.py`, \
                     as `bench/import.rs` says).\n\n";
        }
        for line in &report {
            text += &format!("- {line}\n");
        }
        std::fs::write(Path::new(&out).join("import.md"), text).unwrap();
    }
}
