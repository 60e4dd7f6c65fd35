//! The text form of a `motion_features` value: JSON a person can read, that parses back to the
//! same bytes. Codes are written as runs, `space x frames`, e.g. `"20x14 21x3"`.
//!
//! ```text
//! {"format":2,"frames":30,"fps":30,"body_scale":0.87,"lambda_scale":1,
//!  "speed_threshold_scale":1,"noise_epsilon":0.03,"noise_min_frames":3,
//!  "joints":{"lhip":{"runs":"18x30","speed":0,"noise":0}, ...},
//!  "trajectory":{"samples":32,"quantum":0.025,"hex":"04f2..."}}
//! ```
//!
//! A value restricted to a part of the body (`motion_part`) also has `"part"`, the part's joints in
//! canonical order (`"part":["head","lwrist","rwrist"]`); the whole body has no `"part"`. A query
//! from three tracked points (`method::tracked`) has its three joints there and `"tracked":true`.
//!
//! Speed and noise are derived from the runs; input may leave them out, and where it gives them
//! they must agree with the runs. The trajectory's bytes (i8: samples x 17 rows, the 16 joints and
//! the root, x left, up, front) are written in hex.

use serde_json::{json, Map, Value};

use crate::error::short;
use crate::error::{ErrorKind, MotionError, Result};
use crate::method::coding::runs::runs;
use crate::method::coding::skeleton::{CODED_JOINT_COUNT, JOINT_NAMES};
use crate::method::value::features::MotionFeatures;
use crate::method::value::format::{FORMAT_VERSION, TRAJECTORY_SAMPLES};
use crate::method::value::params::FeatureParams;
use crate::method::value::trajectory::{QUANTUM, SAMPLE_WIDTH};

fn runs_text(codes: &[u8]) -> String {
    runs(codes, 0)
        .iter()
        .map(|r| format!("{}x{}", r.space, r.frames))
        .collect::<Vec<_>>()
        .join(" ")
}

/// f32 values print as the shortest decimal that reads back to the same f32.
fn number(v: f32) -> Value {
    // serde_json writes an f64; widen from the f32's shortest decimal so no digits are invented.
    let text = format!("{v}");
    Value::Number(
        text.parse::<serde_json::Number>()
            .expect("a finite f32 prints as a number"),
    )
}

pub fn to_text(value: &MotionFeatures) -> String {
    let mut joints = Map::new();
    for slot in 0..CODED_JOINT_COUNT {
        joints.insert(
            JOINT_NAMES[slot + 1].to_string(),
            json!({
                "runs": runs_text(value.joint_codes(slot)),
                "speed": number(value.speed[slot]),
                "noise": number(value.noise[slot]),
            }),
        );
    }
    let hex: String = value
        .trajectory
        .iter()
        .map(|&b| format!("{:02x}", b as u8))
        .collect();
    let mut doc = json!({
        "format": FORMAT_VERSION,
        "frames": value.frames,
        "fps": number(value.fps),
        "body_scale": number(value.body_scale),
        "lambda_scale": number(value.params.lambda_scale),
        "speed_threshold_scale": number(value.params.speed_threshold_scale),
        "noise_epsilon": number(value.params.noise_epsilon),
        "noise_min_frames": value.noise_min_frames,
        "joints": Value::Object(joints),
        "trajectory": {
            "samples": value.trajectory.len() / SAMPLE_WIDTH,
            "quantum": number(QUANTUM),
            "hex": hex,
        },
    });
    if let Some(part) = value.part {
        doc["part"] = part.joint_names().map(Value::from).collect();
        if part.is_tracked() {
            doc["tracked"] = Value::Bool(true);
        }
    }
    doc.to_string()
}

fn bad(why: impl Into<String>) -> MotionError {
    MotionError::text(format!(
        "invalid input syntax for type motion_features: {}",
        why.into()
    ))
}

fn field<'a>(obj: &'a Map<String, Value>, name: &str) -> Result<&'a Value> {
    obj.get(name)
        .ok_or_else(|| bad(format!("missing \"{name}\"")))
}

