use hipso::core::config::Config;
use hipso::core::model::problem::Problem;
use hipso::core::sim::{SimSettings, simulate};
#[test]
fn probe() {
    let pb = Problem::new(Config::from_file("assets/examples/paper-rig.toml").unwrap()).unwrap();
    let f = [0.0, 192.023, 2.0, 20.6716, -23.60723, -12.2377, -2.3109e-6];
    let k = pb.tracking_controller(&f).unwrap();
    for q in [
        vec![1.02, 0.0, 1.65e-11, 550e6],
        vec![1.02, 0.0, 1.65e-11, 689e6],
        vec![1.02, 0.0, 1.65e-11, 895e6],
    ] {
        let p = pb.qbox.point(&q);
        let s = SimSettings {
            horizon: 2.0,
            dt: 1e-4,
            initial_angle_rad: 0.01,
            nonlinear: false,
            plant_limits: false,
        };
        let t = simulate(&pb, &p, &k, &s).unwrap();
        let m = t.u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let cl = pb.closed_loop(&p, &f).unwrap();
        let mut poles = cl.poles();
        poles.sort_by(|a, b| b.0.total_cmp(&a.0));
        eprintln!(
            "q={q:?} diverged={} len={} max|u|={m:e} last u={:e} top poles {:?}",
            t.diverged,
            t.u.len(),
            t.u.last().unwrap(),
            &poles[..3]
        );
    }
    eprintln!("observer: {:?}", k.a.len());
}
