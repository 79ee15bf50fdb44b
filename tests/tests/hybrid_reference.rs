//! Release-and-flight gaits: docs/physics.md §4.2 ricochetal, §4.4 three-link and §4.5
//! five-link, from the model files through the public API.

use std::sync::Arc;

use gaitfind_acceptance::{half_map, model, model_with};
use gaitfind_dynamics::ode::{Method, Solver, Stop, Tolerances};
use gaitfind_dynamics::{Eom, Model, MultibodySystem, Root};
use gaitfind_search::{default_grid, search, HalfMap, ModelHalfMap, Newton, Par, SearchOptions};

#[test]
fn rigid_body_ricochetal_at_45_degrees() {
    // docs/physics.md §4.2: θ_rel = 45°, θ̇_arm = 12 → θ̇_body = −9.993972627698206 (to 1e-8).
    let m = model("rigid_body_arm");
    let map = half_map("rigid_body_arm", &m, "ricochet");
    assert_eq!(map.n_phases(), 2);
    let nr = Newton::default().solve(&map, &[-9.0], &mut map.workspace());
    assert!(nr.converged(), "{nr:?}");
    assert!(
        (nr.x[0] + 9.993972627698206).abs() < 1e-8,
        "theta_body rate {} (tol 1e-8)",
        nr.x[0]
    );
}

/// Position and velocity of the swing hand at the mirror image of the release: integrate the
/// flight from the apex for as long as the flight took to reach it.
fn swing_hand_at_mirrored_release(
    m: &Model,
    map: &ModelHalfMap,
    x: &[f64],
    root: (&str, &str),
    hand: (&str, &str),
) -> ([f64; 2], [f64; 2]) {
    let mut ws = map.workspace();
    let mut r = vec![0.0; map.n_conditions()];
    map.eval(x, &mut r, &mut ws).expect("half-map");
    let times = ws.phase_times().to_vec();
    let (t_rel, t_apex) = (times[0], times[1]);
    let flight = m
        .rerooted(root.0, root.1, Root::Floating, &[])
        .expect("flight model");
    let eom = Arc::new(Eom::new(&flight));
    let n = eom.n_coords();
    let mut sys = MultibodySystem::new(eom.clone());
    let mut s = Solver::new(Method::Dopri5, 2 * n, Tolerances::scalar(1e-13, 1e-13)).unwrap();
    s.reset(t_apex, ws.end_state()).unwrap();
    let stop = s
        .integrate(&mut sys, &mut (), 2.0 * t_apex - t_rel, &mut ())
        .unwrap();
    assert!(matches!(stop, Stop::Reached { .. }));
    let (_, y) = s.state();
    let (b, p) = flight.find_point(hand.0, hand.1).unwrap();
    let k = eom.point(b, p, &y[..n], &y[n..], None, None);
    (k.pos, k.vel)
}

/// The grabbing hand is at ceiling height and at rest (both to 1e-9).
fn assert_arrives_at_rest(pos: [f64; 2], vel: [f64; 2]) {
    assert!(
        pos[1].abs() < 1e-9,
        "swing hand height at the grab {} (tol 1e-9)",
        pos[1]
    );
    assert!(
        vel[0].hypot(vel[1]) < 1e-9,
        "swing hand speed at the grab {vel:?} (tol 1e-9)"
    );
}

#[test]
fn three_link_at_20_degrees_from_printed_rates() {
    // docs/physics.md §4.4: Newton from the dissertation's printed rates converges to the root to 1e-8;
    // release at 0.0377486 s, apex at 0.2067624 s (printed to 7 digits).
    let m = model("three_link");
    let map = half_map("three_link", &m, "ricochet").with_tolerance(1e-12);
    let printed = [9.991543419533, 3.500844111575, -6.919968841782];
    let mut ws = map.workspace();
    let mut r = [0.0; 3];
    map.eval(&printed, &mut r, &mut ws).unwrap();
    let r_printed = r.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(
        r_printed > 1e-8 && r_printed < 1e-4,
        "printed rates satisfy the conditions only roughly: {r_printed:e}"
    );
    let nr = Newton::default().solve(&map, &printed, &mut ws);
    assert!(nr.converged(), "{nr:?}");
    let want = [9.99154407961616, 3.5008409269869265, -6.91996998252932];
    for i in 0..3 {
        assert!(
            (nr.x[i] - want[i]).abs() < 1e-8,
            "rate {i}: {} vs {} (tol 1e-8)",
            nr.x[i],
            want[i]
        );
    }
    map.eval(&nr.x, &mut r, &mut ws).unwrap();
    let t = ws.phase_times().to_vec();
    assert!(
        (t[0] - 0.0377486).abs() < 1e-7 && (t[1] - 0.2067624).abs() < 1e-7,
        "phase times {t:?}"
    );
    let (pos, vel) =
        swing_hand_at_mirrored_release(&m, &map, &nr.x, ("support", "hand"), ("swing", "hand"));
    assert_arrives_at_rest(pos, vel);
}

