//! Every `shaders/*.wgsl` parses and validates with naga, as assembled by `volslice::shaders`.

use crate::common::harness::{cpu, Test};

use std::collections::BTreeSet;

/// Entry points each method shader must have.
const EXPECTED_ENTRY_POINTS: &[(&str, &[&str])] = &[
    ("fill.wgsl", &["vs_fullscreen", "fs_fill"]),
    ("format_probe.wgsl", &["vs_probe", "fs_probe"]),
    (
        "fragment_cost.wgsl",
        &[
            "vs_slice",
            "fs_constant",
            "fs_varying",
            "fs_nearest3d",
            "fs_linear3d",
            "fs_linear3d_lut",
            "fs_linear3d_lut_filtered",
            "fs_linear3d_lut_buffer",
            "fs_linear3d_lut_one",
            "fs_linear3d_lut_exp",
            "fs_stack1",
            "fs_stack2",
            "fs_stack1_lut_exp",
            "fs_stack2_lut_exp",
            "fs_classified3d",
        ],
    ),
    (
        "axis_aligned.wgsl",
        &[
            "vs_slice",
            "fs_slice",
            "vs_pass",
            "vs_pass_box",
            "fs_pass",
            "fs_pass_stencil",
            "fs_pass_shader",
            "vs_fade",
            "fs_fade",
        ],
    ),
    (
        "axis_aligned_split.wgsl",
        &[
            "vs_slice",
            "fs_slice",
            "vs_pass",
            "vs_pass_box",
            "fs_pass",
            "fs_pass_stencil",
            "fs_pass_shader",
        ],
    ),
    ("axis_stack_build.wgsl", &["vs_build", "fs_build"]),
    (
        "raycast.wgsl",
        &["vs_fullscreen", "vs_footprint", "fs_raycast"],
    ),
    (
        "view_aligned.wgsl",
        &[
            "vs_slice",
            "fs_slice",
            "vs_pass",
            "vs_pass_box",
            "fs_pass",
            "fs_pass_stencil",
            "fs_pass_shader",
            "vs_fullscreen",
            "vs_footprint",
            "fs_brick",
            "fs_brick_bits",
        ],
    ),
    ("occlusion.wgsl", &["vs_full", "fs_mark", "fs_mark_bits"]),
    (
        "present.wgsl",
        &[
            "vs_present",
            "fs_copy_from_bits",
            "fs_copy_from_bits_bits",
            "fs_copy_from_float",
            "fs_copy_from_float_bits",
            "fs_display_from_bits",
            "fs_display_from_float",
        ],
    ),
];

fn every_shader_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let on_disk: BTreeSet<String> = std::fs::read_dir(&dir)
        .expect("shaders/ exists")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| {
            n.ends_with(".wgsl") && !volslice::shaders::PRELUDES.iter().any(|(p, _)| p == n)
        })
        .collect();
    assert!(!on_disk.is_empty(), "no shaders found in {}", dir.display());
    // A variant (another set of preludes around a method's file, e.g.
    // axis_aligned_split.wgsl) has no file of its own: its source must be a file's.
    for (name, src, _) in volslice::shaders::METHOD_SHADERS {
        if !on_disk.contains(*name) {
            let twin = on_disk
                .iter()
                .find(|f| std::fs::read_to_string(dir.join(f)).is_ok_and(|t| t == *src));
            assert!(
                twin.is_some(),
                "{name} is neither a file in shaders/ nor a variant of one"
            );
        }
    }
    let registered: BTreeSet<String> = volslice::shaders::METHOD_SHADERS
        .iter()
        .map(|(n, _, _)| n.to_string())
        .filter(|n| on_disk.contains(n))
        .collect();
    assert_eq!(
        on_disk, registered,
        "every shaders/*.wgsl must be registered in src/shaders.rs METHOD_SHADERS"
    );
    for name in &on_disk {
        let src = volslice::shaders::assemble(name).unwrap();
        let module = naga::front::wgsl::parse_str(&src)
            .unwrap_or_else(|e| panic!("shaders/{name}: {}", e.emit_to_string(&src)));
        let mut v = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        );
        v.validate(&module)
            .unwrap_or_else(|e| panic!("shaders/{name}: {}", e.emit_to_string(&src)));
        let eps: BTreeSet<&str> = module
            .entry_points
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        if let Some((_, want)) = EXPECTED_ENTRY_POINTS.iter().find(|(n, _)| n == name) {
            for w in *want {
                assert!(
                    eps.contains(w),
                    "shaders/{name} lacks entry point {w}; has {eps:?}"
                );
            }
        } else {
            panic!("shaders/{name} has no entry in EXPECTED_ENTRY_POINTS of tests/rendering/shaders.rs");
        }
    }
}

/// Every uniform struct the Rust side writes has the layout of its WGSL twin: the same
/// members in the same order at the same offsets, and the same size (naga's layouter, the
/// rules wgpu validates buffers against). A field added on one side only fails here.
fn mirrored_uniform_structs_match_their_wgsl_layout() {
    let structs = volslice::measure::layouts::mirrored_structs();
    assert!(structs.len() >= 5, "{structs:?}");
    for m in structs {
        let src = volslice::shaders::assemble(m.shader).unwrap();
        let module = naga::front::wgsl::parse_str(&src).unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        let (handle, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(m.wgsl))
            .unwrap_or_else(|| panic!("struct {} in {}", m.wgsl, m.shader));
        let naga::TypeInner::Struct { members, .. } = &ty.inner else {
            panic!("{} is not a struct", m.wgsl);
        };
        let wgsl: Vec<(&str, usize)> = members
            .iter()
            .map(|mem| (mem.name.as_deref().unwrap_or("?"), mem.offset as usize))
            .collect();
        assert_eq!(
            wgsl, m.fields,
            "{} in {}: members (name, offset)",
            m.wgsl, m.shader
        );
        assert_eq!(
            layouter[handle].size as usize, m.size,
            "{} in {}: size",
            m.wgsl, m.shader
        );
    }
}

fn scene_uniforms_match_wgsl_layout() {
    let src = volslice::shaders::assemble("fill.wgsl").unwrap();
    let module = naga::front::wgsl::parse_str(&src).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, _) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("Scene"))
        .expect("struct Scene in common.wgsl");
    assert_eq!(
        layouter[handle].size as usize,
        std::mem::size_of::<volslice::gpu::SceneUniforms>()
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(every_shader_validates),
        cpu!(mirrored_uniform_structs_match_their_wgsl_layout),
        cpu!(scene_uniforms_match_wgsl_layout),
    ]
}