fn f32_field(obj: &Map<String, Value>, name: &str) -> Result<f32> {
    let v = field(obj, name)?;
    // Parse the decimal text straight to f32, so the shortest form of an f32 reads back exactly.
    let text = match v {
        Value::Number(n) => n.to_string(),
        _ => return Err(bad(format!("\"{name}\" must be a number"))),
    };
    text.parse::<f32>()
        .map_err(|_| bad(format!("\"{name}\" is not a number")))
}

fn u32_field(obj: &Map<String, Value>, name: &str) -> Result<u32> {
    field(obj, name)?
        .as_u64()
        .filter(|&v| v <= u32::MAX as u64)
        .map(|v| v as u32)
        .ok_or_else(|| bad(format!("\"{name}\" must be a whole number")))
}

fn parse_runs(text: &str, name: &str) -> Result<Vec<u8>> {
    let mut codes = Vec::new();
    for token in text.split_whitespace() {
        let (space, frames) = token.split_once('x').ok_or_else(|| {
            bad(format!(
                "run \"{}\" of {} is not SPACExFRAMES",
                short(token),
                short(name)
            ))
        })?;
        let space: u8 = space.parse().ok().filter(|&s: &u8| s < 32).ok_or_else(|| {
            bad(format!(
                "space \"{}\" of {} is not a code 0..31",
                short(space),
                short(name)
            ))
        })?;
        let frames: usize = frames
            .parse()
            .ok()
            .filter(|&f: &usize| f > 0 && f <= crate::limits::MAX_FRAMES)
            .ok_or_else(|| {
                bad(format!(
                    "run length \"{}\" of {} is not a frame count",
                    short(frames),
                    short(name)
                ))
            })?;
        if codes.len() + frames > crate::limits::MAX_FRAMES {
            return Err(bad(format!(
                "runs of {} exceed the frame limit",
                short(name)
            )));
        }
        codes.extend(std::iter::repeat_n(space, frames));
    }
    Ok(codes)
}

const TOP_KEYS: [&str; 12] = [
    "part",
    "tracked",
    "trajectory",
    "format",
    "frames",
    "fps",
    "body_scale",
    "lambda_scale",
    "speed_threshold_scale",
    "noise_epsilon",
    "noise_min_frames",
    "joints",
];