#[test]
fn five_link_at_22_3_degrees_from_the_locked_elbow_gait() {
    // docs/physics.md §4.5. The rough guess: scan the three-link model at the same release angle, and
    // take its gait with the elbows locked (forearm rates = upper-arm rates).
    let theta = 22.3f64.to_radians();
    let m3 = model_with("three_link", &[("theta_rel", theta)]);
    let map3 = half_map("three_link", &m3, "ricochet");
    let grid = default_grid(&map3, Some(&[9])).unwrap();
    let rep = search(
        &map3,
        Some(&grid),
        &[],
        &SearchOptions {
            par: Par::all(),
            ..SearchOptions::default()
        },
        &|_| {},
    )
    .unwrap();
    let g3 = rep
        .solutions
        .first()
        .expect("a three-link gait at 22.3 degrees");
    let guess = [g3.x[0], g3.x[0], g3.x[1], g3.x[1], g3.x[2]];
    let m5 = model("five_link");
    let map5 = half_map("five_link", &m5, "ricochet").with_tolerance(1e-12);
    let nr = Newton::default().solve(&map5, &guess, &mut map5.workspace());
    assert!(nr.converged() && nr.residual_norm < 1e-10, "{nr:?}");
    let (pos, vel) = swing_hand_at_mirrored_release(
        &m5,
        &map5,
        &nr.x,
        ("support_fore", "hand"),
        ("swing_fore", "hand"),
    );
    assert_arrives_at_rest(pos, vel);
}

#[test]
fn point_mass_flight_time_and_spacing_match_closed_forms() {
    // docs/physics.md §4.1 (l = 0.55): T_f = 2 v sinθ/g, D = 2 l sinθ + v² sin2θ/g, including the
    // backward flight past θ = π/2. The half-map ends at the flight apex, so the "first
    // return to arm's length" trap of the backward case does not arise.
    for (w0, deg, t_f, d) in [
        (5.0, 30.0, 0.25211136723249816, 1.0899884794986687),
        (7.0, 100.0, 0.29491998664119096, 1.0080628359017056),
    ] {
        let m = model_with("point_mass", &[("theta_rel", f64::to_radians(deg))]);
        let map = half_map("point_mass", &m, "ricochet").with_tolerance(1e-13);
        let mut ws = map.workspace();
        let mut r = [0.0];
        map.eval(&[w0], &mut r, &mut ws).unwrap();
        let t = ws.phase_times().to_vec();
        let flight = 2.0 * (t[1] - t[0]);
        let spacing = r[0] + m.parameters().get("D_target").unwrap();
        assert!(
            (flight - t_f).abs() < 1e-12,
            "{deg} deg: flight time {flight} vs {t_f} (tol 1e-12)"
        );
        assert!(
            (spacing - d).abs() < 1e-12,
            "{deg} deg: spacing {spacing} vs {d} (tol 1e-12)"
        );
        // and Newton inverts it: the start rate for that spacing
        let m2 = model_with(
            "point_mass",
            &[("theta_rel", f64::to_radians(deg)), ("D_target", d)],
        );
        let map2 = half_map("point_mass", &m2, "ricochet").with_tolerance(1e-13);
        let nr = Newton::default().solve(&map2, &[w0 + 0.3], &mut map2.workspace());
        assert!(
            nr.converged() && (nr.x[0] - w0).abs() < 1e-10,
            "{deg} deg: {nr:?}"
        );
    }
}

