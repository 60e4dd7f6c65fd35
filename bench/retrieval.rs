//! Retrieval quality and speed on the shared data, with honest splits, for five methods in one
//! run: the cascade (tree + trajectory re-ranking), the paper's weighted all-joint baseline,
//! multivariate DTW on body-normalised joint positions, the same over positions and velocities,
//! and a fixed-length embedding with L2.
//!
//!     cargo run --release --no-default-features --example retrieval -- [--data ../shared/data]
//!         [--out bench/results] [--threads 2] [--protocols actors,styles,loo]
//!         [--sample-queries 100]
//!
//! Protocols (`--protocols`):
//! - `actors`: HDM05 leave-one-actor-out (queries from one actor, gallery and training from the
//!   other two, each actor in turn);
//! - `styles`: Bandai-2 cross-style (queries in one style, gallery and training from the others;
//!   `--styles` picks which, default `normal`, the development data's README split);
//! - `loo`: leave one out on each set, every clip a query against all the others, the tree trained
//!   on the other nine tenths (ten folds, clips dealt to them in turn).
//!
//! HDM05 is resampled from 120 to 30 fps first, for every method alike. `--sample-queries N` ranks
//! at most N queries of each Bandai-2 protocol, spread over its classes, for every method alike
//! (DTW over 2,900 clips is most of the run).
//! `--default-model` adds the cascade under a model trained as the installed default is, with
//! motion_retrain's defaults over every development clip of both sets but the fold's queries:
//! how far a user who never retrains is from one who retrains on their own library.
//! `--forest N` (with `--default-model`) adds N such trees grown from consecutive seeds, deciding
//! by majority (`forest_score`): a prototype the extension does not have, for measuring whether
//! several trees would rank better than one. `--weight-power P` learns every model's coordinate
//! weights with power P instead of `ranking::WEIGHT_POWER`, `--voters N` grows every model's tree
//! on the votes of N trees instead of `tree::VOTERS` (1: on the labels).
//!
//! `--part NAME` (a name of `motion_part_names()`, or joints joined by `+`) restricts every method
//! to a part of the body: the cascade's models are trained for the part (`motion_retrain(...,
//! part => NAME)`), `Untrained` is the part's ranking before any training, and DTW, the embedding
//! and the all-joint baseline see the part's coordinates alone. The `halves` protocol asks with
//! the clips of one actor (HDM05) or style (Bandai-2), as `actors` and `styles` do, against clips
//! stitched from the other actors' or styles' clips at the root, the upper body (chest, head, arms) of one clip on the root and legs of a clip
//! of another class; a gallery clip is relevant when the half `--judge upper|lower` names (by
//! default the half of the part: lower for a part of the legs alone, else upper) is of the query's
//! class. Models learn from the other actors' whole clips.
//! `--tracked` adds the queries as three tracked points (`method::tracked`): each query clip's
//! head and wrists alone, every other joint NaN, against the same whole-body galleries (with
//! `--part head_hands`, beside the part query that sees the whole body's frame).
//! Writes `retrieval.json` (every number) into the output folder.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod baselines;
mod shared_files;

use baselines::{
    embedding, keep, l2, position_dtw, positions_and_velocities, positions_for_dtw, velocity_dtw,
};
use pg_motion::import::{amc, bvh, resample::resample};
use pg_motion::method::coding::skeleton::{JOINT_COUNT, VALUES_PER_FRAME};
use pg_motion::method::distance::cascade::{all_joint_distance, walk};
use pg_motion::method::parts::Part;
use pg_motion::method::tracked::TRACKED;
use pg_motion::method::tree::{train, Model, TrainOptions, TrainParams};
use pg_motion::method::value::features::MotionFeatures;
use pg_motion::method::value::trajectory::SAMPLE_WIDTH;
use pg_motion::method::value::view::FeaturesView;
use shared_files::gunzip;

struct Clip {
    label: String,
    group: String,
    /// The joint positions at 30 fps (`VALUES_PER_FRAME` a frame), for stitching clips.
    values: Vec<f32>,
    view: FeaturesView<'static>,
    /// With `--tracked`: the clip's head and wrists alone, as a query of three tracked points.
    tracked: Option<FeaturesView<'static>>,
    positions: Vec<f32>,
    /// Positions with velocities, for `velocity_dtw`.
    motion: Vec<f32>,
    embedding: Vec<f32>,
}

fn tsv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split('\t')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split('\t').map(str::to_string))
                .collect()
        })
        .collect()
}

