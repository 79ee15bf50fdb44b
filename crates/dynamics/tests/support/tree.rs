//! Random trees for the property tests.

/// A random tree of `n` bodies as model-file text: body i hangs from a random earlier body.
pub fn tree(n: usize, vals: &[f64], parents: &[usize], floating: bool) -> String {
    let mut s = format!(
        "name = \"random\"\n[root]\nbody = \"b0\"\nkind = \"{}\"\n",
        if floating { "floating" } else { "pinned" }
    );
    for i in 0..n {
        let v = &vals[6 * i..6 * i + 6];
        s.push_str(&format!(
            "[[body]]\nname = \"b{i}\"\nmass = {}\ninertia = {}\ncom = [{}, {}]\npoints = {{ tip = [{}, {}] }}\n",
            0.1 + v[0],
            0.01 + 0.1 * v[1],
            v[2] - 0.5,
            0.2 * (v[3] - 0.5),
            0.2 + v[4],
            0.2 * (v[5] - 0.5)
        ));
        if i > 0 {
            s.push_str(&format!(
                "parent = \"b{}\"\njoint = \"tip\"\n",
                parents[i] % i
            ));
        }
    }
    s
}
