//! Seeded random streams.
//!
//! One run seed feeds several independent ChaCha8 streams (ChaCha output is specified
//! bit-for-bit, so a seed gives the same numbers on every platform). Separate streams keep the
//! task stream identical across policies: changing the policy never changes which tasks appear.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What a stream is used for; each purpose has its own stream number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// The task stream.
    Tasks = 1,
    /// Robot start cells.
    Starts = 2,
    /// The policy's own randomness (the random baseline, sampling policies).
    Policy = 3,
    /// Execution-time noise: the tasks' delays ([`crate::NoiseModel`]) and, in the continuous
    /// modes, the directions stuck robots wander in.
    Noise = 4,
    /// The futures `sampled-rollout` draws ([`crate::Rollout`]).
    Rollout = 5,
}

/// The generator of every stream, named here so that other crates can keep one (the mock
/// vehicles of `dcmrta-agvs` keep the one their stuck vehicles wander by) without depending on
/// `rand_chacha` themselves.
pub type StreamRng = ChaCha8Rng;

/// The generator for `purpose` under `seed`.
pub fn stream(seed: u64, purpose: Stream) -> StreamRng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(purpose as u64);
    rng
}

/// A standard normal sample by the Box–Muller transform.
///
/// Written here rather than taken from `rand_distr` because its ziggurat sampler calls the
/// platform's `exp`/`ln`, whose last bits may differ between C libraries; `libm` is the same
/// pure-Rust code everywhere, which is what keeps the task stream identical on every platform.
pub fn standard_normal(rng: &mut impl rand::Rng) -> f64 {
    // u1 in (0, 1] so the logarithm is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(std::f64::consts::TAU * u2)
}