pub fn from_text(text: &str) -> Result<MotionFeatures> {
    let doc: Value = serde_json::from_str(text).map_err(|e| bad(format!("not JSON ({e})")))?;
    let obj = doc
        .as_object()
        .ok_or_else(|| bad("expected a JSON object"))?;
    if let Some(key) = obj.keys().find(|k| !TOP_KEYS.contains(&k.as_str())) {
        return Err(bad(format!("unknown key \"{}\"", short(key))));
    }
    let format = u32_field(obj, "format")?;
    if format != FORMAT_VERSION as u32 {
        return Err(bad(format!(
            "format {format} is not known to this build (it reads format {FORMAT_VERSION})"
        )));
    }
    let frames = u32_field(obj, "frames")?;
    if frames as usize > crate::limits::MAX_FRAMES {
        return Err(MotionError::new(
            crate::error::ErrorKind::TooLarge,
            format!(
                "a value may have at most {} frames, this one says {frames}",
                crate::limits::MAX_FRAMES
            ),
        ));
    }
    let joints = field(obj, "joints")?
        .as_object()
        .ok_or_else(|| bad("\"joints\" must be an object"))?;
    if let Some(key) = joints
        .keys()
        .find(|k| JOINT_NAMES[1..].iter().all(|j| j != k))
    {
        return Err(bad(format!("\"{}\" is not a coded joint", short(key))));
    }
    let mut codes = Vec::with_capacity(frames as usize * CODED_JOINT_COUNT);
    let mut given: Vec<(usize, Option<f32>, Option<f32>)> = Vec::new();
    for slot in 0..CODED_JOINT_COUNT {
        let name = JOINT_NAMES[slot + 1];
        let joint = joints
            .get(name)
            .and_then(Value::as_object)
            .ok_or_else(|| bad(format!("joint \"{name}\" is missing")))?;
        if let Some(key) = joint
            .keys()
            .find(|k| !["runs", "speed", "noise"].contains(&k.as_str()))
        {
            return Err(bad(format!(
                "unknown key \"{}\" in joint \"{name}\"",
                short(key)
            )));
        }
        let runs_text = field(joint, "runs")?
            .as_str()
            .ok_or_else(|| bad(format!("\"runs\" of {name} must be a string")))?;
        let joint_codes = parse_runs(runs_text, name)?;
        if joint_codes.len() != frames as usize {
            return Err(bad(format!(
                "runs of {name} cover {} frames, not {frames}",
                joint_codes.len()
            )));
        }
        codes.extend_from_slice(&joint_codes);
        let speed = joint
            .contains_key("speed")
            .then(|| f32_field(joint, "speed"))
            .transpose()?;
        let noise = joint
            .contains_key("noise")
            .then(|| f32_field(joint, "noise"))
            .transpose()?;
        given.push((slot, speed, noise));
    }
    let trajectory_doc = field(obj, "trajectory")?
        .as_object()
        .ok_or_else(|| bad("\"trajectory\" must be an object"))?;
    let samples = u32_field(trajectory_doc, "samples")? as usize;
    let quantum = f32_field(trajectory_doc, "quantum")?;
    let hex = field(trajectory_doc, "hex")?
        .as_str()
        .ok_or_else(|| bad("\"hex\" of the trajectory must be a string"))?;
    if hex.len() != 2 * samples * SAMPLE_WIDTH {
        return Err(bad(format!(
            "the trajectory holds {} hex digits, {samples} samples need {}",
            hex.len(),
            2 * samples * SAMPLE_WIDTH
        )));
    }
    let trajectory = (0..hex.len() / 2)
        .map(|i| {
            hex.get(2 * i..2 * i + 2)
                .and_then(|pair| u8::from_str_radix(pair, 16).ok())
                .map(|b| b as i8)
                .ok_or_else(|| bad("the trajectory's hex has a character that is not a hex digit"))
        })
        .collect::<Result<Vec<i8>>>()?;
    let mut value = MotionFeatures {
        frames,
        fps: f32_field(obj, "fps")?,
        body_scale: f32_field(obj, "body_scale")?,
        params: FeatureParams {
            lambda_scale: f32_field(obj, "lambda_scale")?,
            speed_threshold_scale: f32_field(obj, "speed_threshold_scale")?,
            noise_epsilon: f32_field(obj, "noise_epsilon")?,
        },
        noise_min_frames: u32_field(obj, "noise_min_frames")?,
        speed: [0.0; CODED_JOINT_COUNT],
        noise: [0.0; CODED_JOINT_COUNT],
        codes,
        code_samples: Vec::new(),
        trajectory,
        part: obj
            .get("part")
            .map(|p| {
                let names = p
                    .as_array()
                    .and_then(|a| a.iter().map(Value::as_str).collect::<Option<Vec<_>>>())
                    .ok_or_else(|| bad("\"part\" must be an array of joint names"))?;
                crate::method::parts::Part::of_names(names).map_err(|e| bad(e.message))
            })
            .transpose()?,
    };
    match obj.get("tracked") {
        None | Some(Value::Bool(false)) => {}
        Some(Value::Bool(true)) => {
            let tracked = crate::method::parts::Part::TRACKED;
            if value.part.map(|p| p.joints().eq(tracked.joints())) != Some(true) {
                return Err(bad(
                    "a tracked value's \"part\" is its three points, [\"head\",\"lwrist\",\"rwrist\"]",
                ));
            }
            value.part = Some(tracked);
        }
        Some(_) => return Err(bad("\"tracked\" must be true or false")),
    }
    if samples != TRAJECTORY_SAMPLES || quantum.to_bits() != QUANTUM.to_bits() {
        return Err(bad(format!(
            "a trajectory of {} samples in steps of {quantum}; this build keeps {TRAJECTORY_SAMPLES} in steps of {QUANTUM}",
            samples
        )));
    }
    // Fill the derived fields where the text left them out, then validate everything.
    if value.frames as usize >= crate::limits::MIN_FRAMES
        && value.fps.is_finite()
        && value.fps > 0.0
    {
        let (speed, noise, samples) = value.derived();
        value.code_samples = samples;
        for (slot, s, n) in given {
            value.speed[slot] = s.unwrap_or(speed[slot]);
            value.noise[slot] = n.unwrap_or(noise[slot]);
        }
    }
    value.validate(ErrorKind::InvalidText)?;
    Ok(value)
}
