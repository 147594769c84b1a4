//! A seeded random search over the documented scene keys, card values and `mass` flags
//! (issue 36: no panics, aborts or hangs on any input). Each case is a cheap base run (40
//! grains, a short loading, a few milliseconds of MPM) with one or two values replaced by a
//! draw: the edges and the outside of their ranges, non-finite numbers, wrong types, huge
//! counts, or a random magnitude. Every case must end by itself within [`BUDGET`] with exit
//! 0, 1 or 2 (never a signal: no abort, no stack overflow), print no panic, explain a failure
//! with `error:`, and a run that succeeded must report a physical state.
//!
//! The keys that set a run's length (grains, strains, rates, end times, mesh cells) draw their
//! random magnitudes from a range that keeps a legitimate run short, and their extremes from
//! the special values; a legitimately huge run is refused by the stated limits (tested in
//! `bad_inputs`), not waited for here.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The longest a case may take.
const BUDGET: Duration = Duration::from_secs(60);

/// Values no key should choke on: range edges, outside values, non-finite numbers, wrong
/// types, counts past every integer type.
const SPECIAL: [&str; 18] = [
    "0",
    "-0.0",
    "-1",
    "1e-300",
    "1e300",
    "inf",
    "-inf",
    "nan",
    "1e18",
    "18446744073709551616",
    "-9223372036854775809",
    "\"abc\"",
    "[1, 2]",
    "true",
    "0.5",
    "1",
    "1e-12",
    "{ a = 1 }",
];

/// How a key's random magnitudes are drawn (the specials always may be).
#[derive(Clone, Copy)]
enum Draw {
    /// ±10^U(lo, hi).
    Magnitude(f64, f64),
    /// U(lo, hi).
    Uniform(f64, f64),
    /// An integer in [lo, hi].
    Count(u64, u64),
}

fn draw(rng: &mut ChaCha8Rng, how: Draw) -> String {
    if rng.random_bool(0.4) {
        return SPECIAL[rng.random_range(0..SPECIAL.len())].to_string();
    }
    match how {
        Draw::Magnitude(lo, hi) => {
            let sign = if rng.random_bool(0.8) { 1.0 } else { -1.0 };
            format!("{:e}", sign * 10f64.powf(rng.random_range(lo..hi)))
        }
        Draw::Uniform(lo, hi) => format!("{:e}", rng.random_range(lo..hi)),
        Draw::Count(lo, hi) => rng.random_range(lo..=hi).to_string(),
    }
}

/// The DEM scene's keys (scenes/README.md) and how each is drawn.
const DEM_KEYS: [(&str, Draw); 16] = [
    ("grain.radius_m", Draw::Magnitude(-4.0, -2.0)),
    ("grain.density_kgm3", Draw::Magnitude(2.0, 4.0)),
    ("packing.grains", Draw::Count(0, 120)),
    ("packing.seed", Draw::Count(0, 1 << 40)),
    ("packing.initial_solid_fraction", Draw::Uniform(-0.1, 0.8)),
    ("packing.pressure_pa", Draw::Magnitude(2.0, 6.0)),
    ("packing.compaction_friction", Draw::Uniform(-0.5, 2.0)),
    ("contact.youngs_pa", Draw::Magnitude(7.0, 10.0)),
    ("contact.kt_over_kn", Draw::Uniform(-0.5, 2.0)),
    ("contact.friction", Draw::Uniform(-0.5, 3.0)),
    ("contact.restitution", Draw::Uniform(-0.5, 1.5)),
    ("integrator.dt_fraction", Draw::Uniform(0.0, 1.5)),
    ("integrator.local_damping", Draw::Uniform(-0.5, 1.5)),
    ("loading.strain", Draw::Uniform(0.0, 0.02)),
    ("loading.output_interval_steps", Draw::Count(0, 5000)),
    ("grain.shape", Draw::Count(0, 3)),
];

/// The RVE scene's keys beyond the DEM's grain, packing and contact.
const RVE_KEYS: [(&str, Draw); 8] = [
    ("test.inertial_number", Draw::Magnitude(-3.5, -1.0)),
    ("test.max_strain", Draw::Uniform(0.0, 0.03)),
    ("test.sample_steps", Draw::Count(0, 2000)),
    ("test.lode_deg", Draw::Uniform(-60.0, 60.0)),
    ("test.protocol", Draw::Count(0, 5)),
    ("packing.pressure_pa", Draw::Magnitude(3.0, 6.0)),
    ("packing.grains", Draw::Count(0, 80)),
    ("contact.friction", Draw::Uniform(-0.5, 3.0)),
];

