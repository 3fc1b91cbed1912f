//! Whole-pipeline behavior: the GPU follows the reference frame by frame
//! over a synthetic sequence, and conditional learning keeps a sleeping
//! person an obstacle while traditional learning absorbs it.

// Pixel loops index several parallel arrays; ranges read clearer.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{seed, Rng};
use riskseg::reference::{self, Reference};
use riskseg::{testing, Engine, Learning, Params};

/// A textured static background (fixed per pixel) with sensor noise, and
/// optionally a solid square of `color` at (x, y).
struct Scene {
    w: usize,
    h: usize,
    background: Vec<[u8; 3]>,
}

impl Scene {
    fn new(rng: &mut Rng, w: usize, h: usize) -> Self {
        let background = (0..w * h)
            .map(|p| {
                let region = (p % w) / 8 + 3 * ((p / w) / 8);
                let b = 40 + (region * 37 % 160) as u8;
                [b, b.wrapping_add(rng.below(20) as u8), 200 - b / 2]
            })
            .collect();
        Scene { w, h, background }
    }

    fn frame(&self, rng: &mut Rng, object: Option<(usize, usize, usize, [u8; 3])>) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.w * self.h * 3);
        for p in 0..self.w * self.h {
            let (x, y) = (p % self.w, p / self.w);
            let c = match object {
                Some((ox, oy, size, color))
                    if x >= ox && x < ox + size && y >= oy && y < oy + size =>
                {
                    color
                }
                _ => self.background[p],
            };
            for ch in c {
                out.push((i32::from(ch) + rng.below(7) as i32 - 3).clamp(0, 255) as u8);
            }
        }
        out
    }
}

#[test]
fn gpu_follows_reference_frame_by_frame() {
    // 37 x 29: a pixel count that is not a multiple of 4 (the last quad's
    // tail) and a width that is not (edges' and annealing's general paths).
    follows_reference(37, 29);
}

#[test]
fn gpu_follows_reference_frame_by_frame_quads() {
    follows_reference(36, 29);
}

/// A GPU's learning (learn per quad, then replace) on whatever device runs
/// the tests.
#[test]
fn gpu_follows_reference_frame_by_frame_gpu_learning() {
    follows_reference_on(common::gpu_learning_engine(), 36, 29);
}

/// Everything a GPU does differently at once, on whatever device runs the
/// tests: the rows annealing kernel, a GPU's learning and the staging
/// copies of frames and outputs.
#[test]
fn gpu_follows_reference_frame_by_frame_gpu_configuration() {
    follows_reference_on(common::gpu_engine(false), 36, 29);
}

/// The model split over buffers (`testing::cap_model_chunks`): at 37 x 29
/// and k = 10, four buffers of 3, 3, 3 and 1 slots; on the CPU device's
/// paths and on a GPU's.
#[test]
fn gpu_follows_reference_with_a_split_model() {
    for engine in [common::engine(), common::gpu_engine(false)] {
        let slot = 4 * (37u64 * 29).next_multiple_of(32);
        testing::cap_model_chunks(&engine, Some(3 * slot));
        let s = engine.create_stream(37, 29, &Params::default()).unwrap();
        assert_eq!(testing::model_chunks(&s).buffers, 4);
        drop(s);
        follows_reference_on(engine, 37, 29);
    }
}

/// The quad path's sequences again where llvmpipe is 4 and 16 lanes wide
/// (tests/stages.rs has the same for the stages).
#[test]
fn quad_sequences_at_4_and_16_lanes() {
    common::rerun_at_llvmpipe_widths(&[
        "gpu_follows_reference_frame_by_frame_quads",
        "gpu_follows_reference_frame_by_frame_gpu_learning",
        "gpu_follows_reference_frame_by_frame_gpu_configuration",
        "gpu_follows_reference_frame_by_frame",
    ]);
}

fn follows_reference(w: usize, h: usize) {
    follows_reference_on(common::engine(), w, h);
}

