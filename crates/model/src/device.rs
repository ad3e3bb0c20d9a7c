//! Run-time device selection: `cpu`, `cuda:N`, `vulkan:N` and `vulkan:cpu` as written on a command line
//! (`--device cuda:0`, `--devices cuda:0,cuda:1`) or in the `REDMOTION_DEVICE` environment
//! variable, mapped onto burn 0.22's [`Device`] factories.
//!
//! GPU kinds exist only when the crate is built with the matching cargo feature (`cuda`,
//! `vulkan`); naming one in a build without it is a [`DeviceSpecError::NotCompiled`] at parse
//! time, so a command fails before it loads any data.
//!
//! `vulkan:cpu` is Vulkan's CPU adapter (a software implementation such as Mesa's lavapipe,
//! Debian package `mesa-vulkan-drivers`), meant to run burn's GPU backend and our GPU code paths
//! on a machine without a GPU. Not usable with lavapipe yet: with cubecl-wgpu 0.11.3 the first
//! kernel launch segfaults inside `libvulkan_lvp.so` (`vkCreateComputePipelines` of a cubecl
//! SPIR-V kernel; Mesa 22.3.6 and 25.0.7 alike, 2026-12-14).

use std::fmt;
use std::str::FromStr;

use burn::tensor::Device;

/// Environment variable that selects the device of the device-aware tests and tools
/// (same syntax as `--device`; unset or empty means `cpu`).
pub const DEVICE_ENV: &str = "REDMOTION_DEVICE";

/// A device kind, independent of the index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceKind {
    /// burn's pure-Rust CPU backend (`Device::flex()`).
    Cpu,
    /// burn's CUDA backend (`Device::cuda(n)`, cargo feature `cuda`).
    Cuda,
    /// burn's wgpu backend pinned to Vulkan (`Device::vulkan(DiscreteGpu(n))`, cargo feature
    /// `vulkan`).
    Vulkan,
}

impl DeviceKind {
    /// Every kind, in the order of the help text.
    pub const ALL: [DeviceKind; 3] = [DeviceKind::Cpu, DeviceKind::Cuda, DeviceKind::Vulkan];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            DeviceKind::Cpu => "cpu",
            DeviceKind::Cuda => "cuda",
            DeviceKind::Vulkan => "vulkan",
        }
    }

    /// Whether this build can create devices of this kind (its cargo feature is on).
    pub fn is_compiled(self) -> bool {
        match self {
            DeviceKind::Cpu => true,
            DeviceKind::Cuda => cfg!(feature = "cuda"),
            DeviceKind::Vulkan => cfg!(feature = "vulkan"),
        }
    }

    /// The kinds this build can create, e.g. `["cpu", "cuda"]`.
    pub fn compiled() -> Vec<&'static str> {
        Self::ALL
            .iter()
            .filter(|k| k.is_compiled())
            .map(|k| k.name())
            .collect()
    }
}

impl fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a device string was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeviceSpecError {
    /// Not of the form `cpu`, `cuda[:N]`, `vulkan[:N]` or `vulkan:cpu`.
    #[error("invalid device '{input}': {reason} (expected cpu, cuda:N, vulkan:N or vulkan:cpu)")]
    Syntax {
        /// The text as given.
        input: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A GPU kind whose cargo feature is not part of this build.
    #[error(
        "device '{input}' needs the `{kind}` cargo feature, which this build lacks \
         (rebuild with `--features {kind}`, or `--features model/{kind}` from another crate); \
         this build supports: {available}"
    )]
    NotCompiled {
        /// The text as given.
        input: String,
        /// The kind it names.
        kind: DeviceKind,
        /// Comma-separated kinds this build supports.
        available: String,
    },
    /// A device list with no entry or an empty entry.
    #[error("invalid device list '{input}': {reason}")]
    List {
        /// The list as given.
        input: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The environment variable holds an invalid device.
    #[error("environment variable {var}: {source}")]
    Env {
        /// The variable's name.
        var: &'static str,
        /// The parse error of its value.
        #[source]
        source: Box<DeviceSpecError>,
    },
}