fn solve_report(
    file: &str,
    search_name: &str,
    start: Option<&[f64]>,
) -> Vec<gaitfind_search::GaitReport> {
    let m = model(file);
    let map = half_map(file, &m, search_name);
    let opts = SearchOptions {
        par: Par::all(),
        ..SearchOptions::default()
    };
    match start {
        Some(x) => {
            search(&map, None, &[x.to_vec()], &opts, &|_| {})
                .unwrap()
                .solutions
        }
        None => {
            let grid = default_grid(&map, None).unwrap();
            search(&map, Some(&grid), &[], &opts, &|_| {})
                .unwrap()
                .solutions
        }
    }
}

fn watched(g: &gaitfind_search::GaitReport, expr: &str) -> (f64, f64) {
    let w = g
        .watch
        .iter()
        .find(|w| w.0 == expr)
        .unwrap_or_else(|| panic!("no watch {expr}"));
    (w.1, w.2)
}

#[test]
fn rimless_wheel_instantaneous_transfer_by_scan() {
    // docs/physics.md §4.6: φ̇ = −10.177410583917 (to 1e-9) from a 1-D scan; the old stance foot dips
    // through the floor at weight shift, and gaitfind reports how deep.
    let sols = solve_report("rimless_wheel", "transfer", None);
    let g = sols
        .iter()
        .find(|s| (s.x[0] + 10.177410583917).abs() < 1e-9)
        .unwrap_or_else(|| panic!("{:?}", sols.iter().map(|s| &s.x).collect::<Vec<_>>()));
    let (dip, _) = watched(g, "y_wheel_back");
    assert!(
        dip < -1e-3,
        "old stance foot's lowest point {dip} m: it must dip below the floor"
    );
}

#[test]
fn walker_reference_gait_and_its_reports() {
    // docs/physics.md §4.7: (φ, θ̇_t) = (1.3803660427724973, −31.370319355293493) to 1e-8, step time
    // ≈ 0.5846 s; the trailing foot accelerates upward at lift-off (+2.52 m/s²); the swing
    // foot scuffs and the stance foot must pull on the floor at some instant (reported).
    let sols = solve_report("walker", "step", Some(&[1.38, -31.37]));
    let g = &sols[0];
    assert!(
        (g.x[0] - 1.3803660427724973).abs() < 1e-8,
        "phi {} (tol 1e-8)",
        g.x[0]
    );
    assert!(
        (g.x[1] + 31.370319355293493).abs() < 1e-8,
        "torso rate {} (tol 1e-8)",
        g.x[1]
    );
    assert!(
        (2.0 * g.half_period - 0.5846).abs() < 1e-4,
        "step time {}",
        2.0 * g.half_period
    );
    let lift = g
        .at_start
        .iter()
        .find(|a| a.0 == "ay_swing_foot")
        .unwrap()
        .1;
    assert!(
        (lift - 2.52).abs() < 0.01,
        "lift-off acceleration {lift} m/s^2"
    );
    let (scuff, _) = watched(g, "y_swing_foot");
    assert!(
        scuff < 0.0,
        "the swing foot dips below the ground mid-swing: {scuff} m"
    );
    let (fmin, fmax) = watched(g, "fy_pin");
    assert!(
        fmin < 0.0 && fmax > 0.0,
        "stance normal force range [{fmin}, {fmax}] N: the published gait needs a pulling foot"
    );
}

#[test]
fn rimless_wheel_double_stance_by_scan_meets_the_four_touchdown_conditions() {
    // docs/physics.md §4.6 (n = 4): a 1-D scan of the torso rate finds gaits whose next foot arrives
    // with zero height, velocity and vertical acceleration (< 1e-9) and negative vertical
    // jerk at the end of the mirrored step (Table 4.1), from the single symmetric condition.
    let sols = solve_report("rimless_wheel_double_stance", "double_stance", None);
    assert!(!sols.is_empty());
    let good: Vec<_> = sols
        .iter()
        .filter(|s| {
            let t = s.touchdown.as_ref().expect("touchdown point named");
            t.height.abs() < 1e-9
                && t.velocity[0].hypot(t.velocity[1]) < 1e-9
                && t.acceleration[1].abs() < 1e-9
                && t.jerk[1] < 0.0
        })
        .collect();
    assert!(
        !good.is_empty(),
        "{:?}",
        sols.iter()
            .map(|s| (&s.x, &s.touchdown))
            .collect::<Vec<_>>()
    );
}

