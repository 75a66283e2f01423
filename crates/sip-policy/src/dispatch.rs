//! [`widest`]: the dispatch every vectorised kernel of the crate runs through (the training
//! kernels, `gemm`'s products, the Gaussian head's terms and the deployed inference's
//! training-build copy): a function compiled for each x86-64 vector unit and run for the widest
//! the CPU has, within `sip_dynamics::isa`'s limit (`SIP_ISA`). Rust never contracts
//! `a * b + c` into a fused multiply-add, so the wider builds change the speed, not the bits.

/// Define `fn $name(args)` that runs `$body` compiled for the widest x86-64 vector unit the
/// CPU has within `sip_dynamics::isa`'s limit (the body is compiled three times: AVX-512, AVX2
/// and the baseline). The body may read `VECTOR_BYTES`, the width of that build's vector
/// registers (64, 32, 16), to size its blocks.
macro_rules! widest {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($a:ident: $t:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($a: $t),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            #[allow(clippy::too_many_arguments)]
            #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx512cd,avx2,avx,fma,bmi1,bmi2,lzcnt,popcnt")]
            unsafe fn avx512($($a: $t),*) $(-> $ret)? {
                #[allow(dead_code)]
                const VECTOR_BYTES: usize = 64;
                $body
            }
            #[cfg(target_arch = "x86_64")]
            #[allow(clippy::too_many_arguments)]
            #[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,lzcnt,popcnt")]
            unsafe fn avx2($($a: $t),*) $(-> $ret)? {
                #[allow(dead_code)]
                const VECTOR_BYTES: usize = 32;
                $body
            }
            #[allow(clippy::too_many_arguments)]
            #[inline(always)]
            fn base($($a: $t),*) $(-> $ret)? {
                #[allow(dead_code)]
                const VECTOR_BYTES: usize = 16;
                $body
            }
            #[cfg(target_arch = "x86_64")]
            match sip_dynamics::isa::active() {
                // SAFETY: `active` is never wider than `Isa::detected`, which checks every
                // feature the build is compiled for.
                sip_dynamics::isa::Isa::Avx512 => return unsafe { avx512($($a),*) },
                // SAFETY: as above.
                sip_dynamics::isa::Isa::Avx2 => return unsafe { avx2($($a),*) },
                sip_dynamics::isa::Isa::Scalar => {}
            }
            base($($a),*)
        }
    };
}
pub(crate) use widest;
