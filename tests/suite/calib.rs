//! `untether calib sphere` through the real binary: straight-arm sweeps in two planes (2 mm noise) give
//! the shoulder centre and arm radius within 5 mm (exit 0); one plane is refused with what to redo
//! (exit 1); a line that is not a sample is an error naming it (exit 2). SPEC §6.

use crate::support::untether_cmd;
use serde_json::Value;
use std::io::Write;
use std::process::Stdio;

fn run(input: &str) -> (Option<i32>, String, String) {
    let mut child = untether_cmd()
        .args(["calib", "sphere"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Hand positions of a straight arm (radius r about c) swept in the vertical and (if `planes` is 2)
/// the horizontal plane, with uniform noise of ±`noise` · √3 (std `noise`) per coordinate.
fn sweeps(c: [f64; 3], r: f64, noise: f64, planes: usize) -> String {
    let mut seed = 11u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * noise * 3f64.sqrt()
    };
    let mut s = String::from("# two straight-arm sweeps\n");
    for plane in 0..planes {
        for k in 0..50 {
            let a = (-50.0 + 2.0 * k as f64).to_radians();
            let d = if plane == 0 {
                [a.cos(), 0.0, a.sin()]
            } else {
                [a.cos(), a.sin(), 0.0]
            };
            let p: Vec<f64> = (0..3).map(|i| c[i] + r * d[i] + rnd()).collect();
            s.push_str(&format!("{{\"p\":[{},{},{}]}}\n", p[0], p[1], p[2]));
        }
    }
    s
}

#[test]
fn the_sphere_fit_command_recovers_refuses_and_names_bad_lines() {
    let (c, r) = ([0.05, 0.22, 1.38], 0.66);
    let (code, out, err) = run(&sweeps(c, r, 0.002, 2));
    assert_eq!(code, Some(0), "{out} {err}");
    let v: Value = serde_json::from_str(out.trim()).unwrap();
    let centre: Vec<f64> = v["center"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let off = (0..3)
        .map(|i| (centre[i] - c[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(off < 0.005, "centre {centre:?} is {off} m off");
    assert!((v["radius"].as_f64().unwrap() - r).abs() < 0.005, "{v}");
    assert!(
        v["rms"].as_f64().unwrap() < 0.005 && v["ok"] == true && v["reason"] == "",
        "{v}"
    );

    let (code, out, _) = run(&sweeps(c, r, 0.002, 1));
    assert_eq!(code, Some(1), "{out}");
    let v: Value = serde_json::from_str(out.trim()).unwrap();
    assert!(
        v["ok"] == false
            && v["reason"]
                .as_str()
                .unwrap()
                .contains("sweep a second plane"),
        "{v}"
    );

    let (code, _, err) = run("{\"p\":[0,0,0]}\n{\"q\":[1,2,3]}\n");
    assert_eq!(code, Some(2));
    assert!(
        err.contains("stdin line 2") && err.contains("{\"p\":[x,y,z]}"),
        "{err}"
    );
}
