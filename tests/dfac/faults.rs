use dfac::scenario::{Overrides, Scenario};
use dfac_sim::Plant;
use dfac_tasks::dfac::health;

#[test]
fn gps_outage_and_star_tracker_switch_are_ridden_through() {
    // A 300 s GPS outage at 5000 s and a cold-redundant star-tracker switch at 6000 s (10 s
    // without attitude measurement), mean solar activity.
    let text = "[plant.gps]\noutage_s = [5000.0, 5300.0]\n\
                [plant.star_tracker]\nswitch_at_s = 6000.0\nswitch_outage_s = 10.0\n\
                [plant.atmosphere]\nsolar = \"mean\"\n";
    let scn = Scenario::load(Some((text, "faults")), &Overrides::default()).unwrap();
    let mut plant = Plant::new(&scn.plant, 4).unwrap();
    let (mut s, _) = plant.initial();
    let (mut lost, mut missing, mut switched) = (0u32, 0u32, 0u32);
    let mut worst_q: f64 = 0.0;
    let ((), dfac) = dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |d| {
        for i in 0..75_000u64 {
            let c = d.step(&s);
            lost += u32::from(c.health & health::GPS_LOST != 0);
            missing += u32::from(c.health & health::STU_MISSING != 0);
            switched += u32::from(c.health & health::STU_SWITCHED != 0);
            let (s2, t) = plant.step(&c);
            s = s2;
            if i > 36_000 {
                worst_q = t.euler.iter().fold(worst_q, |m, q| m.max(q.abs()));
            }
        }
    })
    .unwrap();
    // GPS lost is raised 30 s into the outage and cleared by the first fix after it.
    assert!((2_600..=2_800).contains(&lost), "GPS_LOST frames {lost}");
    // The switch: one frame flags the new unit, 10 s (100 frames) run on prediction.
    assert_eq!(switched, 1);
    assert_eq!(missing, 100);
    assert_eq!(dfac.counters().stu_missing, 100);
    // Attitude stays within 300 urad of LORF through both events, inside TABLE 1's F0 RMS
    // bound of 370 urad (nominal runs stay within ~60 urad; the LORF re-convergence after
    // the outage and the new unit's 10 urad misalignment add transients).
    assert!(worst_q < 300e-6, "max |q| {worst_q:e} rad");
}