fn clip(values: Vec<f32>, fps: f32, label: &str, group: &str) -> Clip {
    let (values, fps) = if fps > 31.0 {
        (
            resample(&values, VALUES_PER_FRAME, fps, 30.0).unwrap(),
            30.0,
        )
    } else {
        (values, fps)
    };
    let f = MotionFeatures::compute(&values, fps, Default::default()).unwrap();
    let tracked = tracked_wanted().then(|| {
        let mut points = values.clone();
        for frame in points.chunks_exact_mut(VALUES_PER_FRAME) {
            for j in (0..JOINT_COUNT).filter(|j| !TRACKED.contains(j)) {
                frame[j * 3..j * 3 + 3].fill(f32::NAN);
            }
        }
        FeaturesView::owned(MotionFeatures::compute(&points, fps, Default::default()).unwrap())
    });
    // The baselines see the part's coordinates alone (all 51 for the whole body).
    let inside = coordinates();
    let positions = positions_for_dtw(&values);
    let motion = positions_and_velocities(&positions, fps, velocity_seconds());
    Clip {
        label: label.to_string(),
        group: group.to_string(),
        view: FeaturesView::owned(f),
        tracked,
        motion: keep(&motion, &[inside, inside].concat()),
        positions: keep(&positions, &inside),
        embedding: keep(&embedding(&values), &inside),
        values,
    }
}

/// The word after `name` on the command line, if it is there.
fn arg_value(name: &str) -> Option<String> {
    let mut args = std::env::args().skip_while(|a| a != name);
    args.next()?;
    args.next()
}

/// `--part NAME`: the part every method is restricted to.
fn part() -> Option<Part> {
    static PART: std::sync::OnceLock<Option<Part>> = std::sync::OnceLock::new();
    *PART.get_or_init(|| {
        arg_value("--part")
            .map(|p| Part::parse(&p).expect("--part takes a part's name or joints joined by +"))
    })
}

/// The trajectory coordinates the baselines compare: the part's, or all.
fn coordinates() -> [bool; SAMPLE_WIDTH] {
    part().map_or([true; SAMPLE_WIDTH], |p| p.coordinates())
}

/// Coordinates a frame of `Clip::positions` holds (asked once per DTW pair, so worked out once).
fn width() -> usize {
    static WIDTH: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *WIDTH.get_or_init(|| coordinates().iter().filter(|&&c| c).count())
}

/// `--judge upper|lower`: which half of a stitched clip its label is; by default the part's.
fn judge_lower() -> bool {
    match arg_value("--judge") {
        Some(half) => half == "lower",
        None => part().is_some_and(|p| {
            let legs = Part::named("legs").unwrap().bits();
            p.bits() & !(legs | 1) == 0
        }),
    }
}

/// A clip of `upper`'s upper body carried onto `lower`'s root, with `lower`'s root and legs,
/// labelled by the half `judge_lower` names. It lasts as long as the longer of the two and the
/// shorter is resampled to that length, so both halves are whole actions of their classes, and the
/// gallery is the same whichever half judges it. In each frame the upper body is turned about the
/// vertical through the root so that its hips would face as `lower`'s do: it moves relative to the
/// legs as it moved relative to its own.
fn stitched(upper: &Clip, lower: &Clip) -> Clip {
    use pg_motion::method::coding::skeleton::{LHIP, RHIP};
    use pg_motion::method::value::trajectory::resample_rows;
    let top = Part::named("upper_body").unwrap();
    let frames = upper.values.len().max(lower.values.len()) / VALUES_PER_FRAME;
    let upper_values = resample_rows(&upper.values, VALUES_PER_FRAME, frames);
    let lower_values = resample_rows(&lower.values, VALUES_PER_FRAME, frames);
    let mut values = lower_values.clone();
    // The heading of a frame's hips: the angle of lhip - rhip in the ground plane (x, z).
    let heading = |v: &[f32]| {
        let (x, z) = (v[3 * LHIP] - v[3 * RHIP], v[3 * LHIP + 2] - v[3 * RHIP + 2]);
        z.atan2(x)
    };
    for f in 0..frames {
        let at = f * VALUES_PER_FRAME;
        let (u, l) = (
            &upper_values[at..at + VALUES_PER_FRAME],
            &lower_values[at..at + VALUES_PER_FRAME],
        );
        let (sin, cos) = (heading(l) - heading(u)).sin_cos();
        for j in (0..JOINT_COUNT).filter(|&j| top.has(j)) {
            let (x, y, z) = (u[3 * j] - u[0], u[3 * j + 1] - u[1], u[3 * j + 2] - u[2]);
            values[at + 3 * j] = l[0] + x * cos - z * sin;
            values[at + 3 * j + 1] = l[1] + y;
            values[at + 3 * j + 2] = l[2] + x * sin + z * cos;
        }
    }
    let label = if judge_lower() {
        &lower.label
    } else {
        &upper.label
    };
    clip(values, 30.0, label, &lower.group)
}

/// The stitched gallery of `clips`: each clip's upper body on the legs of a clip of the same
/// actor (or style) and another class, a third of the actor's clips along (then onwards to the next of
/// another class), so that partners vary.
fn stitched_clips(clips: &[Clip]) -> Vec<Clip> {
    let mut out = Vec::new();
    let groups: std::collections::BTreeSet<&str> = clips.iter().map(|c| c.group.as_str()).collect();
    for group in groups {
        let own: Vec<&Clip> = clips.iter().filter(|c| c.group == group).collect();
        let n = own.len();
        for (i, upper) in own.iter().enumerate() {
            let partner = (0..n)
                .map(|t| own[(i + n / 3 + t) % n])
                .find(|c| c.label != upper.label)
                .expect("an actor with clips of two classes");
            out.push(stitched(upper, partner));
        }
    }
    out
}

