//! Snapshot settings and comparison, in one place for every screenshot test.
//!
//! - Headless renders are compared pixel by pixel: a pixel differs when any channel differs by
//!   more than [`PIXEL_TOLERANCE`]; more than [`MAX_DIFFERING_PIXELS`] such pixels fail.
//!   lavapipe's frames are byte-identical run to run, so the tolerance only absorbs rounding
//!   differences between CPUs, not real changes.
//! - The kittest window snapshot uses kittest's perceptual threshold, [`KITTEST_THRESHOLD`],
//!   with no failed pixels allowed.
//! - `UPDATE_SNAPSHOTS=1 cargo test` writes missing or failing references. On a mismatch the
//!   new image (`<name>.new.png`) and a diff (`<name>.diff.png`) are written beside the
//!   reference in `tests/snapshots/`.
#![allow(dead_code)]

use image::{Rgba, RgbaImage};
use std::path::PathBuf;

pub const PIXEL_TOLERANCE: u8 = 6;
pub const MAX_DIFFERING_PIXELS: usize = 0;
pub const KITTEST_THRESHOLD: f32 = 0.6;
pub const KITTEST_MAX_FAILED_PIXELS: usize = 0;

pub fn snapshot_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("snapshots")
}

fn update_requested() -> bool {
    std::env::var("UPDATE_SNAPSHOTS").is_ok_and(|v| !v.is_empty() && v != "0" && v != "false")
}

/// Compare `img` with `tests/snapshots/<name>.png`; panics with a clear message on mismatch.
pub fn check_snapshot(name: &str, img: &RgbaImage) {
    let dir = snapshot_dir();
    std::fs::create_dir_all(&dir).expect("create tests/snapshots");
    let reference = dir.join(format!("{name}.png"));
    let new_path = dir.join(format!("{name}.new.png"));
    let diff_path = dir.join(format!("{name}.diff.png"));
    let _ = std::fs::remove_file(&new_path);
    let _ = std::fs::remove_file(&diff_path);
    let Ok(old) = image::open(&reference).map(|i| i.to_rgba8()) else {
        if update_requested() {
            img.save(&reference).expect("write reference snapshot");
            return;
        }
        img.save(&new_path).expect("write new snapshot");
        panic!(
            "missing reference {}; the render is in {} (UPDATE_SNAPSHOTS=1 accepts it)",
            reference.display(),
            new_path.display()
        );
    };
    let (differing, diff) = compare(&old, img);
    if differing > MAX_DIFFERING_PIXELS {
        if update_requested() {
            img.save(&reference).expect("write reference snapshot");
            return;
        }
        img.save(&new_path).expect("write new snapshot");
        if let Some(d) = diff {
            d.save(&diff_path).expect("write diff image");
        }
        panic!(
            "{name}: {differing} pixels differ by more than {PIXEL_TOLERANCE} (allowed {MAX_DIFFERING_PIXELS}); see {} and {}",
            new_path.display(),
            diff_path.display()
        );
    }
}

/// Number of differing pixels, and a diff image (red where they differ) when sizes match.
pub fn compare(a: &RgbaImage, b: &RgbaImage) -> (usize, Option<RgbaImage>) {
    if a.dimensions() != b.dimensions() {
        return (
            (a.width() * a.height()).max(b.width() * b.height()) as usize,
            None,
        );
    }
    let mut diff = RgbaImage::new(a.width(), a.height());
    let mut n = 0;
    for (x, y, pa) in a.enumerate_pixels() {
        let pb = b.get_pixel(x, y);
        let bad =
            pa.0.iter()
                .zip(pb.0.iter())
                .any(|(u, v)| u.abs_diff(*v) > PIXEL_TOLERANCE);
        if bad {
            n += 1;
            diff.put_pixel(x, y, Rgba([255, 0, 0, 255]));
        } else {
            let g = (pa.0[0] as u16 + pa.0[1] as u16 + pa.0[2] as u16) / 12;
            diff.put_pixel(x, y, Rgba([g as u8, g as u8, g as u8, 255]));
        }
    }
    (n, Some(diff))
}
