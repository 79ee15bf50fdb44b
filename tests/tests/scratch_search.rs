use gaitfind_acceptance::*;
use gaitfind_search::*;
#[test]
fn k1() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1");
    let mut ws = map.workspace();
    let mut r = [0.0; 2];
    let c = map.eval(&[1.5505189108054311, 11.73304389640534], &mut r, &mut ws).unwrap();
    println!("t={} r={:?}", c.t, r);
    let t0 = std::time::Instant::now();
    let grid = default_grid(&map, None).unwrap();
    let rep = search(&map, Some(&grid), &[], &SearchOptions::default(), &|_| {}).unwrap();
    println!("elapsed {:?} seeds {} failures {}", t0.elapsed(), rep.starts.len(), rep.failures());
    for s in &rep.solutions { println!("{:?} |r|={:e} digits={} T/2={} E/Eref={:?} D={:?} {:?} rev={:?}", s.x, s.residual_norm, s.digits, s.half_period, s.energy_ratio, s.spacing, s.travel, s.reversals); }
}
