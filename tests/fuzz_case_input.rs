//! Property tests of case input: random text, shipped cases mutated and
//! truncated, and `--set` overrides with random keys and values of every
//! type and size. Never a panic: either a case that builds, or an error
//! naming the file and the key (or the position) at fault. 3 × 4000 cases.

use proptest::prelude::*;

use mps_lab::case::{CaseFile, build_scene};

const SHIPPED: [&str; 4] = [
    include_str!("../cases/hydrostatic.toml"),
    include_str!("../cases/dam_break.toml"),
    include_str!("../cases/wedge45_drop.toml"),
    include_str!("../cases/wedge30_constant_velocity.toml"),
];

/// Keys the overrides aim at: every `[solver]`, `[wedge]` and tank key and
/// some that do not exist.
const KEYS: [&str; 27] = [
    "solver.l0",
    "solver.courant",
    "solver.max_dt",
    "solver.radius_number_density",
    "solver.radius_laplacian",
    "solver.pressure_source",
    "solver.laplacian",
    "solver.surface_detection",
    "solver.surface_condition",
    "solver.body_face",
    "solver.mixed_source_weight",
    "solver.sound_speed",
    "solver.acoustic_damping_time",
    "solver.ppe_tolerance",
    "solver.ppe_max_iterations",
    "solver.ppe_blocks",
    "solver.threads",
    "tank.width",
    "tank.height",
    "fluid_block.0.x_max",
    "probe.0.position",
    "wedge.deadrise_deg",
    "wedge.drop_height",
    "wedge.mass_per_metre",
    "case.end_time",
    "output.noise_window",
    "solver.no_such_key",
];

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v:e}")),
        (-1e12f64..1e12).prop_map(|v| v.to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("true".to_string()),
        Just("[1.0, -2.0]".to_string()),
        Just("[]".to_string()),
        Just("{ a = 1 }".to_string()),
        "[a-z_]{0,12}",
        "\"[ -~]{0,12}\"",
        ".{0,8}",
    ]
}

/// Parses `text` with `overrides`; if it is valid, builds its scene. Any
/// error must name the file, and its message must not be empty.
fn check(text: &str, overrides: &[String]) -> Result<(), TestCaseError> {
    match CaseFile::parse(text, "fuzz.toml", overrides) {
        Ok(case) => {
            if let Err(e) = build_scene(&case, "fuzz.toml") {
                let message = e.to_string();
                prop_assert!(message.contains("fuzz.toml"), "{message}");
            }
        }
        Err(e) => {
            let message = e.to_string();
            prop_assert!(
                message.contains("fuzz.toml") || message.starts_with("--set"),
                "{message}"
            );
            prop_assert!(message.len() > 12, "{message}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4000, ..ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(text in ".{0,400}") {
        check(&text, &[])?;
    }

    #[test]
    fn mutated_and_truncated_cases_never_panic(
        case in 0..SHIPPED.len(),
        cut in 0.0f64..1.0,
        at in 0.0f64..1.0,
        insert in ".{0,6}",
        delete in 0usize..40,
    ) {
        let text = SHIPPED[case];
        let boundary = |f: f64| {
            let mut k = (f * text.len() as f64) as usize;
            while !text.is_char_boundary(k) {
                k -= 1;
            }
            k
        };
        // Truncated.
        check(&text[..boundary(cut)], &[])?;
        // A stretch replaced by random characters.
        let start = boundary(at);
        let mut end = (start + delete).min(text.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mutated = format!("{}{insert}{}", &text[..start], &text[end..]);
        check(&mutated, &[])?;
    }

    #[test]
    fn random_overrides_never_panic(
        case in 0..SHIPPED.len(),
        sets in proptest::collection::vec((0..KEYS.len(), value()), 1..4),
    ) {
        let overrides: Vec<String> = sets
            .iter()
            .map(|(k, v)| format!("{}={v}", KEYS[*k]))
            .collect();
        check(SHIPPED[case], &overrides)?;
    }
}