/// One device as named on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceSpec {
    /// `cpu` (also `flex`): burn's flex CPU backend.
    Cpu,
    /// `cuda:N` (`cuda` alone is `cuda:0`): CUDA device with hardware index N.
    Cuda(usize),
    /// `vulkan:N` (`vulkan` alone is `vulkan:0`): the N-th discrete GPU that Vulkan reports.
    Vulkan(usize),
    /// `vulkan:cpu`: Vulkan's CPU adapter (a software implementation such as lavapipe).
    VulkanCpu,
}

impl DeviceSpec {
    /// The kind of this device.
    pub fn kind(&self) -> DeviceKind {
        match self {
            DeviceSpec::Cpu => DeviceKind::Cpu,
            DeviceSpec::Cuda(_) => DeviceKind::Cuda,
            DeviceSpec::Vulkan(_) | DeviceSpec::VulkanCpu => DeviceKind::Vulkan,
        }
    }

    /// The hardware index (`None` for the CPU and Vulkan's CPU adapter).
    pub fn index(&self) -> Option<usize> {
        match self {
            DeviceSpec::Cpu | DeviceSpec::VulkanCpu => None,
            DeviceSpec::Cuda(i) | DeviceSpec::Vulkan(i) => Some(*i),
        }
    }

    /// Whether this runs on one of burn's GPU backends rather than the flex CPU backend
    /// (`vulkan:cpu` counts: it is the GPU backend on a software adapter).
    pub fn is_gpu(&self) -> bool {
        !matches!(self, DeviceSpec::Cpu)
    }

    /// Whether the device may appear several times in a `--devices` list: the flex CPU and
    /// Vulkan's CPU adapter, whose replicas then share the one device (a way to check
    /// data-parallel training without GPUs). A physical GPU named twice is refused.
    pub fn may_repeat(&self) -> bool {
        matches!(self, DeviceSpec::Cpu | DeviceSpec::VulkanCpu)
    }

    /// The burn device (no autodiff; call `.autodiff()` on it for training).
    ///
    /// Parsing guarantees that the kind is compiled in, so this cannot fail. Creating the
    /// device is lazy in burn: a missing driver shows up at the first tensor operation.
    pub fn device(&self) -> Device {
        match *self {
            DeviceSpec::Cpu => Device::flex(),
            #[cfg(feature = "cuda")]
            DeviceSpec::Cuda(i) => Device::cuda(i),
            #[cfg(feature = "vulkan")]
            DeviceSpec::Vulkan(i) => Device::vulkan(burn::tensor::DeviceKind::DiscreteGpu(i)),
            #[cfg(feature = "vulkan")]
            DeviceSpec::VulkanCpu => Device::vulkan(burn::tensor::DeviceKind::Cpu),
            // Only reachable through a hand-built value in a build without the feature.
            #[allow(unreachable_patterns)]
            other => panic!(
                "device {other} is not compiled into this build (supported: {})",
                DeviceKind::compiled().join(", ")
            ),
        }
    }

    /// Read [`DEVICE_ENV`]: unset or empty means [`DeviceSpec::Cpu`].
    pub fn from_env() -> Result<DeviceSpec, DeviceSpecError> {
        Self::from_env_value(std::env::var(DEVICE_ENV).ok().as_deref())
    }

    /// [`DeviceSpec::from_env`] on a given value of the variable (`None` = unset).
    pub fn from_env_value(value: Option<&str>) -> Result<DeviceSpec, DeviceSpecError> {
        match value.map(str::trim) {
            None | Some("") => Ok(DeviceSpec::Cpu),
            Some(v) => v.parse().map_err(|e| DeviceSpecError::Env {
                var: DEVICE_ENV,
                source: Box::new(e),
            }),
        }
    }
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceSpec::Cpu => f.write_str("cpu"),
            DeviceSpec::Cuda(i) => write!(f, "cuda:{i}"),
            DeviceSpec::Vulkan(i) => write!(f, "vulkan:{i}"),
            DeviceSpec::VulkanCpu => f.write_str("vulkan:cpu"),
        }
    }
}

