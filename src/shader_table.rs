// The SPIR-V modules that exist, one row each: (constant name in
// `crate::shaders`, source in glsl/, macro definitions). build.rs compiles
// exactly these (and fails on a glsl/*.comp that no row names); the kernel
// registry (src/kernels.rs) picks among them by device profile. Included
// by build.rs, so plain Rust without paths.

/// One SPIR-V module: (name, source, defines).
pub type ShaderRow = (&'static str, &'static str, &'static [(&'static str, &'static str)]);

pub const SHADER_TABLE: &[ShaderRow] = &[
    ("EDGES", "edges.comp", &[]),
    ("CLASSIFY", "classify.comp", &[]),
    // The rows path with subgroup shuffles (GPUs that have them).
    ("ANNEAL", "anneal.comp", &[("USE_SUBGROUP", "1")]),
    // Without subgroup operations: the portable rows path, and the tiles
    // path of CPU devices.
    ("ANNEAL_PORTABLE", "anneal.comp", &[("USE_SUBGROUP", "0")]),
    ("LEARN", "learn.comp", &[]),
    ("REPLACE", "replace.comp", &[]),
];
