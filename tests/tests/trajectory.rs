//! Whole-cycle trajectories (mirrored half-maps) of found gaits, as drawn by `render`.

use gaitfind_acceptance::{half_map, model};
use gaitfind_search::trajectory::gait_trajectory;
use gaitfind_search::{HalfMap, Newton};

/// The largest relative spread of the energy over the frames.
fn energy_spread(tr: &gaitfind_search::trajectory::Trajectory) -> f64 {
    let e: Vec<f64> = tr.frames.iter().map(|f| f.energy).collect();
    let (lo, hi) = e
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    (hi - lo) / hi.abs().max(1.0)
}

#[test]
fn gait_a_cycle_runs_from_handhold_to_handhold() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1").with_tolerance(1e-12);
    let mut ws = map.workspace();
    let nr = Newton::default().solve(&map, &[1.55, 11.73], &mut ws);
    assert!(nr.converged(), "{nr:?}");
    let tr = gait_trajectory(&map, &nr.x, 0.005).unwrap();
    let (first, last) = (&tr.frames[0], tr.frames.last().unwrap());
    assert!(first.mirrored && !last.mirrored);
    assert!(
        (first.t + last.t).abs() < 1e-15 && last.t > 0.3,
        "{} {}",
        first.t,
        last.t
    );
    // Times increase strictly, through t = 0 exactly once.
    assert!(tr.frames.windows(2).all(|w| w[1].t > w[0].t));
    assert_eq!(tr.frames.iter().filter(|f| f.t == 0.0).count(), 1);
    assert!(tr.hanging, "the brachiator hangs below the ceiling");
    assert_eq!(tr.supports.len(), 1, "one handhold: {:?}", tr.supports);
    let path = tr.trace_path();
    assert_eq!(path.len(), tr.frames.len());
    // The swing hand leaves the ceiling at the mirror image of where it grabs.
    let mx = tr.mirror_x.unwrap();
    assert!(
        mx.abs() < 1e-12,
        "the start hangs straight down: mirror line {mx}"
    );
    let (a, b) = (path[0], *path.last().unwrap());
    assert!(
        a[1].abs() < 1e-9 && b[1].abs() < 1e-9,
        "hand heights {a:?} {b:?}"
    );
    assert!(
        (a[0] + b[0]).abs() < 1e-9 && b[0] > 0.5,
        "hand x {a:?} {b:?}"
    );
    // It leaves and arrives at rest (the mirrored velocity is the time-reversed one).
    let samples: Vec<_> = tr.trace_samples().collect();
    for (t, _, v) in [samples[0], *samples.last().unwrap()] {
        assert!(v[0].hypot(v[1]) < 1e-8, "hand velocity {v:?} at t = {t}");
    }
    // Velocities match the motion of the positions, in both halves.
    for k in [samples.len() / 4, 3 * samples.len() / 4] {
        let ((t0, p0, _), (_, _, v), (t2, p2, _)) = (samples[k - 1], samples[k], samples[k + 1]);
        for i in 0..2 {
            let fd = (p2[i] - p0[i]) / (t2 - t0);
            assert!(
                (fd - v[i]).abs() < 1e-3 * (1.0 + v[i].abs()),
                "frame {k}: {fd} vs {v:?}"
            );
        }
    }
    // In between it stays below the ceiling.
    assert!(path[1..path.len() - 1].iter().all(|p| p[1] < 0.0));
    assert!(
        energy_spread(&tr) < 1e-9,
        "energy spread {}",
        energy_spread(&tr)
    );
}

#[test]
fn ricochetal_cycle_has_flight_on_both_sides() {
    let m = model("three_link");
    let map = half_map("three_link", &m, "ricochet").with_tolerance(1e-12);
    let mut ws = map.workspace();
    let nr = Newton::default().solve(&map, &[9.9915434, 3.5008441, -6.9199688], &mut ws);
    assert!(nr.converged(), "{nr:?}");
    let tr = gait_trajectory(&map, &nr.x, 0.002).unwrap();
    // Flight (phase 1) at both ends, swing (phase 0) in the middle.
    assert_eq!(tr.frames[0].phase, 1);
    assert_eq!(tr.frames.last().unwrap().phase, 1);
    assert_eq!(tr.frames[tr.frames.len() / 2].phase, 0);
    // Consecutive frames are close: no jump at the phase changes or at the mirror.
    let max_jump = tr
        .frames
        .windows(2)
        .flat_map(|w| {
            w[0].bodies
                .iter()
                .zip(&w[1].bodies)
                .flat_map(|(a, b)| {
                    let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
                    a.points
                        .iter()
                        .zip(&b.points)
                        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
                })
                .collect::<Vec<_>>()
        })
        .fold(0.0f64, f64::max);
    assert!(max_jump < 0.05, "largest jump between frames {max_jump} m");
    assert!(
        energy_spread(&tr) < 1e-9,
        "energy spread {}",
        energy_spread(&tr)
    );
}