impl FromStr for DeviceSpec {
    type Err = DeviceSpecError;

    /// Parse `cpu`, `flex`, `cuda`, `cuda:N`, `vulkan`, `vulkan:N`, `vulkan:cpu`
    /// (case-insensitive, surrounding spaces ignored).
    fn from_str(input: &str) -> Result<Self, Self::Err> {
        let syntax = |reason: &str| DeviceSpecError::Syntax {
            input: input.to_string(),
            reason: reason.to_string(),
        };
        let text = input.trim().to_ascii_lowercase();
        let (name, index) = match text.split_once(':') {
            Some((n, i)) => (n, Some(i)),
            None => (text.as_str(), None),
        };
        let kind = match name {
            "cpu" | "flex" => DeviceKind::Cpu,
            "cuda" => DeviceKind::Cuda,
            "vulkan" => DeviceKind::Vulkan,
            "" => return Err(syntax("empty device name")),
            _ => return Err(syntax(&format!("unknown device kind '{name}'"))),
        };
        let vulkan_cpu = kind == DeviceKind::Vulkan && index == Some("cpu");
        let index = match index {
            None => 0,
            Some(_) if kind == DeviceKind::Cpu => {
                return Err(syntax("the cpu device takes no index"));
            }
            Some(_) if vulkan_cpu => 0,
            Some(i) => i.parse::<usize>().map_err(|_| {
                syntax(&format!("device index '{i}' is not a non-negative integer"))
            })?,
        };
        if !kind.is_compiled() {
            return Err(DeviceSpecError::NotCompiled {
                input: input.to_string(),
                kind,
                available: DeviceKind::compiled().join(", "),
            });
        }
        Ok(match kind {
            DeviceKind::Cpu => DeviceSpec::Cpu,
            DeviceKind::Cuda => DeviceSpec::Cuda(index),
            DeviceKind::Vulkan if vulkan_cpu => DeviceSpec::VulkanCpu,
            DeviceKind::Vulkan => DeviceSpec::Vulkan(index),
        })
    }
}

/// Parse a comma-separated device list (`--devices cuda:0,cuda:1`) for data-parallel training.
///
/// Every entry must parse with [`DeviceSpec::from_str`]; the list must be non-empty, hold one
/// kind only (burn's data parallelism runs one backend) and name no GPU twice. The CPU may be
/// named several times (`cpu,cpu`): its shards then run one after another on the one CPU
/// device, which checks data-parallel training without a GPU. So may `vulkan:cpu`
/// ([`DeviceSpec::may_repeat`]), whose shards run in threads as on GPUs.
pub fn parse_device_list(input: &str) -> Result<Vec<DeviceSpec>, DeviceSpecError> {
    let list_err = |reason: String| DeviceSpecError::List {
        input: input.to_string(),
        reason,
    };
    if input.trim().is_empty() {
        return Err(list_err("no device given".into()));
    }
    let mut specs: Vec<DeviceSpec> = Vec::new();
    for (pos, part) in input.split(',').enumerate() {
        if part.trim().is_empty() {
            return Err(list_err(format!("entry {} is empty", pos + 1)));
        }
        let spec: DeviceSpec = part.parse()?;
        if !spec.may_repeat() && specs.contains(&spec) {
            return Err(list_err(format!("{spec} is named twice")));
        }
        if let Some(first) = specs.first()
            && first.kind() != spec.kind()
        {
            return Err(list_err(format!(
                "mixes {} and {} devices; data parallelism needs one kind",
                first.kind(),
                spec.kind()
            )));
        }
        specs.push(spec);
    }
    Ok(specs)
}

