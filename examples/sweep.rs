//! Explores EKF formulations on the paper's scenario (research tool; see docs/paper-notes.md).
use ekf_allocator::alloc::{Method, NullSpaceMode};
use ekf_allocator::scenario::{self, Scenario};

fn main() {
    let mut cases = Vec::new();
    for ns in [NullSpaceMode::LiteralM, NullSpaceMode::ProjectJ] {
        for r_sat in [1.23e-5, 1e-4, 1e-3] {
            for k_scale in [1.0, 0.3, 0.1] {
                for q in [4e-6, 4e-7, 4e-8] {
                    for r_model in [1e-5, 1e-6] {
                        for clamp in [false, true] {
                            let mut s = Scenario::paper(Method::Ekf2);
                            let t = &mut s.controller.alloc.ekf;
                            t.null_space = ns;
                            t.r_sat = r_sat;
                            t.k_scale = k_scale;
                            t.q = q;
                            t.r_model = r_model;
                            t.clamp_state = clamp;
                            cases.push(s);
                        }
                    }
                }
            }
        }
    }
    let chunks: Vec<Vec<Scenario>> = {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for (i, c) in cases.into_iter().enumerate() {
            if i % 2 == 0 { a.push(c) } else { b.push(c) }
        }
        vec![a, b]
    };
    let handles: Vec<_> = chunks
        .into_iter()
        .map(|ch| {
            std::thread::spawn(move || {
                ch.into_iter()
                    .map(|s| {
                        let r = scenario::run(&s, |_| {});
                        (s, r)
                    })
                    .collect::<Vec<_>>()
            })
        })
        .collect();
    for h in handles {
        for (s, r) in h.join().unwrap() {
            let t = s.controller.alloc.ekf;
            match r {
                Ok(m) => println!(
                    "{:?} r_sat={:.2e} k={:.1} q={:.0e} r_model={:.0e} clamp={} | e31={:.2e} e62={:.2e} vr={:.4} rate={:.2}",
                    t.null_space,
                    t.r_sat,
                    t.k_scale,
                    t.q,
                    t.r_model,
                    t.clamp_state,
                    m.final_errors[0],
                    m.final_errors[1],
                    m.max_vr,
                    m.max_commanded_rate
                ),
                Err(e) => println!("{e}"),
            }
        }
    }
}