fn load_hdm05(dir: &Path) -> Vec<Clip> {
    let mut out = Vec::new();
    let mut skeletons = BTreeMap::new();
    for row in tsv(&dir.join("clips.tsv")) {
        let asf = skeletons
            .entry(row["skeleton"].clone())
            .or_insert_with(|| std::fs::read_to_string(dir.join(&row["skeleton"])).unwrap())
            .clone();
        let c = amc::import(&asf, &gunzip(&dir.join(&row["file"])), 120.0, None).unwrap();
        out.push(clip(c.positions, c.fps, &row["class"], &row["actor"]));
    }
    out
}

fn load_bandai(dir: &Path) -> Vec<Clip> {
    tsv(&dir.join("clips.tsv"))
        .iter()
        .map(|row| {
            let c = bvh::import(&gunzip(&dir.join(&row["file"])), None).unwrap();
            clip(c.positions, c.fps, &row["class"], &row["style"])
        })
        .collect()
}

#[derive(Default, Clone, serde::Serialize)]
struct Quality {
    p_at_1: f64,
    p_at_10: f64,
    map: f64,
    queries: usize,
}

fn average_precision(scores: &[(f64, bool)]) -> (f64, f64, f64) {
    let mut s = scores.to_vec();
    s.sort_by(|a, b| a.0.total_cmp(&b.0));
    let relevant = s.iter().filter(|x| x.1).count();
    let mut hits = 0;
    let mut ap = 0.0;
    for (rank, &(_, rel)) in s.iter().enumerate() {
        if rel {
            hits += 1;
            ap += hits as f64 / (rank + 1) as f64;
        }
    }
    let p1 = if s[0].1 { 1.0 } else { 0.0 };
    let p10 = s.iter().take(10).filter(|x| x.1).count() as f64 / 10.0f64.min(s.len() as f64);
    (
        p1,
        p10,
        if relevant > 0 {
            ap / relevant as f64
        } else {
            0.0
        },
    )
}

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Debug, serde::Serialize)]
enum Method {
    Cascade,
    DefaultModel,
    AllJoint,
    PositionDtw,
    VelocityDtw,
    Embedding,
    /// The cascade with the fold's tree but uniform coordinate weights (`--uniform`).
    Uniform,
    /// The default-like model with uniform coordinate weights (`--uniform --default-model`).
    DefaultUniform,
    /// The part's ranking before any training (`--part`): every pair accepted, ranked by the
    /// trajectory of its joints, uniformly weighted.
    Untrained,
    /// The query as three tracked points (`--tracked`), by their trajectory in their own frame.
    Tracked,
    /// A forest of default-like trees (`--forest N --default-model`), by majority vote.
    DefaultForest,
}

const ALL_METHODS: [Method; 5] = [
    Method::Cascade,
    Method::AllJoint,
    Method::PositionDtw,
    Method::VelocityDtw,
    Method::Embedding,
];

/// `--velocity-seconds`, for choosing `baselines::VELOCITY_SECONDS`.
fn velocity_seconds() -> f32 {
    arg_value("--velocity-seconds")
        .map(|v| v.parse().expect("--velocity-seconds takes seconds"))
        .unwrap_or(baselines::VELOCITY_SECONDS)
}

/// The methods of this run (`--skip-dtw` leaves the two slowest out, for tuning runs only;
/// `--default-model` adds the cascade under a default-like model).
fn methods() -> Vec<Method> {
    let skip_dtw = std::env::args().any(|a| a == "--skip-dtw");
    let mut out: Vec<Method> = ALL_METHODS
        .iter()
        .copied()
        .filter(|m| !(skip_dtw && matches!(m, Method::PositionDtw | Method::VelocityDtw)))
        .collect();
    if default_model_wanted() {
        out.insert(1, Method::DefaultModel);
        if forest_size() > 0 {
            out.insert(2, Method::DefaultForest);
        }
    }
    if part().is_some() {
        out.insert(1, Method::Untrained);
    }
    if tracked_wanted() {
        out.insert(1, Method::Tracked);
    }
    if std::env::args().any(|a| a == "--uniform") {
        out.insert(1, Method::Uniform);
        if default_model_wanted() {
            out.insert(3, Method::DefaultUniform);
        }
    }
    out
}

fn tracked_wanted() -> bool {
    std::env::args().any(|a| a == "--tracked")
}

fn default_model_wanted() -> bool {
    std::env::args().any(|a| a == "--default-model")
}

/// `--forest N`: with `--default-model`, also N default-like trees grown from seeds `--seed`,
/// `--seed` + 1, ... (0: none).
fn forest_size() -> u64 {
    arg_value("--forest")
        .map(|v| v.parse().expect("--forest takes a number of trees"))
        .unwrap_or(0)
}