fn follows_reference_on(engine: Engine, w: usize, h: usize) {
    let mut rng = Rng::new(seed("gpu_follows_reference_frame_by_frame"));
    let params = Params {
        bootstrap_frames: 10,
        ..Params::default()
    };
    let mut stream = engine.create_stream(w as u32, h as u32, &params).unwrap();
    let mut free = Reference::new(w, h, params.clone());
    let scene = Scene::new(&mut rng, w, h);
    let mut free_diff = 0.0f64;
    for t in 0..200usize {
        // A square crosses the scene, then another one stops and stays.
        let object = if t < 120 {
            Some(((t / 2) % w, 5, 9, [250, 20, 20]))
        } else {
            Some((10, 12, 7, [20, 240, 30]))
        };
        let rgb = scene.frame(&mut rng, object);
        let packed = reference::pack_rgb(&rgb);

        // One reference step from the GPU's own previous state.
        let before = stream.model().unwrap();
        let mut step = Reference {
            model: before,
            frame_index: stream.frame_index(),
            ..Reference::new(w, h, params.clone())
        };
        let want = step.process_full(&packed, None);
        let (got, timings) = stream.process(&rgb).unwrap();
        assert!(timings.is_some(), "lavapipe has timestamps");
        let after = stream.model().unwrap();

        for (p, (g, pb)) in got.iter().zip(&want.pb).enumerate() {
            let want_p = reference::learn::output(*pb, &params);
            assert!(
                (g - want_p).abs() <= 1e-4,
                "frame {t} pixel {p}: GPU p(obstacle) {g} vs reference {want_p}"
            );
        }
        // Prototypes must match exactly, except where replacement hinges on
        // p(b) within rounding of θ_replace.
        for i in 0..params.k as usize {
            for p in 0..w * h {
                let j = i * w * h + p;
                if after.protos[j] != step.model.protos[j] {
                    let margin = (want.pb[p] - params.theta_replace).abs();
                    assert!(
                        margin < 1e-4,
                        "frame {t} pixel {p} slot {i}: prototype differs (p(b) margin {margin})"
                    );
                }
                assert!(
                    (after.weights[j] - step.model.weights[j]).abs() <= 1e-4,
                    "frame {t} pixel {p} slot {i}: weight {} vs {}",
                    after.weights[j],
                    step.model.weights[j]
                );
            }
        }
        // The free-running reference stays close too.
        let free_out = free.process(&packed);
        free_diff += got
            .iter()
            .zip(&free_out)
            .map(|(a, b)| f64::from((a - b).abs()))
            .sum::<f64>();
    }
    let mean = free_diff / (200 * w * h) as f64;
    assert!(
        mean < 1e-3,
        "free-running reference drifts: mean |Δp| {mean}"
    );
    common::assert_no_validation_errors(&engine);
}

fn sleeping_person(learning: Learning) -> Vec<f32> {
    let mut rng = Rng::new(seed("sleeping_person"));
    let (w, h) = (32usize, 24usize);
    let params = Params {
        learning,
        bootstrap_frames: 20,
        ..Params::default()
    };
    let engine = common::engine();
    let mut stream = engine.create_stream(w as u32, h as u32, &params).unwrap();
    let scene = Scene::new(&mut rng, w, h);
    let mut out = vec![0.0; w * h];
    for t in 0..1030 {
        // Enters after the bootstrap and then stays still for 1,000 frames.
        // Its color differs from every background region by more than
        // θ_edge, so its outline is an edge and annealing keeps it sharp:
        // what this test checks is learning, not edge detection.
        let object = (t >= 30).then_some((12, 8, 8, [255, 0, 255]));
        let rgb = scene.frame(&mut rng, object);
        stream.process_into(&rgb, &mut out).unwrap();
    }
    common::assert_no_validation_errors(&engine);
    // The background far from the object is background in either mode, so
    // the object's result below is not an "everything is obstacle" artifact.
    let far: Vec<f32> = (0..w * h)
        .filter(|p| {
            let (x, y) = (p % w, p / w);
            !(10..22).contains(&x) || !(6..18).contains(&y)
        })
        .map(|p| out[p])
        .collect();
    let bg_ok = far.iter().filter(|p| **p < 0.5).count() as f64 / far.len() as f64;
    assert!(
        bg_ok > 0.95,
        "{learning:?}: only {bg_ok} of the background is background"
    );
    // The object's pixels.
    (8..16)
        .flat_map(|y| (12..20).map(move |x| (x, y)))
        .map(|(x, y)| out[y * w + x])
        .collect()
}

#[test]
fn sleeping_person_stays_obstacle_under_conditional_learning() {
    let p = sleeping_person(Learning::Conditional);
    let min = p.iter().copied().fold(f32::INFINITY, f32::min);
    eprintln!("conditional: min p(obstacle) on the object {min}");
    assert!(min > 0.5, "a still object faded: min p(obstacle) {min}");
}

#[test]
fn sleeping_person_fades_under_traditional_learning() {
    let p = sleeping_person(Learning::Traditional);
    let max = p.iter().copied().fold(0.0, f32::max);
    eprintln!("traditional: max p(obstacle) on the object {max}");
    assert!(
        max < 0.5,
        "traditional learning kept the still object: max p(obstacle) {max}"
    );
}

/// Learning deferred to the next frame's classification (the quad path)
/// gives the same outputs and model, bit for bit, as learning applied at
/// once: one stream reads its model after every frame (which applies the
/// pending update), the other never does until the end.
#[test]
fn deferred_learning_is_exact() {
    let mut rng = Rng::new(seed("deferred_learning_is_exact"));
    let (w, h) = (36usize, 29usize);
    let params = Params {
        bootstrap_frames: 10,
        ..Params::default()
    };
    let engine = common::engine();
    let mut at_once = engine.create_stream(w as u32, h as u32, &params).unwrap();
    let mut deferred = engine.create_stream(w as u32, h as u32, &params).unwrap();
    let scene = Scene::new(&mut rng, w, h);
    for t in 0..60usize {
        let object = Some(((t / 2) % w, 5, 9, [250, 20, 20]));
        let rgb = scene.frame(&mut rng, object);
        let (a, _) = at_once.process(&rgb).unwrap();
        let _ = at_once.model().unwrap();
        let (b, _) = deferred.process(&rgb).unwrap();
        assert_eq!(a, b, "frame {t}: outputs differ");
    }
    assert_eq!(at_once.model().unwrap(), deferred.model().unwrap());
    common::assert_no_validation_errors(&engine);
}
