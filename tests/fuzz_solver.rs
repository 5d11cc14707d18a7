//! A bounded random-case solver fuzz: random wedges, drops, masses, time
//! steps and pressure schemes (free-surface conditions, the body's face and the acoustic
//! damping included) at a coarse l0, 150 steps each (drops of up
//! to 0.1 m, reaching the water at up to 6.3 m/s, so that each gets to
//! the impact). Never a
//! panic, never a hang: each case either steps, or stops with an error
//! that says why, and leaves finite particles behind.

use proptest::prelude::*;

use mps_lab::case::{CaseFile, DEFAULT_CASE, DEFAULT_CASE_NAME};
use mps_lab::run::Run;

fn overrides() -> impl Strategy<Value = Vec<String>> {
    (
        (5.0f64..=85.0, 0.0f64..=0.1, 1.0f64..=500.0, 0.0f64..=6.3),
        (prop_oneof![Just(0.03), Just(0.04)], 0.05f64..=1.0),
        (
            prop_oneof![Just("density"), Just("higher_order"), Just("mixed")],
            prop_oneof![Just("standard"), Just("higher_order")],
            prop_oneof![Just("number_density"), Just("neighbour_distribution")],
            prop_oneof![Just("dirichlet"), Just("soft")],
            prop_oneof![Just("particles"), Just("segments")],
        ),
        (
            any::<bool>(),
            prop_oneof![Just(1490.7), Just(20.0)],
            0usize..=4,
            prop_oneof![Just(0.0), Just(1e-3), Just(5e-3)],
        ),
    )
        .prop_map(
            |(
                (deadrise, height, mass, speed),
                (l0, courant),
                (source, laplacian, surface, condition, face),
                (ds, c, retries, damping),
            )| {
                // The acoustic damping needs a rate-form source.
                let damping = if source == "density" { 0.0 } else { damping };
                vec![
                    format!("wedge.deadrise_deg={deadrise}"),
                    format!("wedge.drop_height={height}"),
                    format!("wedge.mass_per_metre={mass}"),
                    // Up to a 2 m drop's speed, reached at the water.
                    format!(
                        "wedge.impact_velocity={}",
                        speed.max((2.0f64 * 9.81 * height).sqrt())
                    ),
                    format!("solver.l0={l0}"),
                    format!("solver.courant={courant}"),
                    format!("solver.pressure_source=\"{source}\""),
                    format!("solver.laplacian=\"{laplacian}\""),
                    format!("solver.surface_detection=\"{surface}\""),
                    format!("solver.surface_condition=\"{condition}\""),
                    format!("solver.body_face=\"{face}\""),
                    format!("solver.dynamic_stabilization={ds}"),
                    format!("solver.sound_speed={c}"),
                    format!("solver.acoustic_damping_time={damping}"),
                    format!("solver.max_retries={retries}"),
                    "wedge.probe_distances=[0.02]".to_string(),
                    "solver.threads=2".to_string(),
                ]
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_cases_step_or_stop_with_a_reason(set in overrides()) {
        let case = CaseFile::parse(DEFAULT_CASE, DEFAULT_CASE_NAME, &set)
            .map_err(|e| TestCaseError::fail(format!("{set:?}: {e}")))?;
        let mut run = Run::new(case, "fuzz").map_err(|e| TestCaseError::fail(e.to_string()))?;
        for _ in 0..150 {
            if run.finished() {
                break;
            }
            if let Err(e) = run.step() {
                prop_assert!(e.to_string().len() > 10, "{set:?}: no reason: {e}");
                break;
            }
        }
        let p = run.sim().particles();
        prop_assert!(p.position.iter().all(|x| x.is_finite()), "{set:?}");
        prop_assert!(p.pressure.iter().all(|x| x.is_finite()), "{set:?}");
        let summary = run.summary("fuzz");
        prop_assert!(summary.simulated_time.is_finite());
    }
}
