//! VTK snapshots of a new run in the same folder (the sandbox after a reset
//! or a drop) are numbered after the earlier run's, which stay as they were.

use mps_lab::case::CaseFile;
use mps_lab::run::Run;

fn short_run() -> Run {
    let case = CaseFile::load(
        "cases/hydrostatic.toml".as_ref(),
        &["case.end_time=0.004".to_string()],
    )
    .expect("case loads");
    Run::new(case, "cases/hydrostatic.toml").expect("scene builds")
}

fn snapshots(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("folder")
        .map(|e| e.expect("entry").file_name().into_string().expect("utf-8"))
        .collect();
    names.sort();
    names
}

#[test]
fn a_second_run_continues_the_numbering_and_keeps_the_first_series() {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path();

    let mut first = short_run();
    first.append_vtk_to(dir, 0.002).expect("vtk starts");
    while !first.finished() {
        first.step().expect("step");
    }
    let written = snapshots(dir);
    assert_eq!(
        written,
        [
            "particles_00000.vtk",
            "particles_00001.vtk",
            "particles_00002.vtk"
        ],
        "t = 0, 2 and 4 ms"
    );
    let before = std::fs::read(dir.join("particles_00000.vtk")).expect("first snapshot");

    let mut second = short_run();
    second.append_vtk_to(dir, 0.002).expect("vtk starts");
    second.step().expect("step");
    let after = snapshots(dir);
    assert_eq!(after.len(), 4, "{after:?}");
    assert_eq!(after[3], "particles_00003.vtk");
    assert_eq!(
        std::fs::read(dir.join("particles_00000.vtk")).expect("first snapshot"),
        before,
        "the first run's snapshot was overwritten"
    );
    assert_eq!(second.vtk_files(), 1);

    // The headless runner's plain form starts its own series at 0.
    let mut third = short_run();
    third
        .write_vtk_to(&dir.join("fresh"), 0.002)
        .expect("vtk starts");
    assert_eq!(snapshots(&dir.join("fresh")), ["particles_00000.vtk"]);
}
