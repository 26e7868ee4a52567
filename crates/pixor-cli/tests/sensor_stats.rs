//! `tools/sensor_stats.py` on simulated sweeps, whose beams, firings and labels the
//! simulator knows: the rings it recovers from the point order must be the simulator's.

use std::process::Command;

/// Elevations are medians of float32 points on exact rays; range noise moves a point
/// along its ray, not off it.
const ELEVATION_TOLERANCE_DEG: f64 = 0.01;
const STEP_TOLERANCE_DEG: f64 = 1e-4;

#[test]
fn rings_firings_and_cars_are_the_simulators() {
    let Some(python) = pixor_testkit::python() else {
        pixor_testkit::skip(
            "sensor_stats on simulated sweeps",
            pixor_testkit::Missing::Python,
            "no verification interpreter",
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let out = Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(["simulate", "--frames", "2", "--seed", "5", "--out"])
        .arg(&sim)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json = dir.path().join("stats.json");
    let mut data = std::ffi::OsString::from("sim=");
    data.push(&sim);
    pixor_testkit::run_tool(
        &python,
        "sensor_stats.py",
        &[
            "--data".as_ref(),
            data.as_os_str(),
            "--json".as_ref(),
            json.as_os_str(),
        ],
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let s = &report["sim"];

    // The sweep starts behind the car, so rings are cut at 180°.
    assert_eq!(s["cut_deg"].as_f64(), Some(180.0));
    let beams = pixor_sim::beam_elevations();
    let measured = s["beam_elevation_deg"].as_array().unwrap();
    assert_eq!(measured.len(), beams.len());
    let mut compared = 0;
    for (ring, (m, truth)) in measured.iter().zip(&beams).enumerate() {
        if let Some(m) = m.as_f64() {
            compared += 1;
            assert!(
                (m - truth.to_degrees()).abs() < ELEVATION_TOLERANCE_DEG,
                "ring {ring}: {m}° measured, beam at {}°",
                truth.to_degrees()
            );
        }
    }
    assert!(
        compared >= 60,
        "only {compared} rings had returns to measure"
    );

    let firings = pixor_sim::Sensor::default().azimuth_steps as f64;
    let step = s["firing_step_deg"].as_f64().unwrap();
    assert!(
        (step - 360.0 / firings).abs() < STEP_TOLERANCE_DEG,
        "{step}° against {}°",
        360.0 / firings
    );
    for (ring, f) in s["returned_fraction_per_ring"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let f = f.as_f64().unwrap();
        assert!((0.0..=1.0 + 1e-9).contains(&f), "ring {ring}: {f}");
    }

    // Points per sweep are the rings' returns together; cars per frame the Car labels.
    let per_ring: f64 = s["returns_per_ring"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .sum();
    let per_sweep = s["points_per_sweep"].as_f64().unwrap();
    assert!(
        (per_ring - per_sweep).abs() < 1e-6,
        "{per_ring} against {per_sweep}"
    );
    let cars: usize = ["000000", "000001"]
        .iter()
        .map(|f| {
            std::fs::read_to_string(sim.join(format!("label_2/{f}.txt")))
                .unwrap()
                .lines()
                .filter(|l| l.starts_with("Car "))
                .count()
        })
        .sum();
    assert_eq!(s["cars_per_frame"].as_f64(), Some(cars as f64 / 2.0));
}
