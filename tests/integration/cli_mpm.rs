//! `sandhom mpm` as a user runs it: summary keys, .npy frames, a recording, bad inputs.

use crate::common;
use std::path::PathBuf;
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    common::scratch("mpm", name)
}

fn mpm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sandhom"))
        .arg("mpm")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_short_column_collapse_writes_summary_frames_and_a_recording() {
    let dir = scratch("column");
    let out = dir.join("out");
    let rrd = dir.join("mpm.rrd");
    let o = mpm(&[
        "--scene",
        "scenes/column_collapse.toml",
        "--material",
        "assets/materials/sand_mc30.toml",
        "--set",
        "dx_m=0.04",
        "--set",
        "aspect=1.0",
        "--set",
        "end_time_s=0.2",
        "--frames",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--rrd",
        rrd.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "runout_m",
        "runout_normalized",
        "final_slope_deg",
        "particles",
        "grid",
        "steps",
        "wall_s",
    ] {
        assert!(!s[key].is_null(), "summary.json lacks {key}: {s}");
    }
    // The results' last digits depend on the vector build, so the summary says which ran.
    assert_eq!(
        s["vector_build"].as_str(),
        Some(sandhom::math::mpm_vector_build()),
        "{s}"
    );
    let n = s["particles"].as_u64().unwrap();
    assert!(n > 100, "{s}");
    // The column has started to spread: runout beyond its width.
    assert!(s["runout_normalized"].as_f64().unwrap() > 0.0, "{s}");
    // Frames: positions (n, 3) and F (n, 3, 3) as little-endian float32 .npy.
    let frame = std::fs::read(out.join("frames/frame_00001_x.npy")).unwrap();
    assert!(frame.starts_with(b"\x93NUMPY"), "not an .npy");
    let header = String::from_utf8_lossy(&frame[10..128]).into_owned();
    assert!(
        header.contains("<f4") && header.contains(&format!("({n}, 3, )")),
        "{header}"
    );
    let f = std::fs::read(out.join("frames/frame_00001_F.npy")).unwrap();
    let header = String::from_utf8_lossy(&f[10..128]).into_owned();
    assert!(header.contains(&format!("({n}, 3, 3, )")), "{header}");
    common::assert_recording(
        &rrd,
        &["mpm/particles", "mpm/colliders", "mpm/scalars/kinetic_j"],
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_bad_card_or_scene_is_an_input_error() {
    let dir = scratch("bad");
    let card = dir.join("card.toml");
    std::fs::write(
        &card,
        std::fs::read_to_string("assets/materials/sand_mc30.toml")
            .unwrap()
            .replace("cohesion_pa", "cohesion_kpa"),
    )
    .unwrap();
    let o = mpm(&[
        "--scene",
        "scenes/column_collapse.toml",
        "--material",
        card.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("card.toml") && e.contains("cohesion_kpa"), "{e}");
    let o = mpm(&[
        "--scene",
        "scenes/column_collapse.toml",
        "--material",
        "assets/materials/sand_mc30.toml",
        "--set",
        "aspect=-1",
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("aspect"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_mpm_bench_repeats_its_run_for_the_window_asked_and_reports_each_repetition() {
    let o = Command::new(env!("CARGO_BIN_EXE_sandhom"))
        .args([
            "bench", "mpm", "--grid", "16", "--warmup", "1", "--steps", "4",
        ])
        .args(["--threads", "1", "--min-seconds", "0.05"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let reps = j["reps"].as_u64().unwrap();
    let each = j["rep_particle_steps_per_s"].as_array().unwrap();
    assert_eq!(each.len() as u64, reps);
    assert_eq!(j["steps"].as_u64().unwrap(), 4 * reps);
    let wall = j["wall_s"].as_f64().unwrap();
    assert!(
        wall >= 0.05,
        "the timed steps took {wall} s, under the window"
    );
    let (n, rate) = (
        j["particles"].as_f64().unwrap(),
        j["particle_steps_per_s"].as_f64().unwrap(),
    );
    let expected = n * (4 * reps) as f64 / wall;
    assert!(
        (rate / expected - 1.0).abs() < 1e-12,
        "{rate} against {expected}"
    );
    // The overall rate is the repetitions' harmonic mean: between their slowest and fastest.
    let rates: Vec<f64> = each.iter().map(|r| r.as_f64().unwrap()).collect();
    let (lo, hi) = rates
        .iter()
        .fold((f64::MAX, 0.0f64), |(l, h), &r| (l.min(r), h.max(r)));
    assert!(
        lo * (1.0 - 1e-12) <= rate && rate <= hi * (1.0 + 1e-12),
        "{rate} not in {lo}..{hi}"
    );
}

/// With two threads the MPM bench says, before each repetition and after the last, how long
/// a value takes between its threads and back (the host's placement of them, which moves
/// the 2-thread figures); with one it has none to give.
#[test]
fn the_mpm_bench_reports_its_threads_round_trip_with_each_repetition() {
    for threads in ["1", "2"] {
        let o = Command::new(env!("CARGO_BIN_EXE_sandhom"))
            .args([
                "bench", "mpm", "--grid", "16", "--warmup", "1", "--steps", "3",
            ])
            .args(["--threads", threads, "--min-seconds", "0.02"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let trips = j["core_round_trip_ns"].as_array().unwrap();
        if threads == "1" {
            assert!(trips.is_empty(), "{trips:?}");
            continue;
        }
        assert_eq!(trips.len() as u64, j["reps"].as_u64().unwrap() + 1);
        for t in trips {
            // Through a cache line between two cores: tens of ns at least (on a loaded
            // machine, as long as the scheduler takes).
            let t = t.as_f64().unwrap();
            assert!(t > 5.0 && t.is_finite(), "{t} ns");
        }
    }
}

/// `SANDHOM_SIMD` caps the vector build that `bench mpm` (and a scene's summary) reports; a
/// value that is not plain, avx2 or avx512 is bad input, refused with exit code 2 before
/// anything runs.
#[test]
fn the_simd_cap_is_reported_and_a_bad_one_refused() {
    let bench = |simd: &str| {
        Command::new(env!("CARGO_BIN_EXE_sandhom"))
            .args([
                "bench", "mpm", "--grid", "16", "--steps", "1", "--warmup", "0",
            ])
            .env("SANDHOM_SIMD", simd)
            .output()
            .unwrap()
    };
    let o = bench("plain");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = String::from_utf8_lossy(&o.stdout);
    assert!(line.contains("\"vector_build\":\"plain\""), "{line}");
    let o = bench("avx9000");
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("SANDHOM_SIMD") && e.contains("avx9000"), "{e}");
}
