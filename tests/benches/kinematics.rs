//! FK, Jacobian and IK on the reference cases (the small-noise IK cases of
//! ../shared/kinematics/vx300s_reference_public.json). Compare with tests/crosscheck/mr_bench.py.

#[path = "../support/mod.rs"]
mod support;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix4, Vector6};
use std::hint::black_box;
use untether::kinematics::{self as kin, ArmModel, IkTolerance};

fn load() -> serde_json::Value {
    let text =
        std::fs::read_to_string(support::shared().join("kinematics/vx300s_reference_public.json"))
            .expect("reference data (set UNTETHER_SHARED)");
    serde_json::from_str(&text).expect("json")
}

fn v6(v: &serde_json::Value) -> Vector6<f64> {
    Vector6::from_fn(|i, _| v[i].as_f64().unwrap())
}

fn m4(v: &serde_json::Value) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| v[r][c].as_f64().unwrap())
}

fn bench(c: &mut Criterion) {
    let r = load();
    let arm = ArmModel::vx300s();
    let fk_q: Vec<_> = r["fk_cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| v6(&c["thetalist"]))
        .collect();
    let ik: Vec<_> = r["ik_cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["noise"] == "small")
        .map(|c| (m4(&c["T_target"]), v6(&c["thetalist0"])))
        .collect();
    let tol = IkTolerance::default();
    let mut i = 0;
    c.bench_function("fk", |b| {
        b.iter(|| {
            i = (i + 1) % fk_q.len();
            black_box(arm.fk(black_box(&fk_q[i])))
        })
    });
    c.bench_function("jacobian", |b| {
        b.iter(|| {
            i = (i + 1) % fk_q.len();
            black_box(arm.jacobian(black_box(&fk_q[i])))
        })
    });
    // One iteration = all small-noise cases once; divide by the count for a per-solve time.
    c.bench_function(&format!("ik_newton_small_x{}", ik.len()), |b| {
        b.iter(|| {
            for (t, q0) in &ik {
                black_box(kin::ikin_space(
                    &arm.slist,
                    &arm.m,
                    black_box(t),
                    black_box(q0),
                    &tol,
                ));
            }
        })
    });
    // The three solvers per call on the same targets and seeds (cycling through the small-noise
    // cases; DLS and G4 with their defaults, homing toward the arm's home pose).
    let dls = kin::DlsParams {
        home: arm.poses.home,
        ..kin::DlsParams::default()
    };
    let g4 = kin::G4Params {
        home: arm.poses.home,
        ..kin::G4Params::default()
    };
    let mut k = 0;
    let mut next = || {
        k = (k + 1) % ik.len();
        &ik[k]
    };
    c.bench_function("ik_per_call/newton", |b| {
        b.iter(|| {
            let (t, q0) = next();
            black_box(kin::ikin_space(
                &arm.slist,
                &arm.m,
                black_box(t),
                black_box(q0),
                &tol,
            ))
        })
    });
    c.bench_function("ik_per_call/dls", |b| {
        b.iter(|| {
            let (t, q0) = next();
            black_box(kin::ikin_dls(
                &arm.slist,
                &arm.m,
                black_box(t),
                black_box(q0),
                &tol,
                &dls,
            ))
        })
    });
    c.bench_function("ik_per_call/g4", |b| {
        b.iter(|| {
            let (t, q0) = next();
            black_box(kin::ikin_g4(
                &arm.slist,
                &arm.m,
                black_box(t),
                black_box(q0),
                &tol,
                &g4,
            ))
        })
    });
    // What each one costs per call in updates (criterion times one call; this says how many updates
    // that call made on average over the same cases).
    for (name, iters) in [
        (
            "newton",
            ik.iter()
                .map(|(t, q0)| kin::ikin_space(&arm.slist, &arm.m, t, q0, &tol).iterations)
                .sum::<usize>(),
        ),
        (
            "dls",
            ik.iter()
                .map(|(t, q0)| kin::ikin_dls(&arm.slist, &arm.m, t, q0, &tol, &dls).iterations)
                .sum(),
        ),
        (
            "g4",
            ik.iter()
                .map(|(t, q0)| kin::ikin_g4(&arm.slist, &arm.m, t, q0, &tol, &g4).iterations)
                .sum(),
        ),
    ] {
        println!(
            "ik_per_call/{name}: {:.2} updates per call on {} cases",
            iters as f64 / ik.len() as f64,
            ik.len()
        );
    }
    let j = arm.jacobian(&fk_q[0]);
    c.bench_function("condition_number", |b| {
        b.iter(|| black_box(kin::manipulability(black_box(&j))))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