#[test]
fn continuation_of_the_three_link_gait_in_the_release_angle() {
    // Continuation of a plain parameter: carry the 20° three-link gait to 22.3°
    // by pseudo-arclength in theta_rel, and compare with Newton at 22.3° directly.
    use gaitfind_search::{Continuation, ContinuationStop};
    let map = half_map("three_link", &model("three_link"), "ricochet");
    let build = |p: f64| map.at_parameter("theta_rel", p);
    let start = [9.99154407961616, 3.5008409269869265, -6.91996998252932];
    let (a, b) = (20f64.to_radians(), 22.3f64.to_radians());
    let branch = Continuation::new(a, b)
        .run(&build, &start, &mut |_| std::ops::ControlFlow::Continue(()))
        .unwrap();
    assert_eq!(branch.stop, ContinuationStop::Reached, "{:?}", branch.stop);
    let end = branch.points.last().unwrap();
    assert_eq!(end.p, b);
    let map = build(b).unwrap();
    let nr = Newton::default().solve(&map, &end.x, &mut map.workspace());
    assert!(nr.converged());
    for i in 0..3 {
        assert!(
            (nr.x[i] - end.x[i]).abs() < 1e-8,
            "{:?} vs {:?}",
            nr.x,
            end.x
        );
    }
    // and it is the gait the 9×9×9 scan at 22.3° finds
    assert!((end.x[0] - 10.103401662754422).abs() < 1e-7, "{:?}", end.x);
    assert!(branch.points.len() >= 3 && branch.folds.is_empty());
}

