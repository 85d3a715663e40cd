use hipso::core::config::Config;
use hipso::core::design::*;
use hipso::core::problem::Problem;
fn main() {
    let p = Problem::new(Config::paper()).unwrap();
    for mode in [Mode::Paper, Mode::Robust] {
        let t = std::time::Instant::now();
        let d = design(&p, mode, Hooks::default());
        match d {
            Ok(d) => println!(
                "{mode:?}: gains {:?}\n  mean {:.6e} nominal {:.6e} evals {} elapsed {:.3}s eps {:?} maxre {:.4}",
                d.gains,
                d.mean_ise,
                d.nominal_ise,
                d.evaluations,
                d.elapsed_s,
                d.eps,
                d.verification.max_real_part
            ),
            Err(e) => println!("{mode:?}: {e}"),
        }
        println!("  {:?}", t.elapsed());
    }
    let f = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];
    let c = p.cost_at(&p.qbox.nominal_q());
    let t = std::time::Instant::now();
    let mut s = 0.0;
    for _ in 0..100000 {
        s += c.ise(std::hint::black_box(&f));
    }
    println!(
        "paper nominal ise {:.6e}, {:?}/eval",
        s / 1e5,
        t.elapsed() / 100000
    );
}
