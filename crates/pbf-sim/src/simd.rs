//! Which vector instructions the pair loops run on, chosen at run time.
//!
//! One portable binary: the x86-64 baseline has SSE2 only, so the wider paths are compiled
//! into functions marked `#[target_feature]` (see `dispatch`) and entered only after the CPU
//! was asked, here, whether it has them. A [`Simd`] can only be made by asking, so holding one
//! is the proof that its instructions exist.

use std::fmt;
use std::str::FromStr;
use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction set the pair loops can use on this CPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Simd(Path);

/// The paths, narrowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum Path {
    /// One lane: plain scalar code. Its multiply-adds are fused like the wide paths', in
    /// software where the CPU has no FMA (slow: a check, not a choice for speed).
    Scalar,
    /// Four lanes of `glam::Vec4`: SSE2 on x86-64, NEON on aarch64. The reference: no fused
    /// multiply-add, the same bits on every machine.
    Sse2,
    /// Eight lanes with AVX2 and FMA (x86-64 from Haswell, 2013, and Zen).
    Avx2,
    /// Sixteen lanes with AVX-512 F (x86-64 Skylake-SP and later servers, Zen 4).
    Avx512,
}

/// Every path, narrowest first, with its name.
const PATHS: [(Path, &str); 4] = [
    (Path::Scalar, "scalar"),
    (Path::Sse2, "sse2"),
    (Path::Avx2, "avx2"),
    (Path::Avx512, "avx512"),
];

/// Why a path cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimdError {
    /// The name is none of `scalar`, `sse2`, `avx2`, `avx512`.
    #[error("unknown SIMD path {0:?}: expected one of scalar, sse2, avx2, avx512")]
    Unknown(String),
    /// This CPU lacks the path's instructions.
    #[error("this CPU cannot run the {0} path (it has: {1})")]
    Unavailable(&'static str, String),
}

impl Path {
    fn name(self) -> &'static str {
        PATHS[self as usize].1
    }

    pub(crate) fn is_available(self) -> bool {
        match self {
            Path::Scalar | Path::Sse2 => true,
            #[cfg(target_arch = "x86_64")]
            Path::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Path::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            Path::Avx2 | Path::Avx512 => false,
        }
    }
}

impl Simd {
    /// The reference path, available everywhere: four lanes, no fused multiply-add.
    pub const REFERENCE: Simd = Simd(Path::Sse2);

    /// The widest path this CPU runs that is measured to be the fastest. AVX-512 is not
    /// chosen by itself: a particle has some 30 to 40 neighbours, so 16 lanes pad away a
    /// quarter of their work, and 8 were faster on the machines measured (ARCHITECTURE.md).
    pub fn best() -> Simd {
        if Path::Avx2.is_available() {
            Simd(Path::Avx2)
        } else {
            Simd::REFERENCE
        }
    }

    /// Every path this CPU runs, narrowest first.
    pub fn available() -> Vec<Simd> {
        PATHS
            .iter()
            .filter(|(path, _)| path.is_available())
            .map(|&(path, _)| Simd(path))
            .collect()
    }

    /// The path's name: `scalar`, `sse2`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        self.0.name()
    }

    pub(crate) fn path(self) -> Path {
        self.0
    }

    /// The path of the neighbour search when the pair loops run on `self`: AVX-512 where the
    /// pair loops chose AVX2 and the CPU has both. Its candidates come in runs of about three
    /// cells of eight particles, which fill 16 lanes (the pair loops' 30 to 40 neighbours do
    /// not): honey_pour's search took 8.4 to 9.6 ms per step on AVX-512 against 10.3 to 12.2 on
    /// AVX2. Both test the same fused distance per lane, so the lists, and every bit after
    /// them, are the same as on AVX2 alone.
    pub(crate) fn for_search(self) -> Simd {
        if self.0 == Path::Avx2 && Path::Avx512.is_available() {
            Simd(Path::Avx512)
        } else {
            self
        }
    }

    /// The path new worlds use: [`Simd::best`] unless [`Simd::set_default`] chose another.
    pub fn default_path() -> Simd {
        match DEFAULT.load(Ordering::Relaxed) {
            0 => Simd::best(),
            code => Simd(PATHS[usize::from(code) - 1].0),
        }
    }

    /// Makes `simd` the path of every world created from now on (the CLI's `PBF_SIMD`).
    pub fn set_default(simd: Simd) {
        DEFAULT.store(simd.0 as u8 + 1, Ordering::Relaxed);
    }
}

/// 0: not chosen (the best); otherwise the path's index + 1.
static DEFAULT: AtomicU8 = AtomicU8::new(0);

impl FromStr for Simd {
    type Err = SimdError;

    /// A path by name, if this CPU runs it.
    fn from_str(name: &str) -> Result<Self, SimdError> {
        let &(path, name) = PATHS
            .iter()
            .find(|(_, n)| n.eq_ignore_ascii_case(name.trim()))
            .ok_or_else(|| SimdError::Unknown(name.to_owned()))?;
        if !path.is_available() {
            let have: Vec<_> = Simd::available().iter().map(|s| s.name()).collect();
            return Err(SimdError::Unavailable(name, have.join(", ")));
        }
        Ok(Simd(path))
    }
}

impl fmt::Display for Simd {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_unknown_names_are_refused() {
        for simd in Simd::available() {
            assert_eq!(simd.name().parse::<Simd>(), Ok(simd));
        }
        assert_eq!("SSE2".parse::<Simd>(), Ok(Simd::REFERENCE));
        assert!(matches!("neon".parse::<Simd>(), Err(SimdError::Unknown(_))));
        assert!(Simd::available().contains(&Simd::best()));
    }
}