#[test]
fn three_to_five_links_by_inertial_coupling_homotopy() {
    // Elbow inertial couplings carry the locked-elbow (three-link) gait at 22.3°
    // from eps = 0.01 to eps = 1, where the end point solves the plain five-link model.
    use gaitfind_search::{Continuation, ContinuationStop};
    let theta = 22.3f64.to_radians();
    let m3 = model_with("three_link", &[("theta_rel", theta)]);
    let map3 = half_map("three_link", &m3, "ricochet");
    let g3 = Newton::default().solve(&map3, &[10.1, 1.8, -8.6], &mut map3.workspace());
    assert!(g3.converged());
    let start = [g3.x[0], g3.x[0], g3.x[1], g3.x[1], g3.x[2]];
    let map = half_map("five_link", &model("five_link"), "ricochet");
    let build = |e: f64| map.at_parameter("eps", e);
    let t0 = std::time::Instant::now();
    let branch = Continuation::new(0.01, 1.0)
        .run(&build, &start, &mut |_| std::ops::ControlFlow::Continue(()))
        .unwrap();
    eprintln!(
        "3 -> 5 link continuation: {} points, {} folds, {:.2} s",
        branch.points.len(),
        branch.folds.len(),
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(branch.stop, ContinuationStop::Reached, "{:?}", branch.stop);
    let end = branch.points.last().unwrap();
    let m5 = model("five_link");
    let map5 = half_map("five_link", &m5, "ricochet").with_tolerance(1e-12);
    let nr = Newton::default().solve(&map5, &end.x, &mut map5.workspace());
    assert!(nr.converged() && nr.residual_norm < 1e-10, "{nr:?}");
    let (pos, vel) = swing_hand_at_mirrored_release(
        &m5,
        &map5,
        &nr.x,
        ("support_fore", "hand"),
        ("swing_fore", "hand"),
    );
    assert_arrives_at_rest(pos, vel);
    eprintln!("five-link gait from the homotopy: {:?}", nr.x);
}

#[test]
fn pseudo_arclength_follows_a_fold_that_natural_stepping_cannot() {
    // Point mass at w0 = 5: the handhold spacing has a maximum over the release angle, so the
    // branch "release angle for spacing D" turns back at D_max. Pseudo-arclength goes round
    // the fold and comes back down in D; natural stepping stalls at the fold.
    use gaitfind_search::{Continuation, ContinuationStop, Stepping};
    let map = half_map("point_mass", &model("point_mass"), "release_angle");
    let build = |d: f64| map.at_parameter("D_target", d);
    let (a, b) = (1.0899884794986687, 1.3);
    let start = [30f64.to_radians()];
    let go = |stepping| {
        let mut c = Continuation::new(a, b);
        c.stepping = stepping;
        c.run(&build, &start, &mut |_| std::ops::ControlFlow::Continue(()))
            .unwrap()
    };
    let arc = go(Stepping::PseudoArclength);
    assert_eq!(arc.folds.len(), 1, "{:?}", arc.stop);
    let fold = &arc.points[arc.folds[0]];
    assert!(
        (fold.p - 1.2265).abs() < 1e-3 && (fold.x[0] - 0.777).abs() < 0.02,
        "fold at {} {:?}",
        fold.p,
        fold.x
    );
    assert!(
        matches!(arc.stop, ContinuationStop::LeftRange { .. }),
        "{:?}",
        arc.stop
    );
    assert!(
        arc.points.last().unwrap().x[0] > fold.x[0],
        "past the fold the release angle keeps growing"
    );
    let nat = go(Stepping::Natural);
    match nat.stop {
        ContinuationStop::MinStep { p, .. } => assert!(
            (p - 1.2265).abs() < 1e-3,
            "natural stepping stalls at the fold, here {p}"
        ),
        s => panic!("natural stepping should stall at the fold: {s:?}"),
    }
}

#[test]
fn one_link_to_two_links_by_inertial_coupling() {
    // docs/physics.md §5: from the trivial straight-link gait (phi = pi) at small eps, the inertially
    // coupled branch reaches eps = 1 at a two-link gait with phi > pi (hinge above the
    // ceiling). Its state in the middle of the swing, time-reversed, is a gait of the plain
    // two-link model's k = 1 search: re-solved there, ‖r‖ < 1e-10.
    use gaitfind_search::{Continuation, ContinuationStop};
    let map = half_map("one_to_two_link", &model("one_to_two_link"), "split");
    let build = |e: f64| map.at_parameter("eps", e);
    let branch = Continuation::new(0.001, 1.0)
        .run(&build, &[std::f64::consts::PI], &mut |_| {
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
    assert_eq!(branch.stop, ContinuationStop::Reached);
    let phi = branch.points.last().unwrap().x[0];
    assert!(phi > std::f64::consts::PI + 0.1, "phi = {phi}");
    let first = &branch.points[0];
    assert!(
        (first.x[0] - std::f64::consts::PI).abs() < 0.05,
        "the branch starts near the straight link: {}",
        first.x[0]
    );
    let map = build(1.0).unwrap();
    let mut ws = map.workspace();
    let mut r = [0.0];
    map.eval(&[phi], &mut r, &mut ws).unwrap();
    let y = ws.end_state().to_vec();
    let two = model("two_link");
    let k1 = half_map("two_link", &two, "k1");
    let nr = Newton::default().solve(&k1, &[-y[2], -y[3]], &mut k1.workspace());
    assert!(nr.converged() && nr.residual_norm < 1e-10, "{nr:?}");
    assert!(
        (nr.x[0] + y[2]).abs() < 1e-6 && (nr.x[1] + y[3]).abs() < 1e-6,
        "{:?} vs {:?}",
        nr.x,
        &y[2..]
    );
}

#[test]
fn damper_and_spring_coupling_homotopies() {
    // docs/physics.md §5's other couplings of the split link. What we find: the damper branch
    // (b = (1 − eps)/eps) reaches eps = 1 at the same two-link gait as the inertial one;
    // the spring branch (k = m g l / eps) from the straight link turns back at a fold near
    // eps ≈ 4.85 instead of reaching the uncoupled model.
    use gaitfind_search::{Continuation, ContinuationStop};
    let run = |set: &'static str, param: &'static str, a: f64, b: f64| {
        let map = half_map(
            "one_to_two_link",
            &model_with("one_to_two_link", &[(set, 1.0)]),
            "split",
        );
        let build = |e: f64| map.at_parameter(param, e);
        Continuation::new(a, b)
            .run(&build, &[std::f64::consts::PI], &mut |_| {
                std::ops::ControlFlow::Continue(())
            })
            .unwrap()
    };
    let damper = run("damper_on", "eps_d", 0.001, 1.0);
    assert_eq!(damper.stop, ContinuationStop::Reached);
    assert!((damper.points.last().unwrap().x[0] - 5.363053511).abs() < 1e-6);
    let spring = run("spring_on", "eps_s", 0.01, 20.0);
    assert_eq!(spring.folds.len(), 1, "{:?}", spring.stop);
    assert!((spring.points[spring.folds[0]].p - 4.85).abs() < 0.1);
}
