//! The report: analysis on measured maxima and budgets, serializable as timing.json.

use crate::burn;
use dfac_executive::{Config, Executive, Lockstep, TaskSpec, TaskTable, TimingReport};
use std::time::Duration;

#[test]
fn report_serializes_with_rta_on_measured_maxima_and_budgets() {
    let mut a = |_: u64, _: &mut ()| burn(2_000);
    let mut b = |_: u64, _: &mut ()| burn(5_000);
    let table = TaskTable::<(), 2>::builder()
        .task(
            TaskSpec::new("a", 1).budget(Duration::from_millis(10)),
            &mut a,
        )
        .task(
            TaskSpec::new("b", 2)
                .offset(1)
                .budget(Duration::from_millis(50)),
            &mut b,
        )
        .build()
        .unwrap();
    let mut exec = Executive::new(table, Lockstep::new(), Config::default());
    exec.run_for(400, &mut ());
    let r = exec.report();
    assert_eq!(r.tasks.len(), 2);
    assert_eq!((r.tasks[0].releases, r.tasks[1].releases), (400, 200));
    assert!(r.tasks[1].exec_wall.min_ns >= 5_000);
    for t in &r.tasks {
        assert!(t.pwcet.is_some() != t.pwcet_unavailable.is_some(), "{t:?}");
        assert!(t.exec_cpu.is_some());
    }
    assert!(r.rta_measured.schedulable && r.rta_measured.frame_fits);
    // Budgets: U = 10/100 + 50/200 = 0.35; b's response = 50 + ceil(60/100) 10 = 60 ms.
    let budget = r.rta_budget.as_ref().unwrap();
    assert!((budget.utilisation - 0.35).abs() < 1e-12);
    assert_eq!(budget.tasks[1].response_ns, 60_000_000);
    assert_eq!(budget.frame_demand_ns, 60_000_000);
    let json = serde_json::to_string(&r).unwrap();
    let back: TimingReport = serde_json::from_str(&json).unwrap();
    assert_eq!(back.tasks[1].name, "b");
    assert_eq!(back.counters, r.counters);
}

#[test]
fn a_deferred_mbpta_completes_into_the_same_report() {
    // A campaign builds the report without the MBPTA and runs it for kept runs only: the
    // completed report must be the one `report` builds, pWCET and tests included.
    let mut a = |k: u64, _: &mut ()| burn(1_000 + (k % 7) * 150);
    let table = TaskTable::<(), 1>::builder()
        .task(TaskSpec::new("a", 1), &mut a)
        .build()
        .unwrap();
    let mut exec = Executive::new(table, Lockstep::new(), Config::default());
    exec.run_for(1_000, &mut ());
    let (mut deferred, mbpta) = exec.report_deferred();
    let t = &deferred.tasks[0];
    assert!(t.pwcet.is_none() && t.mbpta_tests.is_empty());
    assert_eq!(
        t.pwcet_unavailable.as_deref(),
        Some(dfac_executive::report::MBPTA_PENDING)
    );
    mbpta.complete(&mut deferred);
    let full = exec.report();
    assert_eq!(
        serde_json::to_value(&deferred).unwrap(),
        serde_json::to_value(&full).unwrap()
    );
    assert!(full.tasks[0].pwcet.is_some() || !full.tasks[0].mbpta_tests.is_empty());
}
