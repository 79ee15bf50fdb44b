//! Crossing bookkeeping in continuation: a pendulum whose section event
//! `θ + c t − h` (rising) gains a crossing in an earlier swing, or loses the tracked one, as
//! the start rate grows or shrinks along the branch.

use gaitfind_dynamics::Model;
use gaitfind_search::{Continuation, ContinuationStop, ModelHalfMap, SearchSpec};

const MODEL: &str = r#"
name = "drifting_section"
description = "a pendulum with a section event that drifts in time"

[parameters]
q = 1.4
h = 0.5
c = 0.1

[root]
body = "link"
kind = "pinned"

[[body]]
name = "link"
mass = 1
inertia = "1/12"
com = 0.5
points = { tip = 1 }

[search.s]
unknowns = [{ name = "w", range = [0, 3] }]
start.rates = { link = "w" }
section = { event = "th_link + c*t - h", direction = "rising", occurrence = 1, t_max = 10 }
conditions = ["w - q"]
"#;

/// The search `s` of [`MODEL`] as written (at q = 1.4); continuation rebuilds it at q.
fn map() -> ModelHalfMap {
    let model = Model::from_toml_str(MODEL).expect("model");
    let table: toml::Table = toml::from_str(MODEL).unwrap();
    let spec: SearchSpec = table["search"]["s"].clone().try_into().unwrap();
    ModelHalfMap::new(&model, "s", &spec).expect("valid search")
}

/// The largest change of the section time between neighbouring branch points.
fn largest_time_step(b: &gaitfind_search::Branch) -> f64 {
    b.points
        .windows(2)
        .map(|w| (w[1].half_period - w[0].half_period).abs())
        .fold(0.0, f64::max)
}

#[test]
fn an_earlier_crossing_is_recounted_and_the_orbit_followed() {
    // At w = 1.4 the first swing stays below the section, the second reaches it (t ≈ 2.1 s);
    // near w ≈ 1.8 the first swing's crest reaches it too, at t ≈ 0.4 s.
    let map = map();
    let branch = Continuation::new(1.4, 2.2)
        .run(&|q| map.at_parameter("q", q), &[1.4], &mut |_| {
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
    assert_eq!(branch.stop, ContinuationStop::Reached, "{:?}", branch.stop);
    assert_eq!(branch.crossings.len(), 1, "{:?}", branch.crossings);
    let c = &branch.crossings[0];
    assert_eq!((c.phase, c.occurrence), (0, (1, 2)));
    assert!(
        c.p.0 > 1.6 && c.p.1 < 2.0,
        "the change lies between {:?}",
        c.p
    );
    assert!(
        c.t.0 > 1.5 && c.t.1 < 1.0,
        "the old count jumped from {} to {} s",
        c.t.0,
        c.t.1
    );
    // The followed orbit stays in the second swing: its section time moves smoothly.
    let end = branch.points.last().unwrap();
    assert!(
        end.half_period > 1.5,
        "end section time {}",
        end.half_period
    );
    assert!(
        largest_time_step(&branch) < 0.1,
        "{}",
        largest_time_step(&branch)
    );
}

#[test]
fn a_lost_crossing_ends_the_branch() {
    // Going down in w, the second swing's crest drops below the section near w ≈ 1.1: the
    // tracked crossing disappears and the next one is a swing later.
    let map = map();
    let branch = Continuation::new(1.4, 0.8)
        .run(&|q| map.at_parameter("q", q), &[1.4], &mut |_| {
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
    let ContinuationStop::CrossingLost { p, phase } = branch.stop else {
        panic!("{:?}", branch.stop);
    };
    assert_eq!(phase, 0);
    assert!(p > 1.0 && p < 1.3, "lost after q = {p}");
    let c = branch.crossings.last().unwrap();
    assert_eq!(c.occurrence, (1, 1));
    assert!(c.t.1 > c.t.0 + 1.0, "the old count jumped later: {:?}", c.t);
    assert!(largest_time_step(&branch) < 0.1);
}

#[test]
fn a_time_triggered_release_has_the_angle_triggered_gait_as_its_root() {
    use gaitfind_acceptance::{half_map, model, model_with};
    use gaitfind_search::{HalfMap, Newton};
    // The three-link gait at 20° (docs/physics.md §4.4), released by angle...
    let m = model("three_link");
    let by_angle = half_map("three_link", &m, "ricochet").with_tolerance(1e-12);
    let mut ws = by_angle.workspace();
    let g = Newton::default().solve(&by_angle, &[9.99, 3.50, -6.92], &mut ws);
    assert!(g.converged(), "{g:?}");
    let mut r = [0.0; 3];
    by_angle.eval(&g.x, &mut r, &mut ws).unwrap();
    let t_rel = ws.phase_times()[0];
    // ...is the root of the search that releases at that time.
    let mt = model_with("three_link", &[("t_release", t_rel)]);
    let by_time = half_map("three_link", &mt, "ricochet_timed").with_tolerance(1e-12);
    let mut wt = by_time.workspace();
    let gt = Newton::default().solve(&by_time, &[9.99, 3.50, -6.92], &mut wt);
    assert!(gt.converged(), "{gt:?}");
    for i in 0..3 {
        assert!(
            (gt.x[i] - g.x[i]).abs() < 1e-8,
            "rate {i}: {} vs {}",
            gt.x[i],
            g.x[i]
        );
    }
    by_time.eval(&gt.x, &mut r, &mut wt).unwrap();
    assert!((wt.phase_times()[0] - t_rel).abs() < 1e-12);
}

#[test]
fn the_five_link_branch_stalls_next_to_a_release_crossing_change() {
    // Going down in the elbow coupling from the gibbon-like five-link gait at 22.3°: the
    // branch folds near eps ≈ 0.9875 and then stalls near 0.9906, where the support
    // forearm touches theta_rel before the tracked release (an earlier crossing appears).
    // The corrector cannot cross it (the event-time derivative blows up at the tangency);
    // the stop says so. Found with this code; no published value.
    use gaitfind_acceptance::{half_map, model};
    // Models past eps = 1 (the difference quotient in eps) have a singular mass matrix: the
    // build reports it as an error instead of panicking.
    let map = half_map("five_link", &model("five_link"), "ricochet");
    let build = |e: f64| map.at_parameter("eps", e);
    let start = [
        13.696793216368725,
        -2.479151711232877,
        7.926151180095954,
        -1.703027970291444,
        -5.636289251021193,
    ];
    let branch = Continuation::new(1.0, 0.01)
        .run(&build, &start, &mut |_| std::ops::ControlFlow::Continue(()))
        .unwrap();
    assert_eq!(branch.folds.len(), 1);
    assert!((branch.points[branch.folds[0]].p - 0.9875).abs() < 1e-3);
    let ContinuationStop::MinStep { p, near_crossing } = branch.stop else {
        panic!("{:?}", branch.stop);
    };
    assert!((p - 0.9906).abs() < 1e-3, "{p}");
    let (phase, _, t_at, t_there) = near_crossing.expect("the crossing change is found");
    assert_eq!(phase, 0, "the release");
    assert!(
        t_there < t_at - 0.01,
        "an earlier release crossing: {t_at} -> {t_there}"
    );
}
