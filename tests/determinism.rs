//! The same input and thread count gives the same output, bit for bit.

use mps_lab::case::CaseFile;
use mps_lab::run::Run;

fn positions_after(steps: usize, threads: usize) -> Vec<(u64, u64)> {
    let set = vec![format!("solver.threads={threads}"), "solver.l0=0.02".into()];
    let case = CaseFile::load("cases/wedge45_drop.toml".as_ref(), &set).expect("case loads");
    let mut run = Run::new(case, "wedge45_drop").expect("scene builds");
    for _ in 0..steps {
        run.step().expect("step succeeds");
    }
    let p = run.sim().particles();
    p.position
        .iter()
        .map(|x| (x.x.to_bits(), x.y.to_bits()))
        .collect()
}

#[test]
fn two_runs_on_two_threads_agree_exactly() {
    // 150 steps at l0 = 0.02 m take the wedge through the impact.
    assert_eq!(positions_after(150, 2), positions_after(150, 2));
}

#[test]
fn more_threads_than_two_agree_with_one_thread() {
    // Four threads cut the pressure matrix into several blocks with
    // separator rows between them (more cuts than the 2-thread tests
    // make); on any machine the run is the same run twice, and it differs
    // from the 1-thread run only by the solver tolerance's round-off,
    // which 150 steps through the impact amplify to far below a spacing.
    let four = positions_after(150, 4);
    assert_eq!(four, positions_after(150, 4));
    let one = positions_after(150, 1);
    let l0 = 0.02;
    let worst = four
        .iter()
        .zip(&one)
        .map(|(a, b)| {
            let dx = f64::from_bits(a.0) - f64::from_bits(b.0);
            let dy = f64::from_bits(a.1) - f64::from_bits(b.1);
            dx.hypot(dy)
        })
        .fold(0.0, f64::max);
    println!("largest position difference, 4 threads against 1: {worst:.3e} m");
    assert!(worst < 0.01 * l0, "{worst} m");
}
