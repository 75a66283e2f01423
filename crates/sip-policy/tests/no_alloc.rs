//! The inference path allocates nothing: a counting global allocator sees zero allocations
//! across many calls of `mean_action`, `distribution` and `sample`. Only allocations made on the
//! test's own thread count (the test harness allocates on its threads while a test runs).

use rand::SeedableRng;
use sip_policy::net::{Activation, InputLayout, NetRef};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.try_with(Cell::get).unwrap_or(false) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn inference_makes_no_heap_allocation() {
    let weights: Vec<f32> = (0..5 * 64 + 64 * 64 + 64 * 2).map(|i| ((i as f32) * 0.37).sin() * 0.1).collect();
    let biases: Vec<f32> = (0..64 + 64 + 2).map(|i| (i as f32 * 0.11).cos() * 0.05).collect();
    let p = NetRef {
        inputs: InputLayout::SinCos,
        widths: &[5, 64, 64, 2],
        activations: &[Activation::Relu, Activation::Tanh, Activation::Identity],
        weights: &weights,
        biases: &biases,
        obs_scale: &[1.0, 1.0, 1.0, 0.5, 0.1],
        mean_scale: 10.0,
        std_scale: 10.0,
        std_floor: 1e-3,
    };
    p.check().unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
    COUNTING.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut acc = 0.0f32;
    for i in 0..100_000 {
        let x = i as f32 * 1e-5;
        let obs = [x as f64, -x as f64, 2.0 * x as f64, 0.5];
        acc += p.mean_action(&obs);
        let (m, s) = p.distribution(&obs);
        acc += m + s;
        acc += p.sample(&obs, &mut rng);
        acc += p.try_mean_action(&obs).unwrap_or(0.0);
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(false));
    assert!(acc.is_finite());
    assert_eq!(after - before, 0, "inference allocated {} times", after - before);
}
