//! Frames per second at 1280x720 for the laptop (2 parts) and the hand, headless: the
//! scene alone, drawing a built scene, and a whole frame (scene, upload, draw, wait for
//! the GPU), with one sample (as the window draws) and with 4x multisampling (as
//! screenshots do). `cargo bench -p cams-viewer`; throughput reads in frames/s.

#[path = "../tests/support/mod.rs"]
mod support;

use cams_viewer::{Camera, Headless, Overlays, SceneInputs, View, scene};
use criterion::{Criterion, Throughput, criterion_main};

const SIZE: [u32; 2] = [1280, 720];

fn draw_frame(gpu: &mut Headless, inputs: &SceneInputs, frame: usize, camera: &Camera) {
    let s = scene(inputs, frame, &Overlays::default());
    let view = View {
        scene: &s,
        camera,
        viewport: [0, 0, SIZE[0], SIZE[1]],
    };
    gpu.draw(SIZE, &[view]).unwrap();
}

fn frames(c: &mut Criterion) {
    let inputs = support::inputs(support::laptop());
    let (lo, hi) = inputs.framed_bounds();
    let camera = Camera::framing(lo, hi, SIZE[0] as f32 / SIZE[1] as f32);
    let n = inputs.sequence().num_frames();
    let mut group = c.benchmark_group("laptop 1280x720");
    group.throughput(Throughput::Elements(1));
    let mut frame = 0;
    group.bench_function("scene (hand, parts, contact colours)", |b| {
        b.iter(|| {
            frame = (frame + 1) % n;
            scene(&inputs, frame, &Overlays::default())
        })
    });
    for (name, samples) in [("1 sample as the window", 1), ("4x MSAA as screenshots", 4)] {
        let Some(mut gpu) = support::gpu(samples) else {
            return;
        };
        eprintln!("adapter: {}", gpu.adapter_name());
        group.bench_function(format!("frame, {name} (scene + draw)"), |b| {
            b.iter(|| {
                frame = (frame + 1) % n;
                draw_frame(&mut gpu, &inputs, frame, &camera);
            })
        });
    }
    group.finish();
}

// criterion_group! defines an undocumented public function.
#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::frames);
}
criterion_main!(group::benches);
