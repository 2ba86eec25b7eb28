use std::path::PathBuf;
use tandem_sim::scenario::run::run;
use tandem_sim::scenario::Scenario;
#[test]
fn dbg() {
    let file = std::env::var("FILE").unwrap_or("../scenarios/tapping-contention.toml".into());
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(file);
    let s = Scenario::load(&p).unwrap();
    let want = std::env::var("VARIANT").unwrap_or("proactive".into());
    let t0: f64 = std::env::var("T0")
        .map(|s| s.parse().unwrap())
        .unwrap_or(0.0);
    let t1: f64 = std::env::var("T1")
        .map(|s| s.parse().unwrap())
        .unwrap_or(16.0);
    let st: usize = std::env::var("ST")
        .map(|s| s.parse().unwrap())
        .unwrap_or(100);
    for (name, v) in s.expand() {
        if name.as_deref() != Some(want.as_str()) {
            continue;
        }
        let o = run(&v, |_| {}).unwrap();
        let mut eff = 0.0;
        let dt = o.records[1].t - o.records[0].t;
        for (k, r) in o.records.iter().enumerate() {
            eff += (r.human_force[0].powi(2) + r.human_force[1].powi(2)).sqrt() * dt;
            if k % st != 0 || r.t < t0 {
                continue;
            }
            let t = &r.telemetry;
            if r.t > t1 {
                break;
            }
            println!("{:6.2} E={:6.1} x=({:+.3},{:+.3}) xd=({:+.3},{:+.3}) int=({:+.3},{:+.3}) w={:>3} ga={:.2} sh={:?} cls={:?} f=({:+.1},{:+.1})", r.t, eff, t.x_meas[0], t.x_meas[1], t.x_des[0], t.x_des[1], r.intended[0], r.intended[1], if t.winner_id == u32::MAX { -1 } else { t.winner_id as i64 }, t.autonomy_gain,
              t.human_scores.iter().take(5).map(|v| (v*100.0).round()/100.0).collect::<Vec<_>>(),
              &t.intention[..5], r.human_force[0], r.human_force[1]);
        }
        for v in &o.verdicts {
            println!("{:?}", (v.criterion.metric.clone(), v.value, v.pass));
        }
    }
}
