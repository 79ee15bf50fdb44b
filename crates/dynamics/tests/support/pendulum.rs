//! One rod pinned at its top end on inclined ground, shared by the slope and reach tests.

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