#[test]
fn contact_reports_without_watch_lists() {
    use gaitfind_search::trajectory::contact_report;
    // Rimless wheel, instantaneous transfer (docs/physics.md §4.6): the old stance foot dips through the
    // floor; the stance foot always pushes.
    let m = model("rimless_wheel");
    let map = half_map("rimless_wheel", &m, "transfer").with_tolerance(1e-12);
    let mut ws = map.workspace();
    let nr = Newton::default().solve(&map, &[-10.2], &mut ws);
    assert!(nr.converged(), "{nr:?}");
    let c = contact_report(&map, &nr.x)
        .unwrap()
        .expect("standing on the ground");
    let (point, depth, _) = c.lowest_point.clone().unwrap();
    assert_eq!(point, "wheel.back");
    assert!(depth < -1e-3, "the old stance foot dips {depth} m");
    let (f, _) = c.min_normal_force.unwrap();
    assert!(f > 0.0, "the stance foot pushes: min normal force {f} N");

    // Walker (docs/physics.md §4.7): the published gait needs a pulling foot, and the swing foot
    // scuffs.
    let m = model("walker");
    let map = half_map("walker", &m, "step").with_tolerance(1e-12);
    let mut ws = map.workspace();
    let nr = Newton::default().solve(&map, &[1.38, -31.37], &mut ws);
    assert!(nr.converged(), "{nr:?}");
    let c = contact_report(&map, &nr.x)
        .unwrap()
        .expect("standing on the ground");
    let (f, t) = c.min_normal_force.unwrap();
    assert!(f < 0.0, "min stance normal force {f} N at {t} s");
    let (point, depth, _) = c.lowest_point.unwrap();
    assert_eq!(point, "swing.foot");
    assert!(depth < 0.0, "swing foot scuffs: {depth} m");

    // A brachiator hangs: no one-sided contact to report.
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1");
    assert!(
        contact_report(&map, &[1.5505189108054311, 11.73304389640534])
            .unwrap()
            .is_none()
    );
}

#[test]
fn lift_offs_are_found_and_judged_without_naming_them() {
    use gaitfind_search::trajectory::lift_offs;
    // Walker (docs/physics.md §4.7): the trailing foot leaves the ground at t = 0 accelerating upward
    // at +2.52 m/s².
    let m = model("walker");
    let map = half_map("walker", &m, "step").with_tolerance(1e-12);
    let nr = Newton::default().solve(&map, &[1.38, -31.37], &mut map.workspace());
    assert!(nr.converged(), "{nr:?}");
    let l = lift_offs(&map, &nr.x).unwrap();
    assert_eq!(l.len(), 1, "{l:?}");
    assert_eq!(
        (l[0].point.as_str(), l[0].phase, l[0].t),
        ("swing.foot", 0, 0.0)
    );
    assert!((l[0].acceleration_away - 2.52).abs() < 0.01, "{l:?}");

    // Rimless wheel, instantaneous transfer (docs/physics.md §4.6): the old stance foot would have to
    // be pulled: it accelerates into the floor as the weight shifts.
    let m = model("rimless_wheel");
    let map = half_map("rimless_wheel", &m, "transfer").with_tolerance(1e-12);
    let nr = Newton::default().solve(&map, &[-10.2], &mut map.workspace());
    let l = lift_offs(&map, &nr.x).unwrap();
    assert_eq!(l.len(), 1, "{l:?}");
    assert_eq!(l[0].point, "wheel.back");
    assert!(l[0].acceleration_away < -1.0, "{l:?}");

    // Double stance: the trailing foot lifts at zero normal force (acceleration 0) with a
    // positive jerk, at the phase boundary.
    let m = model("rimless_wheel_double_stance");
    let map = half_map("rimless_wheel_double_stance", &m, "double_stance").with_tolerance(1e-12);
    let grid = gaitfind_search::default_grid(&map, None).unwrap();
    let opts = gaitfind_search::SearchOptions::default();
    let rep = gaitfind_search::search(&map, Some(&grid), &[], &opts, &|_| {}).unwrap();
    assert!(!rep.solutions.is_empty());
    for s in &rep.solutions {
        let l = &s.lift_offs;
        assert_eq!(l.len(), 1, "{l:?}");
        assert_eq!((l[0].point.as_str(), l[0].phase), ("wheel.back", 1));
        assert!(l[0].t > 0.0);
        assert!(
            l[0].acceleration_away.abs() < 1e-9 && l[0].jerk_away > 0.0,
            "{l:?}"
        );
    }
}
