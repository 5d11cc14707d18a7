//! The same input gives the same output, bit for bit, on any thread count.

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
fn one_two_and_four_threads_agree_exactly() {
    // The preconditioner's blocks come from `solver.ppe_blocks`, not from
    // the thread count, and every parallel sum is taken over fixed blocks:
    // 150 steps through the impact give the same bits on 1, 2 or 4 threads.
    let two = positions_after(150, 2);
    assert_eq!(two, positions_after(150, 1), "1 thread against 2");
    assert_eq!(two, positions_after(150, 4), "4 threads against 2");
}
