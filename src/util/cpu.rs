//! The CPU's instruction sets, probed once: which SIMD kernel the ray queries and the integrator's
//! lanes run on (portable Rust, SSE2, AVX2, AVX-512), chosen from the CPU or forced with
//! `PHONGRT_KERNEL`. Every kernel gives the same bits.

use std::sync::OnceLock;

/// An implementation of the node test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Plain Rust, every target (8 rays per step, no SIMD intrinsics).
    Portable,
    /// x86_64 baseline: 4 rays per instruction.
    Sse2,
    /// 8 rays per instruction.
    Avx2,
    /// AVX-512F/BW/VL/DQ (with AVX2): 16 rays per instruction.
    Avx512,
}

impl Kernel {
    pub const ALL: [Kernel; 4] = [Kernel::Portable, Kernel::Sse2, Kernel::Avx2, Kernel::Avx512];

    /// The name `PHONGRT_KERNEL` takes.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Sse2 => "sse2",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run the kernel.
    pub fn available(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            match self {
                Kernel::Portable | Kernel::Sse2 => true,
                Kernel::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
                Kernel::Avx512 => {
                    std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("avx512f")
                        && std::arch::is_x86_feature_detected!("avx512bw")
                        && std::arch::is_x86_feature_detected!("avx512vl")
                        && std::arch::is_x86_feature_detected!("avx512dq")
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == Kernel::Portable
        }
    }

    /// The kernels this CPU can run, narrowest first.
    pub fn available_all() -> Vec<Kernel> {
        Kernel::ALL.into_iter().filter(|k| k.available()).collect()
    }

    /// The widest kernel this CPU can run.
    pub fn best() -> Kernel {
        *Kernel::available_all().last().unwrap_or(&Kernel::Portable)
    }

    /// The kernel named by `PHONGRT_KERNEL` (unset or empty: [`Kernel::best`]), or a message naming
    /// the variable and the kernels available when the name is unknown or this CPU cannot run it.
    pub fn from_env() -> Result<Kernel, String> {
        let name = match std::env::var("PHONGRT_KERNEL") {
            Err(std::env::VarError::NotPresent) => return Ok(Kernel::best()),
            Err(std::env::VarError::NotUnicode(v)) => v.to_string_lossy().into_owned(),
            Ok(v) => v,
        };
        if name.is_empty() {
            return Ok(Kernel::best());
        }
        let avail: Vec<&str> = Kernel::available_all().iter().map(|k| k.name()).collect();
        match Kernel::ALL.into_iter().find(|k| k.name() == name) {
            Some(k) if k.available() => Ok(k),
            Some(_) => Err(format!(
                "PHONGRT_KERNEL={name}: this CPU cannot run that kernel; available here: {}",
                avail.join(", ")
            )),
            None => Err(format!(
                "PHONGRT_KERNEL={name}: unknown kernel; known: portable, sse2, avx2, avx512; available here: {}",
                avail.join(", ")
            )),
        }
    }

    /// The process's kernel: [`Kernel::from_env`], decided once. Panics on a bad `PHONGRT_KERNEL`
    /// (the binary checks it first and exits with code 2).
    pub fn current() -> Kernel {
        static K: OnceLock<Kernel> = OnceLock::new();
        *K.get_or_init(|| Kernel::from_env().unwrap_or_else(|m| panic!("{m}")))
    }
}

/// Runs `f` inside a function compiled with AVX2 enabled, so that `f` (forced inline:
/// `with_avx2(#[inline(always)] || …)`) and what it inlines use AVX2. The one AVX2 trampoline of
/// the crate: the ray kernels' `dispatch!` and the integrator's lanes both call it.
///
/// # Safety
/// The CPU must have AVX2: call it only for [`Kernel::Avx2`] or [`Kernel::Avx512`] values, which
/// [`Kernel::from_env`], [`Kernel::best`] and [`Kernel::available_all`] give only where
/// [`Kernel::available`] found the features (and `set_kernel` asserts `available`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// [`with_avx2`] for AVX-512F/BW/VL/DQ (with AVX2).
///
/// # Safety
/// The CPU must have those features: call it only for a [`Kernel::Avx512`] value (see
/// [`with_avx2`] for where such values come from).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512dq")]
#[inline]
pub unsafe fn with_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}