/// How a forest of trees would score a pair: accepted when most of its trees accept it, then
/// ranked by the first tree's weighted trajectory distance (as `<~>` ranks, `t / (1 + t)`);
/// rejected pairs after every accepted one, by how few trees accepted them. Each joint's distance
/// is computed once for all the trees (the walk's comparison, `d_j <= threshold`), as a forest in
/// the extension would. A prototype for measuring, not a method of the extension.
fn forest_score(forest: &[Model], q: &FeaturesView, g: &FeaturesView) -> f64 {
    use pg_motion::method::distance::joint::joint_distance;
    use pg_motion::method::distance::trajectory::trajectory_distance_weighted;
    use pg_motion::method::value::trajectory::QUANTUM;
    let mut distances = [None; 16];
    let mut votes = 0;
    for model in forest {
        let mut at = 0;
        while let Some(joint) = model.nodes[at].joint {
            let d = *distances[joint].get_or_insert_with(|| joint_distance(q, g, joint));
            let node = &model.nodes[at];
            at = if d <= node.threshold {
                node.similar
            } else {
                node.dissimilar
            } as usize;
        }
        votes += usize::from(model.nodes[at].accepted);
    }
    if 2 * votes > forest.len() {
        let t = trajectory_distance_weighted(
            q.trajectory(),
            g.trajectory(),
            QUANTUM,
            &forest[0].coordinates,
        );
        t / (1.0 + t)
    } else {
        2.0 - votes as f64 / forest.len() as f64
    }
}

struct Fold<'a> {
    queries: Vec<&'a Clip>,
    /// Ranked for each query, the query itself left out (leave-one-out galleries hold it).
    gallery: Vec<&'a Clip>,
    /// Whether the queries are in the gallery (leave one out).
    queries_in_gallery: bool,
    model: Model,
    /// With `--default-model`: trained on every development clip but the queries.
    default_model: Option<Model>,
    weights: [f64; 16],
    /// The fold's model with uniform coordinate weights: what the learnt ones add.
    uniform: Model,
    /// The same of the default-like model.
    default_uniform: Option<Model>,
    /// With `--part`: the part's untrained model.
    untrained: Option<Model>,
    /// With `--tracked`: the model tracked queries compare by (every pair accepted).
    tracked: Option<Model>,
    /// With `--forest N --default-model`: N default-like trees.
    default_forest: Vec<Model>,
}

fn score(method: Method, fold: &Fold, q: &Clip, g: &Clip) -> f64 {
    match method {
        Method::Cascade => {
            pg_motion::method::distance::cascade::score(&fold.model, &q.view, &g.view).unwrap()
        }
        Method::DefaultModel => {
            let model = fold.default_model.as_ref().expect("--default-model");
            pg_motion::method::distance::cascade::score(model, &q.view, &g.view).unwrap()
        }
        Method::AllJoint => all_joint_distance(&fold.weights, &q.view, &g.view),
        Method::PositionDtw => position_dtw(&q.positions, &g.positions, width()),
        Method::VelocityDtw => velocity_dtw(&q.motion, &g.motion, width()),
        Method::Untrained => {
            let model = fold.untrained.as_ref().expect("--part");
            pg_motion::method::distance::cascade::score(model, &q.view, &g.view).unwrap()
        }
        Method::Tracked => {
            let model = fold.tracked.as_ref().expect("--tracked");
            let query = q.tracked.as_ref().expect("--tracked");
            pg_motion::method::distance::cascade::score(model, query, &g.view).unwrap()
        }
        Method::Embedding => l2(&q.embedding, &g.embedding),
        Method::DefaultForest => forest_score(&fold.default_forest, &q.view, &g.view),
        Method::DefaultUniform => {
            let model = fold.default_uniform.as_ref().expect("--default-model");
            pg_motion::method::distance::cascade::score(model, &q.view, &g.view).unwrap()
        }
        Method::Uniform => {
            pg_motion::method::distance::cascade::score(&fold.uniform, &q.view, &g.view).unwrap()
        }
    }
}

#[derive(Default, serde::Serialize)]
struct FoldResult {
    name: String,
    queries: usize,
    gallery: usize,
    train_seconds: f64,
    tree_leaves: usize,
    held_out_accuracy: f64,
    joint_order: Vec<String>,
    quality: BTreeMap<String, Quality>,
    /// Per method, the mean average precision of each class's queries (which classes a method
    /// ranks worse than another).
    map_by_class: BTreeMap<String, BTreeMap<String, f64>>,
    /// How many of the fold's queries each class has (what weighs each class in the mAP).
    queries_by_class: BTreeMap<String, usize>,
    /// Per class: recall and precision of the set the tree calls similar (Table 3).
    accepted_recall: BTreeMap<String, f64>,
    accepted_precision: BTreeMap<String, f64>,
    /// Mean joint comparisons per candidate the cascade made (the all-joint baseline makes 16).
    cascade_joint_comparisons: f64,
    cascade_accepted_share: f64,
}

