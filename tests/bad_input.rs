//! Bad input gets a clear error naming the key (or file) and what is allowed.

mod common;

use common::mps_lab;

use mps_lab::case::CaseFile;

const BASE: &str = include_str!("../cases/hydrostatic.toml");

fn error_of(text: &str, overrides: &[&str]) -> String {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match CaseFile::parse(text, "test.toml", &overrides) {
        Ok(_) => panic!("expected an error for {overrides:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_cases_are_valid() {
    for entry in std::fs::read_dir("cases").expect("cases folder") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let case = CaseFile::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
            mps_lab::case::build_scene(&case, &path.display().to_string())
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }
}

#[test]
fn syntax_error_names_the_file_and_line() {
    let e = error_of("[case\nname = 1", &[]);
    assert!(
        e.contains("test.toml") && e.contains("not valid TOML") && e.contains("line 1"),
        "{e}"
    );
}

#[test]
fn unknown_key_is_named() {
    let text = BASE.replace("courant = 0.2", "courant = 0.2\ncourrant = 0.3");
    let e = error_of(&text, &[]);
    assert!(e.contains("solver") && e.contains("courrant"), "{e}");
}

#[test]
fn wrong_type_is_named_with_its_path() {
    let e = error_of(BASE, &["solver.l0=\"small\""]);
    assert!(e.contains("solver.l0") && e.contains("invalid type"), "{e}");
}

#[test]
fn missing_section_is_named() {
    let text = BASE.replace("[tank]", "[tank_typo]");
    let e = error_of(&text, &[]);
    assert!(e.contains("tank"), "{e}");
}

#[test]
fn out_of_range_values_name_key_and_range() {
    let e = error_of(BASE, &["solver.courant=1.5"]);
    assert!(
        e.contains("solver.courant") && e.contains("1.5") && e.contains("≤ 1"),
        "{e}"
    );
    let e = error_of(BASE, &["fluid.density=-1"]);
    assert!(e.contains("fluid.density") && e.contains("0 <"), "{e}");
    let e = error_of(BASE, &["fluid_block.0.x_max=2.0"]);
    assert!(e.contains("fluid_block[0].x_max"), "{e}");
    let e = error_of(BASE, &["solver.gradient_correction_min_fill=1.2"]);
    assert!(
        e.contains("solver.gradient_correction_min_fill") && e.contains("≤ 1"),
        "{e}"
    );
    let e = error_of(BASE, &["solver.gradient_correction=1"]);
    assert!(e.contains("solver.gradient_correction"), "{e}");
}

#[test]
fn a_bound_set_by_other_keys_says_which() {
    // The tank must be at least 4 l0 wide: with l0 = 0.5 m the 0.4 m tank
    // is too narrow, and the message says where the 2 comes from.
    let e = error_of(BASE, &["solver.l0=0.5"]);
    assert!(
        e.contains("`tank.width` = ")
            && e.contains("allowed 2 ≤ tank.width ≤ 100 (2 = 4 × solver.l0)"),
        "{e}"
    );
    let e = error_of(BASE, &["fluid_block.0.x_max=2.0"]);
    assert!(e.contains("= tank.width)"), "{e}");
    let e = error_of(BASE, &["solver.ppe_min_iterations=500"]);
    assert!(e.contains("≤ 100 (100 = solver.ppe_max_iterations)"), "{e}");
}

#[test]
fn deadrise_outside_5_to_85_degrees_is_refused() {
    let wedge = include_str!("../cases/wedge45_drop.toml");
    for angle in ["4.9", "85.5", "90", "-10"] {
        let e = error_of(wedge, &[&format!("wedge.deadrise_deg={angle}")]);
        assert!(
            e.contains("wedge.deadrise_deg") && e.contains("5 ≤") && e.contains("≤ 85"),
            "{e}"
        );
    }
    let e = error_of(wedge, &["wedge.motion=flying"]);
    assert!(e.contains("wedge.motion") && e.contains("free_fall"), "{e}");
}

#[test]
fn bad_override_is_explained() {
    let e = error_of(BASE, &["solver.courant"]);
    assert!(
        e.contains("--set solver.courant") && e.contains("key=value"),
        "{e}"
    );
}

#[test]
fn cli_exits_2_with_one_line_reason_on_bad_input() {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().to_str().expect("utf-8 path");
    let r = mps_lab(&["--no-window", "--case", "cases/no_such.toml", "--out", dir]);
    assert_eq!(r.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.contains("cases/no_such.toml"), "{stderr}");

    let r = mps_lab(&[
        "--no-window",
        "--case",
        "cases/hydrostatic.toml",
        "--set",
        "solver.l0=0",
        "--out",
        dir,
    ]);
    assert_eq!(r.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("solver.l0") && stderr.lines().count() == 1,
        "{stderr}"
    );
}

#[test]
fn unwritable_output_folder_is_named() {
    let file = tempfile::NamedTempFile::new().expect("temp file");
    let below_a_file = file.path().join("out");
    let dir = below_a_file.to_str().expect("utf-8 path");
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        "cases/hydrostatic.toml",
        "--until",
        "0.01",
        "--out",
        dir,
    ]);
    assert_eq!(r.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("cannot write") && stderr.contains(dir),
        "{stderr}"
    );

    // The benchmark checks its folder before it starts, not minutes later.
    let r = mps_lab(&["--bench", "--out", dir]);
    assert_eq!(r.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("cannot write") && stderr.contains(dir) && r.stdout.is_empty(),
        "{stderr}"
    );
}