/// The device selected by [`DEVICE_ENV`] (CPU when unset), for tests and tools that should run
/// unchanged on a GPU machine (`REDMOTION_DEVICE=cuda:0 cargo test --features cuda`).
pub fn env_device() -> Result<Device, DeviceSpecError> {
    Ok(DeviceSpec::from_env()?.device())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_parses_in_every_build() {
        assert_eq!("cpu".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cpu);
        assert_eq!(" CPU ".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cpu);
        assert_eq!("flex".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cpu);
        assert!(DeviceKind::compiled().contains(&"cpu"));
    }

    #[test]
    fn syntax_errors_name_the_input_and_reason() {
        for (input, needle) in [
            ("", "empty device name"),
            ("gpu:0", "unknown device kind 'gpu'"),
            ("cpu:1", "takes no index"),
            ("cuda:x", "'x' is not a non-negative integer"),
            ("cuda:-1", "'-1' is not a non-negative integer"),
            ("vulkan:", "'' is not a non-negative integer"),
        ] {
            let err = input.parse::<DeviceSpec>().unwrap_err();
            assert!(
                matches!(err, DeviceSpecError::Syntax { .. }),
                "{input}: {err:?}"
            );
            let msg = err.to_string();
            assert!(msg.contains(needle), "{input}: {msg}");
            assert!(msg.contains(&format!("'{input}'")), "{input}: {msg}");
        }
    }

    #[cfg(not(feature = "cuda"))]
    #[test]
    fn cuda_without_feature_is_a_clear_error() {
        let err = "cuda:1".parse::<DeviceSpec>().unwrap_err();
        assert_eq!(
            err,
            DeviceSpecError::NotCompiled {
                input: "cuda:1".into(),
                kind: DeviceKind::Cuda,
                available: DeviceKind::compiled().join(", "),
            }
        );
        let msg = err.to_string();
        assert!(msg.contains("`cuda` cargo feature"), "{msg}");
        assert!(msg.contains("--features cuda"), "{msg}");
        // A malformed index is still reported as such, not as a missing feature.
        assert!(matches!(
            "cuda:x".parse::<DeviceSpec>(),
            Err(DeviceSpecError::Syntax { .. })
        ));
    }

    #[cfg(not(feature = "vulkan"))]
    #[test]
    fn vulkan_without_feature_is_a_clear_error() {
        for input in ["vulkan:0", "vulkan:cpu"] {
            let err = input.parse::<DeviceSpec>().unwrap_err();
            assert!(
                matches!(
                    err,
                    DeviceSpecError::NotCompiled {
                        kind: DeviceKind::Vulkan,
                        ..
                    }
                ),
                "{input}: {err:?}"
            );
        }
    }

    #[cfg(feature = "cuda")]
    #[test]
    fn cuda_parses_with_feature() {
        assert_eq!("cuda".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(0));
        assert_eq!("cuda:3".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(3));
        assert_eq!(DeviceSpec::Cuda(3).index(), Some(3));
        assert!(DeviceSpec::Cuda(3).is_gpu());
    }

    #[cfg(feature = "vulkan")]
    #[test]
    fn vulkan_parses_with_feature() {
        assert_eq!(
            "Vulkan:2".parse::<DeviceSpec>().unwrap(),
            DeviceSpec::Vulkan(2)
        );
        assert_eq!(
            "vulkan".parse::<DeviceSpec>().unwrap(),
            DeviceSpec::Vulkan(0)
        );
        assert_eq!(
            " Vulkan:CPU ".parse::<DeviceSpec>().unwrap(),
            DeviceSpec::VulkanCpu
        );
        assert_eq!(DeviceSpec::VulkanCpu.index(), None);
        assert!(DeviceSpec::VulkanCpu.is_gpu());
        // The software adapter may repeat (replicas share it); a physical GPU may not.
        assert_eq!(
            parse_device_list("vulkan:cpu,vulkan:cpu").unwrap(),
            vec![DeviceSpec::VulkanCpu; 2]
        );
        assert!(parse_device_list("vulkan:0,vulkan:0").is_err());
        assert!(parse_device_list("vulkan:cpu,cpu").is_err());
    }

    #[test]
    fn display_round_trips() {
        let mut specs = vec![DeviceSpec::Cpu];
        if DeviceKind::Cuda.is_compiled() {
            specs.push(DeviceSpec::Cuda(7));
        }
        if DeviceKind::Vulkan.is_compiled() {
            specs.push(DeviceSpec::Vulkan(1));
            specs.push(DeviceSpec::VulkanCpu);
        }
        for s in specs {
            assert_eq!(s.to_string().parse::<DeviceSpec>().unwrap(), s);
        }
        assert_eq!(DeviceSpec::Cuda(2).to_string(), "cuda:2");
        assert_eq!(DeviceSpec::Vulkan(0).to_string(), "vulkan:0");
        assert_eq!(DeviceSpec::VulkanCpu.to_string(), "vulkan:cpu");
    }

    #[test]
    fn cpu_spec_builds_the_flex_device() {
        assert_eq!(DeviceSpec::Cpu.device(), crate::cpu());
        assert_eq!(DeviceSpec::Cpu.index(), None);
        assert!(!DeviceSpec::Cpu.is_gpu());
    }

    #[test]
    fn device_list_parses_and_rejects_bad_lists() {
        assert_eq!(parse_device_list("cpu").unwrap(), vec![DeviceSpec::Cpu]);
        assert_eq!(
            parse_device_list("cpu, cpu").unwrap(),
            vec![DeviceSpec::Cpu, DeviceSpec::Cpu]
        );
        for (input, needle) in [
            ("", "no device given"),
            ("  ", "no device given"),
            ("cpu,", "entry 2 is empty"),
            (",cpu", "entry 1 is empty"),
        ] {
            let err = parse_device_list(input).unwrap_err();
            assert!(err.to_string().contains(needle), "{input}: {err}");
        }
        // An entry's own error comes through unchanged.
        assert!(matches!(
            parse_device_list("cpu,gpu:1"),
            Err(DeviceSpecError::Syntax { .. })
        ));
    }

    #[cfg(feature = "cuda")]
    #[test]
    fn cuda_device_list() {
        assert_eq!(
            parse_device_list("cuda:0, cuda:1,cuda:3").unwrap(),
            vec![
                DeviceSpec::Cuda(0),
                DeviceSpec::Cuda(1),
                DeviceSpec::Cuda(3)
            ]
        );
        let err = parse_device_list("cuda:0,cpu").unwrap_err();
        assert!(err.to_string().contains("mixes cuda and cpu"), "{err}");
        assert_eq!(
            parse_device_list("cuda:1,cuda").unwrap(),
            vec![DeviceSpec::Cuda(1), DeviceSpec::Cuda(0)]
        );
        assert!(
            parse_device_list("cuda:0,cuda")
                .unwrap_err()
                .to_string()
                .contains("cuda:0 is named twice")
        );
    }

    #[test]
    fn env_value_defaults_to_cpu_and_reports_the_variable() {
        assert_eq!(DeviceSpec::from_env_value(None).unwrap(), DeviceSpec::Cpu);
        assert_eq!(
            DeviceSpec::from_env_value(Some(" ")).unwrap(),
            DeviceSpec::Cpu
        );
        assert_eq!(
            DeviceSpec::from_env_value(Some("cpu")).unwrap(),
            DeviceSpec::Cpu
        );
        let err = DeviceSpec::from_env_value(Some("tpu:0")).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.starts_with("environment variable REDMOTION_DEVICE: "),
            "{msg}"
        );
        assert!(msg.contains("unknown device kind 'tpu'"), "{msg}");
    }
}