/// One query's figures: P@1, P@10 and AP per method; per class, the tree's true positives,
/// accepted and relevant candidates; joint comparisons; accepted candidates.
type QueryResult = (
    Vec<[f64; 3]>,
    BTreeMap<String, (usize, usize, usize)>,
    usize,
    usize,
);

fn run_fold(
    name: &str,
    fold: &Fold,
    threads: usize,
    train_seconds: f64,
    trained: &pg_motion::method::tree::Trained,
) -> FoldResult {
    let per_query: Vec<QueryResult> = std::thread::scope(|s| {
        let chunks: Vec<Vec<&Clip>> = (0..threads)
            .map(|t| {
                fold.queries
                    .iter()
                    .skip(t)
                    .step_by(threads)
                    .copied()
                    .collect()
            })
            .collect();
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|qs| {
                s.spawn(move || {
                    let mut out = Vec::new();
                    for q in qs {
                        let mut metrics = Vec::new();
                        for &m in &methods() {
                            let scores: Vec<(f64, bool)> = fold
                                .gallery
                                .iter()
                                .filter(|g| !std::ptr::eq(**g, q))
                                .map(|g| (score(m, fold, q, g), g.label == q.label))
                                .collect();
                            let (a, b, c) = average_precision(&scores);
                            metrics.push([a, b, c]);
                        }
                        // The set the tree calls similar.
                        let mut per_class = BTreeMap::new();
                        let (mut visits, mut accepted_total) = (0usize, 0usize);
                        let (mut tp, mut acc, mut rel) = (0, 0, 0);
                        for g in fold.gallery.iter().filter(|g| !std::ptr::eq(**g, q)) {
                            let w = walk(&fold.model, &q.view, &g.view).unwrap();
                            visits += w.visits.len();
                            let same = g.label == q.label;
                            if w.accepted {
                                acc += 1;
                                accepted_total += 1;
                                if same {
                                    tp += 1;
                                }
                            }
                            if same {
                                rel += 1;
                            }
                        }
                        per_class.insert(q.label.clone(), (tp, acc, rel));
                        out.push((metrics, per_class, visits, accepted_total));
                    }
                    out
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let n = per_query.len() as f64;
    let mut quality = BTreeMap::new();
    for (k, m) in methods().iter().enumerate() {
        let sum = per_query.iter().fold([0.0; 3], |acc, (ms, ..)| {
            [acc[0] + ms[k][0], acc[1] + ms[k][1], acc[2] + ms[k][2]]
        });
        quality.insert(
            format!("{m:?}"),
            Quality {
                p_at_1: sum[0] / n,
                p_at_10: sum[1] / n,
                map: sum[2] / n,
                queries: per_query.len(),
            },
        );
    }
    // Each query's class is the one key of its `per_class`.
    let mut queries_by_class: BTreeMap<String, usize> = BTreeMap::new();
    for (_, pc, ..) in &per_query {
        for label in pc.keys() {
            *queries_by_class.entry(label.clone()).or_default() += 1;
        }
    }
    let mut map_by_class: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
    for (k, m) in methods().iter().enumerate() {
        let mut sums: BTreeMap<String, f64> = BTreeMap::new();
        for (ms, pc, ..) in &per_query {
            for label in pc.keys() {
                *sums.entry(label.clone()).or_default() += ms[k][2];
            }
        }
        map_by_class.insert(
            format!("{m:?}"),
            sums.into_iter()
                .map(|(label, sum)| {
                    let n = queries_by_class[&label];
                    (label, sum / n as f64)
                })
                .collect(),
        );
    }
    let mut counts: BTreeMap<String, (usize, usize, usize)> = BTreeMap::new();
    for (_, pc, ..) in &per_query {
        for (label, (tp, acc, rel)) in pc {
            let e = counts.entry(label.clone()).or_default();
            e.0 += tp;
            e.1 += acc;
            e.2 += rel;
        }
    }
    let pairs = n * (fold.gallery.len() - usize::from(fold.queries_in_gallery)) as f64;
    FoldResult {
        name: name.to_string(),
        queries: fold.queries.len(),
        gallery: fold.gallery.len(),
        train_seconds,
        tree_leaves: fold.model.leaves(),
        held_out_accuracy: trained.held_out_accuracy,
        joint_order: fold
            .model
            .joint_order_names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        quality,
        map_by_class,
        queries_by_class,
        accepted_recall: counts
            .iter()
            .map(|(k, v)| (k.clone(), v.0 as f64 / v.2.max(1) as f64))
            .collect(),
        accepted_precision: counts
            .iter()
            .map(|(k, v)| (k.clone(), v.0 as f64 / v.1.max(1) as f64))
            .collect(),
        cascade_joint_comparisons: per_query.iter().map(|x| x.2).sum::<usize>() as f64 / pairs,
        cascade_accepted_share: per_query.iter().map(|x| x.3).sum::<usize>() as f64 / pairs,
    }
}

/// `n` items spread evenly over `items` (which are listed class by class, so the first `n` would
/// be one or two classes only and time an unrepresentative walk of the tree).
fn spread<'a>(items: &[&'a Clip], n: usize) -> Vec<&'a Clip> {
    let n = n.min(items.len());
    (0..n).map(|k| items[k * items.len() / n]).collect()
}

/// Rounds of timing: every method is timed once a round, in turn, and keeps its fastest round
/// (the machine is shared, and interleaving keeps a slow spell from landing on one method only).
const TIMING_ROUNDS: usize = 5;

/// Seconds per query of each method over `n` gallery clips spread over every class, one thread,
/// the same queries (also spread over every class) for every method.
fn timing(fold: &Fold, n: usize, queries: usize) -> BTreeMap<String, f64> {
    let gallery = spread(&fold.gallery, n);
    let qs = spread(&fold.queries, queries);
    let mut out: BTreeMap<String, f64> = BTreeMap::new();
    for _ in 0..TIMING_ROUNDS {
        for &m in &methods() {
            let start = Instant::now();
            let mut sink = 0.0;
            for q in &qs {
                for g in &gallery {
                    sink += score(m, fold, q, g);
                }
            }
            std::hint::black_box(sink);
            let seconds = start.elapsed().as_secs_f64() / qs.len() as f64;
            let best = out.entry(format!("{m:?}")).or_insert(f64::INFINITY);
            *best = best.min(seconds);
        }
    }
    out
}

/// Nanoseconds per call of each building block, over every pair of the first 60 clips: passes
/// over all the pairs repeat for half a second at least (a shorter measurement drifts by a
/// quarter on this machine), and the fastest pass counts.
fn micro(clips: &[Clip]) {
    use pg_motion::method::distance::joint::*;
    use pg_motion::method::distance::trajectory::trajectory_distance;
    let c: Vec<&Clip> = clips.iter().take(60).collect();
    let pairs = (c.len() * c.len()) as f64;
    let time = |name: &str, f: &dyn Fn(&Clip, &Clip) -> f64| {
        let started = Instant::now();
        let (mut sink, mut fastest) = (0.0, f64::INFINITY);
        while started.elapsed().as_secs_f64() < 0.5 {
            let pass = Instant::now();
            for a in &c {
                for b in &c {
                    sink += f(a, b);
                }
            }
            fastest = fastest.min(pass.elapsed().as_secs_f64());
        }
        std::hint::black_box(sink);
        eprintln!("{name}: {:.0} ns", fastest * 1e9 / pairs);
    };
    time("code_dtw (1 joint)", &|a, b| {
        code_dtw(
            a.view.codes(3),
            b.view.codes(3),
            band(a.view.codes(3).len()),
            u32::MAX,
        ) as f64
    });
    time("joint_trajectory_distance (1 joint)", &|a, b| {
        joint_trajectory_distance(a.view.trajectory(), b.view.trajectory(), 3, 0.025)
    });
    time("joint_distance (1 joint)", &|a, b| {
        joint_distance(&a.view, &b.view, 3)
    });
    time("joint_lower_bound (1 joint)", &|a, b| {
        joint_lower_bound(&a.view, &b.view, 3)
    });
    time("trajectory_distance (all joints)", &|a, b| {
        trajectory_distance(a.view.trajectory(), b.view.trajectory(), 0.025)
    });
    time("position_dtw (baseline)", &|a, b| {
        position_dtw(&a.positions, &b.positions, width())
    });
}

/// One fold of a protocol: who asks, who is ranked, who the tree learns from.
struct FoldSpec<'a> {
    name: String,
    queries: Vec<&'a Clip>,
    gallery: Vec<&'a Clip>,
    training: Vec<&'a Clip>,
    /// The clips a default-like model must not learn from: the fold's queries, all of them
    /// where only a sample is ranked.
    held_back: Vec<&'a Clip>,
    queries_in_gallery: bool,
    /// Whether this fold is timed (the first of each protocol).
    timed: bool,
}

/// Leave-one-out folds: clips dealt to them in turn.
const LOO_FOLDS: usize = 10;

/// The folds of `set` under each protocol asked for.
fn fold_specs<'a>(
    set: &str,
    clips: &'a [Clip],
    stitched: &'a [Clip],
    protocols: &[String],
    styles: &[String],
    sample_queries: usize,
) -> Vec<FoldSpec<'a>> {
    let all: Vec<&Clip> = clips.iter().collect();
    // At most `sample_queries` per protocol on Bandai-2, spread over the classes.
    let sample = |qs: Vec<&'a Clip>, folds: usize| -> Vec<&'a Clip> {
        if set == "hdm05" || sample_queries == 0 {
            qs
        } else {
            spread(&qs, sample_queries.div_ceil(folds))
        }
    };
    let mut out = Vec::new();
    let cross = if set == "hdm05" { "actors" } else { "styles" };
    let groups: Vec<String> = if set == "hdm05" {
        vec!["bd".into(), "bk".into(), "dg".into()]
    } else {
        styles.to_vec()
    };
    if protocols.iter().any(|p| p == cross) {
        for (k, group) in groups.iter().enumerate() {
            let held: Vec<&Clip> = all.iter().copied().filter(|c| &c.group == group).collect();
            let rest: Vec<&Clip> = all.iter().copied().filter(|c| &c.group != group).collect();
            out.push(FoldSpec {
                name: format!("{set}-{cross}:{group}"),
                queries: sample(held.clone(), groups.len()),
                gallery: rest.clone(),
                training: rest,
                held_back: held,
                queries_in_gallery: false,
                timed: k == 0,
            });
        }
    }
    if protocols.iter().any(|p| p == "halves") {
        for (k, group) in groups.iter().enumerate() {
            let held: Vec<&Clip> = all.iter().copied().filter(|c| &c.group == group).collect();
            out.push(FoldSpec {
                name: format!("{set}-halves:{group}"),
                queries: sample(held.clone(), groups.len()),
                gallery: stitched.iter().filter(|c| &c.group != group).collect(),
                training: all.iter().copied().filter(|c| &c.group != group).collect(),
                held_back: held,
                queries_in_gallery: false,
                timed: k == 0,
            });
        }
    }
    if protocols.iter().any(|p| p == "loo") {
        for k in 0..LOO_FOLDS {
            let held: Vec<&Clip> = all.iter().copied().skip(k).step_by(LOO_FOLDS).collect();
            let training: Vec<&Clip> = all
                .iter()
                .copied()
                .enumerate()
                .filter(|(i, _)| i % LOO_FOLDS != k)
                .map(|(_, c)| c)
                .collect();
            out.push(FoldSpec {
                name: format!("{set}-loo:{k}"),
                queries: sample(held.clone(), LOO_FOLDS),
                gallery: all.clone(),
                training,
                held_back: held,
                queries_in_gallery: true,
                timed: false,
            });
        }
    }
    out
}

