//! Trees on inclined ground shared by the slope and reach tests.

/// One rod pinned at its top end, its centre of mass at c = 0.3 along the axis (m = 1.5,
/// I = 0.02), on a slope given by the parameter `gamma`.
pub const PENDULUM: &str = r#"
name = "pendulum"
slope = "gamma"
[parameters]
gamma = 0.3
[root]
body = "rod"
kind = "pinned"
[[body]]
name = "rod"
mass = 1.5
inertia = 0.02
com = 0.3
points = { tip = 0.6 }
"#;

/// Two links on the slope `gamma` (a leg and a swinging second link).
pub const TWO_LINK: &str = r#"
name = "two"
slope = "gamma"
[parameters]
gamma = 0.12
[root]
body = "a"
kind = "pinned"
at = [0.4, -0.2]
[[body]]
name = "a"
mass = 1.0
inertia = 0.04
com = [0.35, 0.05]
points = { tip = 0.7 }
[[body]]
name = "b"
parent = "a"
joint = "tip"
mass = 0.6
inertia = 0.02
com = 0.25
points = { tip = 0.5 }
"#;