/// The MPM column's keys.
const MPM_KEYS: [(&str, Draw); 9] = [
    ("numerics.min_time_s", Draw::Uniform(0.0, 0.004)),
    ("numerics.end_time_s", Draw::Uniform(0.0, 0.004)),
    ("numerics.cfl", Draw::Uniform(0.0, 1.5)),
    ("numerics.particles_per_cell_axis", Draw::Count(0, 3)),
    ("numerics.frame_interval_s", Draw::Magnitude(-4.0, 0.0)),
    ("column.width_m", Draw::Magnitude(-1.3, -0.5)),
    ("column.aspect", Draw::Magnitude(-1.0, 0.5)),
    ("column.depth_cells", Draw::Count(0, 8)),
    ("column.floor_friction", Draw::Uniform(-0.5, 2.0)),
];

/// The card's values: (the line in sand_mc30.toml, the key it sets, the draw).
const CARD_KEYS: [(&str, Draw); 6] = [
    ("density_kgm3", Draw::Magnitude(2.0, 4.0)),
    ("dilatancy_angle_deg", Draw::Uniform(-10.0, 60.0)),
    ("bulk_modulus_pa", Draw::Magnitude(4.0, 8.5)),
    ("shear_modulus_pa", Draw::Magnitude(4.0, 8.5)),
    ("friction_angle_deg", Draw::Uniform(-10.0, 100.0)),
    ("cohesion_pa", Draw::Magnitude(0.0, 5.0)),
];

/// Text values some keys take: a draw of `Count` picks one of them.
fn text_value(key: &str, i: usize) -> Option<String> {
    let list: &[&str] = match key {
        "grain.shape" => &["sphere", "hexapod", "dolos", "cube"],
        "test.protocol" => &[
            "isotropic",
            "triaxial_compression",
            "triaxial_extension",
            "true_triaxial",
            "simple_shear",
            "sideways",
        ],
        _ => return None,
    };
    Some(format!("\"{}\"", list[i.min(list.len() - 1)]))
}

/// One or two `--set key=value` draws from `keys`.
fn sets(rng: &mut ChaCha8Rng, keys: &[(&str, Draw)]) -> Vec<String> {
    let n = if rng.random_bool(0.3) { 2 } else { 1 };
    (0..n)
        .map(|_| {
            let (key, how) = keys[rng.random_range(0..keys.len())];
            let value = draw(rng, how);
            // A count drawn for a key of names picks a name.
            let named = value.parse::<usize>().ok().and_then(|i| text_value(key, i));
            format!("{key}={}", named.unwrap_or(value))
        })
        .collect()
}

/// Run one case to its end or the budget; check what every case must (module doc). Returns
/// the exit code.
fn check(args: &[String], out: &Path, case: usize) -> i32 {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sandhom"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > BUDGET {
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("case {case}: {args:?} still running after {BUDGET:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    let code = status.code().unwrap_or_else(|| {
        panic!("case {case}: {args:?} was killed by a signal ({status:?}): {stderr}")
    });
    assert!(
        [0, 1, 2].contains(&code),
        "case {case}: {args:?} exit {code}: {stderr}"
    );
    assert!(
        !stderr.contains("panicked") && !stderr.contains("RUST_BACKTRACE"),
        "case {case}: {args:?} panicked: {stderr}"
    );
    if code != 0 {
        assert!(
            stderr.contains("error:"),
            "case {case}: {args:?} exit {code} without an error message: {stderr}"
        );
        return code;
    }
    let summary = out.join("summary.json");
    if args[0] == "mass" || !summary.exists() {
        return code;
    }
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    assert!(
        s["error"].is_null(),
        "case {case}: {args:?} exit 0 with an error: {s}"
    );
    // A key the run writes as null is a number that was not finite.
    for key in ["runout_m", "final_height_m", "dissipated_j", "time_s"] {
        assert!(
            s.get(key)
                .is_none_or(|v| v.as_f64().is_some_and(f64::is_finite)),
            "case {case}: {args:?} exit 0 with {key} = {}",
            s[key]
        );
    }
    if let Some(phi) = s["final"]["solid_fraction"].as_f64() {
        assert!(
            phi > 0.0 && phi < 1.0,
            "case {case}: {args:?} exit 0 at solid fraction {phi}"
        );
    }
    code
}

fn scratch(name: &str) -> PathBuf {
    crate::common::scratch("fuzz", name)
}

fn with_sets(mut args: Vec<String>, sets: &[String]) -> Vec<String> {
    for s in sets {
        args.push("--set".into());
        args.push(s.clone());
    }
    args
}