/// `model` with uniform coordinate weights (over its part's coordinates, for a part's model).
fn uniform_weights(model: &Model) -> Model {
    use pg_motion::method::distance::trajectory::CoordinateWeights;
    Model {
        coordinates: model.part.map_or(CoordinateWeights::UNIFORM, |p| {
            CoordinateWeights::within(&p.coordinates())
        }),
        ..model.clone()
    }
}

fn labels_of(clips: &[&Clip]) -> Vec<u32> {
    let mut ids = BTreeMap::new();
    clips
        .iter()
        .map(|c| {
            let k = ids.len() as u32;
            *ids.entry(c.label.clone()).or_insert(k)
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let opt = |name: &str, default: &str| -> String {
        arg_value(name).unwrap_or_else(|| default.to_string())
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let data = PathBuf::from(opt("--data", root.join("../shared/data").to_str().unwrap()));
    let out = PathBuf::from(opt("--out", root.join("bench/results").to_str().unwrap()));
    let threads: usize = opt("--threads", "2").parse().unwrap();
    let styles: Vec<String> = opt("--styles", "normal")
        .split(',')
        .map(str::to_string)
        .collect();
    let sets: Vec<String> = opt("--sets", "hdm05,bandai2")
        .split(',')
        .map(str::to_string)
        .collect();
    let timing_queries: usize = opt("--timing-queries", "20").parse().unwrap();
    let protocols: Vec<String> = opt("--protocols", "actors,styles,loo")
        .split(',')
        .map(str::to_string)
        .collect();
    let sample_queries: usize = opt("--sample-queries", "0").parse().unwrap();
    let number = |name: &str| opt(name, "").parse::<f64>().ok();
    let mut params = TrainParams::from_options(&TrainOptions {
        r: number("--r").map(|v| v as i64),
        pairs: number("--pairs").map(|v| v as i64),
        min_leaf: number("--min-leaf").map(|v| v as i64),
        max_depth: number("--max-depth").map(|v| v as i64),
        accept_share: number("--accept-share"),
        threshold_slack: number("--threshold-slack"),
        part: part(),
        seed: number("--seed").map(|v| v as i64),
    })
    .expect("training options in range");
    if let Some(power) = number("--weight-power") {
        params.weight_power = power;
    }
    if let Some(voters) = number("--voters") {
        params.voters = voters as usize;
    }
    if !data.is_dir() {
        eprintln!("skipped: {} is absent", data.display());
        return;
    }
    if args.iter().any(|a| a == "--micro") {
        micro(&load_hdm05(&data.join("hdm05")));
        return;
    }
    let started = Instant::now();
    let mut folds_out = Vec::new();
    let mut timings = BTreeMap::new();
    let loaded: Vec<(String, Vec<Clip>)> = sets
        .iter()
        .map(|set| {
            let t = Instant::now();
            let clips = if set == "hdm05" {
                load_hdm05(&data.join("hdm05"))
            } else {
                load_bandai(&data.join("bandai2"))
            };
            eprintln!(
                "{set}: {} clips loaded in {:.1} s",
                clips.len(),
                t.elapsed().as_secs_f64()
            );
            (set.clone(), clips)
        })
        .collect();
    for (set, clips) in &loaded {
        let stitched = if protocols.iter().any(|p| p == "halves") {
            stitched_clips(clips)
        } else {
            Vec::new()
        };
        for spec in fold_specs(set, clips, &stitched, &protocols, &styles, sample_queries) {
            let views: Vec<FeaturesView> = spec.training.iter().map(|c| c.view.clone()).collect();
            let t = Instant::now();
            let trained = train(&views, &labels_of(&spec.training), &params).unwrap();
            let train_seconds = t.elapsed().as_secs_f64();
            let weights = trained.model.joint_weights();
            // Both sets, as the installed default is trained, but this fold's queries (gathered
            // only where a default-like model is asked for).
            let rest: Vec<&Clip> = if default_model_wanted() {
                loaded
                    .iter()
                    .flat_map(|(_, cs)| cs.iter())
                    .filter(|c| !spec.held_back.iter().any(|q| std::ptr::eq(*q, *c)))
                    .collect()
            } else {
                Vec::new()
            };
            let rest_views: Vec<FeaturesView> = rest.iter().map(|c| c.view.clone()).collect();
            let default_like = |seed: u64| {
                let mut p = params;
                p.grow.seed = seed;
                train(&rest_views, &labels_of(&rest), &p).unwrap().model
            };
            let default_model = default_model_wanted().then(|| default_like(params.grow.seed));
            let default_forest: Vec<Model> = if default_model_wanted() {
                (0..forest_size())
                    .map(|k| default_like(params.grow.seed + k))
                    .collect()
            } else {
                Vec::new()
            };
            let fold = Fold {
                queries: spec.queries,
                gallery: spec.gallery,
                queries_in_gallery: spec.queries_in_gallery,
                model: trained.model.clone(),
                default_uniform: default_model.as_ref().map(uniform_weights),
                default_model,
                weights,
                uniform: uniform_weights(&trained.model),
                untrained: part().map(Model::untrained_part),
                tracked: tracked_wanted().then(|| Model::untrained_part(Part::TRACKED)),
                default_forest,
            };
            let name = spec.name;
            let r = run_fold(&name, &fold, threads, train_seconds, &trained);
            let map = |m: &str| r.quality.get(m).map(|q| q.map).unwrap_or(f64::NAN);
            eprintln!(
                "{name}: {} x {}; tree {} leaves ({:.1} s, held-out {:.3}); recall {:.3} precision {:.3}; mAP cascade {:.3} untrained part {:.3} uniform weights {:.3} default model {:.3} default forest {:.3} all-joint {:.3} dtw {:.3} dtw+velocity {:.3} embedding {:.3}; comparisons {:.2}, accepted {:.3} ({:.0} s)",
                r.queries, r.gallery, r.tree_leaves, train_seconds, r.held_out_accuracy,
                r.accepted_recall.values().sum::<f64>() / r.accepted_recall.len() as f64,
                r.accepted_precision.values().sum::<f64>() / r.accepted_precision.len() as f64,
                map("Cascade"), map("Untrained"), map("Uniform"), map("DefaultModel"), map("DefaultForest"), map("AllJoint"), map("PositionDtw"), map("VelocityDtw"), map("Embedding"),
                r.cascade_joint_comparisons, r.cascade_accepted_share, started.elapsed().as_secs_f64()
            );
            if spec.timed {
                let mut by_n = BTreeMap::new();
                for n in [200usize, 800, fold.gallery.len()] {
                    if n <= fold.gallery.len() {
                        by_n.insert(n, timing(&fold, n, timing_queries));
                    }
                }
                eprintln!("{name} seconds per query: {by_n:?}");
                timings.insert(name.clone(), by_n);
            }
            folds_out.push(r);
        }
    }
    let doc = serde_json::json!({
        "command": format!("cargo run --release --no-default-features --example retrieval -- {}", args[1..].join(" ")),
        "params": { "r": params.grow.r, "min_leaf": params.grow.min_leaf, "max_depth": params.grow.max_depth,
                    "accept_share": params.grow.accept_share, "threshold_slack": params.grow.threshold_slack,
                    "pairs": params.pairs, "seed": params.grow.seed },
        "threads_for_quality": threads,
        "timing_queries": timing_queries,
        "timing_rounds": TIMING_ROUNDS,
        "velocity_seconds": velocity_seconds(),
        "part": part().map(|p| p.name()),
        "judge": if protocols.iter().any(|p| p == "halves") { Some(if judge_lower() { "lower" } else { "upper" }) } else { None },
        "sample_queries": sample_queries,
        "folds": folds_out,
        "seconds_per_query": timings,
        "total_seconds": started.elapsed().as_secs_f64(),
    });
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(
        out.join("retrieval.json"),
        serde_json::to_string_pretty(&doc).unwrap(),
    )
    .unwrap();
    eprintln!("wrote {}", out.join("retrieval.json").display());
}
