//! What a live viewer costs the control loop: one tick of the UR5e's circle
//! (step, then integrate) alone, and with `Viewer::update` after it while a
//! page is connected and reading every frame it is sent.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a bench harness

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use qpstack_specs::controller::{Controller, Tick};
use qpstack_specs::load::load_spec;
use qpstack_specs::registry::Registry;
use qpstack_specs::viewer::{Viewer, ViewerOptions};

fn controller() -> Controller {
    let spec = load_spec(
        concat!(env!("CARGO_MANIFEST_DIR"), "/ur5e_circle.ron").as_ref(),
        &[],
    )
    .unwrap();
    Controller::from_spec(&spec, &Registry::new()).unwrap()
}

/// A page: reads frames until the connection ends.
fn page(url: &str) -> std::thread::JoinHandle<usize> {
    let ws = url.replace("http://", "ws://") + "ws";
    std::thread::spawn(move || {
        let (mut socket, _) = tungstenite::connect(ws).unwrap();
        let mut frames = 0;
        while socket.read().is_ok() {
            frames += 1;
        }
        frames
    })
}

fn ticks(c: &mut Criterion) {
    let dt = 0.002;
    for viewed in [false, true] {
        let mut controller = controller();
        let mut viewer =
            viewed.then(|| Viewer::serve(&controller, ViewerOptions::default()).unwrap());
        let reader = viewer.as_ref().map(|v| page(v.url()));
        let mut q = controller.initial_positions();
        let mut tick = Tick::default();
        let mut k = 0usize;
        let name = if viewed {
            "ur5e_circle_tick_viewed"
        } else {
            "ur5e_circle_tick"
        };
        c.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                controller
                    .step_into(q.as_slice(), k as f64 * dt, None, &mut tick)
                    .unwrap();
                q.iter_mut()
                    .zip(tick.joint_command())
                    .for_each(|(x, v)| *x += v * dt);
                if let Some(v) = &mut viewer {
                    v.update(&controller, q.as_slice(), Some(&tick)).unwrap();
                }
                black_box(&tick);
            })
        });
        drop(viewer);
        if let Some(r) = reader {
            assert!(r.join().unwrap() > 0, "the page was sent frames");
        }
    }
}

/// One `Viewer::update` that sends a frame (the tick's state drawn, its
/// skeleton, solids' poses, targets and series), a page connected: the
/// extra cost of the tick that publishes, once a frame period.
fn frame(c: &mut Criterion) {
    let mut controller = controller();
    let options = ViewerOptions {
        rate: 1000.0,
        ..ViewerOptions::default()
    };
    let mut viewer = Viewer::serve(&controller, options).unwrap();
    let reader = page(viewer.url());
    let q = controller.initial_positions();
    let tick = controller.step(q.as_slice(), 0.0, None).unwrap();
    let mut group = c.benchmark_group("viewer");
    group.sample_size(20);
    group.bench_function("ur5e_circle_frame_sent", |b| {
        b.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            for _ in 0..iters {
                // Past the frame period, so this update sends.
                std::thread::sleep(std::time::Duration::from_micros(1100));
                let start = std::time::Instant::now();
                viewer
                    .update(&controller, q.as_slice(), Some(&tick))
                    .unwrap();
                total += start.elapsed();
            }
            total
        })
    });
    group.finish();
    drop(viewer);
    assert!(reader.join().unwrap() > 0);
}

criterion_group!(benches, ticks, frame);
criterion_main!(benches);
