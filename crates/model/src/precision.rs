//! Reduced-precision inference (`--precision bf16|f16`): weights, inputs and every intermediate
//! in the reduced float type, outputs read back as f32.
//!
//! burn 0.22.1 has no autocast and no gradient scaler (burn#5696). What it offers is a default
//! float dtype per device (`Device::configure`), which every float tensor created on that
//! device afterwards takes, plus `Tensor::cast`. So [`device_in`] configures the device before
//! its first tensor, and [`cast_float_params`] converts a network that was built or loaded in
//! f32 elsewhere. Training stays in f32: without f32 master weights a bf16 AdamW step would
//! round away every update below about 2^-8 of its weight (bf16 keeps 8 significant bits;
//! lr 1e-4 against weights of order 0.05 is 2^-9), and f16 gradients underflow without loss
//! scaling, which burn does not provide.
//!
//! The device defaults can be set once per device and only before it creates a tensor; the flex
//! CPU backend is one process-wide device, so choose the precision before anything touches it
//! (the command line does it first). Host kernels of the CPU path
//! ([`crate::host_attention`]) serve f32 only; bf16/f16 run burn's own kernels.

use std::fmt;
use std::str::FromStr;

use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{DType, Device, FloatDType, Tensor};

use crate::device::DeviceSpec;
use crate::error::{ModelError, Result};

/// The float type a network computes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Precision {
    /// 32-bit floats (the reference's precision; the default).
    #[default]
    F32,
    /// bfloat16: f32's range, 8 mantissa bits.
    Bf16,
    /// IEEE half: 11 mantissa bits, range ±65504.
    F16,
}

impl Precision {
    /// Every precision, in the order of the help text.
    pub const ALL: [Precision; 3] = [Precision::F32, Precision::Bf16, Precision::F16];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
            Precision::F16 => "f16",
        }
    }

    /// burn's float dtype.
    pub fn float_dtype(self) -> FloatDType {
        match self {
            Precision::F32 => FloatDType::F32,
            Precision::Bf16 => FloatDType::BF16,
            Precision::F16 => FloatDType::F16,
        }
    }

    /// burn's tensor dtype.
    pub fn dtype(self) -> DType {
        match self {
            Precision::F32 => DType::F32,
            Precision::Bf16 => DType::BF16,
            Precision::F16 => DType::F16,
        }
    }
}

impl fmt::Display for Precision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Precision {
    type Err = ModelError;

    /// `f32`, `bf16` or `f16` (case-insensitive; `fp32`, `float32`, `bfloat16`, `fp16`, `half`
    /// also accepted).
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "f32" | "fp32" | "float32" => Ok(Precision::F32),
            "bf16" | "bfloat16" => Ok(Precision::Bf16),
            "f16" | "fp16" | "float16" | "half" => Ok(Precision::F16),
            other => Err(ModelError::Config(format!(
                "unknown precision '{other}' (expected f32, bf16 or f16)"
            ))),
        }
    }
}

/// The device of `spec` whose float tensors default to `precision` (no autodiff).
///
/// f32 needs no configuration. For bf16/f16 this must come before the device's first tensor;
/// afterwards burn refuses, and the error says so.
pub fn device_in(spec: DeviceSpec, precision: Precision) -> Result<Device> {
    let mut device = spec.device();
    if precision != Precision::F32 {
        device.configure(precision.float_dtype()).map_err(|e| {
            ModelError::Config(format!(
                "cannot compute in {precision} on {spec}: {e} (the precision must be chosen \
                 before the device creates its first tensor)"
            ))
        })?;
    }
    Ok(device)
}

/// `module` with every float parameter cast to `precision` (ids kept). Buffers that are not
/// parameters (none in our networks) are left alone.
pub fn cast_float_params<M: Module>(module: M, precision: Precision) -> M {
    struct Cast(FloatDType);
    impl ModuleMapper for Cast {
        fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let dtype = self.0;
            p.map(|t| t.cast(dtype))
        }
    }
    module.map(&mut Cast(precision.float_dtype()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dtypes of `module`'s float parameters, each with how many parameters have it.
    fn float_param_dtypes<M: Module>(module: &M) -> Vec<(DType, usize)> {
        struct Dtypes(Vec<(DType, usize)>);
        impl burn::module::ModuleVisitor for Dtypes {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                let dtype = p.val().dtype();
                match self.0.iter_mut().find(|(d, _)| *d == dtype) {
                    Some((_, n)) => *n += 1,
                    None => self.0.push((dtype, 1)),
                }
            }
        }
        let mut v = Dtypes(Vec::new());
        module.visit(&mut v);
        v.0
    }

    #[test]
    fn names_parse_and_round_trip() {
        for p in Precision::ALL {
            assert_eq!(p.name().parse::<Precision>().unwrap(), p);
            assert_eq!(p.to_string(), p.name());
        }
        assert_eq!("BFloat16".parse::<Precision>().unwrap(), Precision::Bf16);
        assert_eq!(" half ".parse::<Precision>().unwrap(), Precision::F16);
        let err = "int8".parse::<Precision>().unwrap_err().to_string();
        assert!(err.contains("'int8'") && err.contains("bf16"), "{err}");
        assert_eq!(Precision::default(), Precision::F32);
        assert_eq!(Precision::Bf16.dtype(), DType::BF16);
    }

    #[test]
    fn casting_converts_every_float_parameter() {
        let device = crate::cpu();
        let m = crate::RedMotionA::new(&crate::ModelAConfig::small_a(), &device).unwrap();
        let before = float_param_dtypes(&m);
        assert_eq!(before.len(), 1, "{before:?}");
        let (dtype, n) = before[0];
        assert_eq!(dtype, DType::F32);
        for p in [Precision::Bf16, Precision::F16] {
            let cast = cast_float_params(m.clone(), p);
            assert_eq!(float_param_dtypes(&cast), vec![(p.dtype(), n)]);
        }
    }

    #[test]
    fn f32_leaves_the_device_unconfigured() {
        assert_eq!(
            device_in(DeviceSpec::Cpu, Precision::F32).unwrap(),
            crate::cpu()
        );
    }
}