#[test]
fn unknown_pressure_scheme_names_the_key_and_the_choices() {
    let e = error_of(BASE, &["solver.pressure_source=divergence"]);
    assert!(
        e.contains("solver.pressure_source")
            && e.contains("density")
            && e.contains("higher_order")
            && e.contains("mixed"),
        "{e}"
    );
    let e = error_of(BASE, &["solver.laplacian=fourth_order"]);
    assert!(
        e.contains("solver.laplacian") && e.contains("standard"),
        "{e}"
    );
    let e = error_of(BASE, &["solver.surface_detection=auto"]);
    assert!(
        e.contains("solver.surface_detection") && e.contains("neighbour_distribution"),
        "{e}"
    );
    let e = error_of(BASE, &["solver.surface_condition=neumann"]);
    assert!(
        e.contains("solver.surface_condition") && e.contains("soft"),
        "{e}"
    );
    let e = error_of(BASE, &["solver.body_face=polygon"]);
    assert!(
        e.contains("solver.body_face") && e.contains("segments"),
        "{e}"
    );
    let e = error_of(BASE, &["solver.mixed_source_weight=1.5"]);
    assert!(
        e.contains("solver.mixed_source_weight") && e.contains("≤ 1"),
        "{e}"
    );
    let e = error_of(BASE, &["solver.sound_speed=-3"]);
    assert!(e.contains("solver.sound_speed") && e.contains("0 ≤"), "{e}");
    let e = error_of(BASE, &["solver.acoustic_damping_time=2"]);
    assert!(
        e.contains("solver.acoustic_damping_time") && e.contains("≤ 1"),
        "{e}"
    );
    // Each valid alone, not together: nothing to damp, or no rate form.
    let e = error_of(
        BASE,
        &["solver.acoustic_damping_time=1e-3", "solver.sound_speed=0"],
    );
    assert!(
        e.contains("solver.acoustic_damping_time") && e.contains("solver.sound_speed > 0"),
        "{e}"
    );
    let e = error_of(
        BASE,
        &[
            "solver.acoustic_damping_time=1e-3",
            "solver.pressure_source=\"density\"",
        ],
    );
    assert!(
        e.contains("solver.acoustic_damping_time") && e.contains("rate-form"),
        "{e}"
    );
}

#[test]
fn a_lattice_too_large_for_memory_is_refused_before_any_particle() {
    // 0.4 m × 0.4 m at l0 = 0.1 mm is 16 million cells.
    let e = error_of(BASE, &["solver.l0=1e-4"]);
    assert!(
        e.contains("solver.l0") && e.contains("lattice") && e.contains("at most"),
        "{e}"
    );
}