#[test]
fn no_scene_card_or_flag_value_panics_aborts_or_hangs() {
    let dir = scratch("cases");
    let out = dir.join("out");
    let card = dir.join("card.toml");
    let base_card = std::fs::read_to_string("assets/materials/sand_mc30.toml").unwrap();
    // SANDHOM_FUZZ_SEED and SANDHOM_FUZZ_CASES search further than CI does.
    let env = |key: &str, default: u64| {
        std::env::var(key)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(env("SANDHOM_FUZZ_SEED", 36));
    let o = out.to_str().unwrap().to_string();
    let s = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<String>>();
    // A DEM or RVE run of 40 grains, its loading cut short by `short`.
    let small = |command: &str, scene: &str, short: &str| {
        s(&[
            command,
            "--scene",
            scene,
            "--out",
            &o,
            "--overwrite",
            "--set",
            "grains=40",
            "--set",
            short,
        ])
    };
    let mut counts = [0usize; 4];
    let mut codes = [0usize; 3];
    let cases = env("SANDHOM_FUZZ_CASES", 240) as usize;
    for case in 0..cases {
        let args = match case % 4 {
            0 => {
                let base = small("dem", "scenes/rve_shear_spheres.toml", "strain=0.01");
                let mut v = sets(&mut rng, &DEM_KEYS);
                if rng.random_bool(0.3) {
                    // A velocity gradient entry: rates of at least 1 /s keep the run short.
                    let i = rng.random_range(0..9);
                    let mut l = ["0.0"; 9].map(String::from);
                    l[1] = "2.0".into();
                    l[i] = draw(&mut rng, Draw::Magnitude(0.0, 7.0));
                    v.push(format!(
                        "loading.velocity_gradient_per_s=[[{}, {}, {}], [{}, {}, {}], [{}, {}, {}]]",
                        l[0], l[1], l[2], l[3], l[4], l[5], l[6], l[7], l[8]
                    ));
                }
                with_sets(base, &v)
            }
            1 => {
                let base = small("rve", "scenes/triaxial_spheres.toml", "max_strain=0.02");
                let mut keys = RVE_KEYS.to_vec();
                keys.extend_from_slice(&DEM_KEYS[..13]);
                with_sets(base, &sets(&mut rng, &keys))
            }
            2 => {
                let mut text = base_card.clone();
                let (key, how) = CARD_KEYS[rng.random_range(0..CARD_KEYS.len())];
                let line = text
                    .lines()
                    .find(|l| l.starts_with(&format!("{key} =")))
                    .unwrap()
                    .to_string();
                text = text.replace(&line, &format!("{key} = {}", draw(&mut rng, how)));
                std::fs::write(&card, text).unwrap();
                let base = crate::common::column(
                    card.to_str().unwrap(),
                    &o,
                    &["--overwrite", "--frames", "0", "--set", "end_time_s=0.003"],
                );
                let v = if rng.random_bool(0.6) {
                    sets(&mut rng, &MPM_KEYS)
                } else {
                    Vec::new()
                };
                with_sets(base, &v)
            }
            _ => {
                let shapes = [
                    "sphere",
                    "hexapod",
                    "dolos",
                    "dodecafang",
                    "assets/dolos.obj",
                    "missing.obj",
                ];
                let mut v = s(&["mass", shapes[rng.random_range(0..shapes.len())]]);
                let flags: [(&str, Draw); 5] = [
                    ("--radius", Draw::Magnitude(-4.0, 0.0)),
                    ("--size", Draw::Magnitude(-4.0, 0.0)),
                    ("--aspect", Draw::Uniform(0.0, 1.0)),
                    ("--density", Draw::Magnitude(0.0, 5.0)),
                    ("--cells", Draw::Count(0, 48)),
                ];
                for _ in 0..rng.random_range(1..=2) {
                    let (flag, how) = flags[rng.random_range(0..flags.len())];
                    v.push(format!("{flag}={}", draw(&mut rng, how)));
                }
                v
            }
        };
        counts[case % 4] += 1;
        let started = Instant::now();
        let code = check(&args, &out, case);
        codes[code as usize] += 1;
        println!(
            "case {case} exit {code} ({:.1} s): {args:?}",
            started.elapsed().as_secs_f64()
        );
    }
    println!(
        "{cases} cases: {} dem, {} rve, {} mpm with a drawn card, {} mass; exit 0: {}, 1: {}, 2: {}",
        counts[0], counts[1], counts[2], counts[3], codes[0], codes[1], codes[2]
    );
    // The draws reach both sides: runs that work and inputs that are refused.
    assert!(codes[0] > cases / 10 && codes[2] > cases / 10, "{codes:?}");
    std::fs::remove_dir_all(dir).unwrap();
}
