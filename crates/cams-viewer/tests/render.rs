//! The headless renderer on the laptop task: overlays draw over the hand, side-by-side
//! columns each show their own sequence, and pictures are deterministic.
//!
//! Needs a graphics adapter (Mesa's lavapipe on a machine without a GPU); skipped with
//! a note without one, except under `CAMS_REQUIRE_CROSSCHECKS=1`.

mod support;

use cams_viewer::{Overlays, ScreenshotOptions, colors, screenshot};
use glam::DVec3;

const SIZE: [u32; 2] = [320, 180];

/// A linear colour as the renderer writes it to an sRGB target.
fn srgb(linear: [f32; 4]) -> [u8; 3] {
    let encode = |c: f32| {
        let s = if c <= 0.003_130_8 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0).round() as u8
    };
    [encode(linear[0]), encode(linear[1]), encode(linear[2])]
}

fn count_near(img: &image::RgbaImage, color: [u8; 3], columns: std::ops::Range<u32>) -> usize {
    img.enumerate_pixels()
        .filter(|(x, _, p)| columns.contains(x) && (0..3).all(|i| p.0[i].abs_diff(color[i]) <= 2))
        .count()
}

fn options(overlays: Overlays) -> ScreenshotOptions {
    ScreenshotOptions {
        frame: 40,
        size: SIZE,
        overlays,
    }
}

#[test]
fn the_skeleton_overlay_draws_over_the_hand() {
    let Some(mut gpu) = support::gpu(1) else {
        return;
    };
    let inputs = [support::inputs(support::laptop())];
    let plain = screenshot(&mut gpu, &inputs, &options(Overlays::NONE)).unwrap();
    let skeleton = screenshot(
        &mut gpu,
        &inputs,
        &options(Overlays {
            skeleton: true,
            ..Overlays::NONE
        }),
    )
    .unwrap();
    // The index finger's bones are orange lines; they lie inside the hand, so only the
    // overlay layer makes them visible.
    let index = srgb(colors::FINGERS[1]);
    assert_eq!(count_near(&plain, index, 0..SIZE[0]), 0);
    assert!(count_near(&skeleton, index, 0..SIZE[0]) > 5);
    // Deterministic: the same picture again.
    assert_eq!(screenshot(&mut gpu, &inputs, &options(Overlays::NONE)).unwrap(), plain);
}

#[test]
fn side_by_side_columns_show_their_own_sequences() {
    let Some(mut gpu) = support::gpu(1) else {
        return;
    };
    let with_hand = support::laptop();
    let mut without = with_hand.clone();
    // The second sample's hand is far above, out of the picture.
    for params in &mut without.hand_params {
        params.wrist += DVec3::new(0.0, 5.0, 0.0);
    }
    let inputs = [support::inputs(with_hand), support::inputs(without)];
    let img = screenshot(&mut gpu, &inputs, &options(Overlays::NONE)).unwrap();
    let half = SIZE[0] / 2;
    let skin = |columns: std::ops::Range<u32>| {
        img.enumerate_pixels()
            .filter(|(x, _, p)| {
                let [r, g, b, _] = p.0;
                columns.contains(x) && r > 150 && r > g && g > b && r - b > 40
            })
            .count()
    };
    assert!(skin(0..half) > 50, "the hand in the left column");
    assert_eq!(skin(half..SIZE[0]), 0, "no hand in the right column");
    // Both columns show the laptop on the background.
    let background = srgb(cams_viewer::BACKGROUND);
    for columns in [0..half, half..SIZE[0]] {
        let bg = count_near(&img, background, columns.clone());
        let total = (half * SIZE[1]) as usize;
        assert!(bg > total / 2 && bg < total * 95 / 100, "{bg} of {total}");
    }
}
