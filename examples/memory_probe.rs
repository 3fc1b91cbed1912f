//! What one memory instruction costs in a compute shader on the first
//! Vulkan device the loader lists: the probe behind docs/performance.md ("What lavapipe's
//! memory instructions cost"). Each kernel reads 10 u32 "prototypes" and
//! 10 f32 "weights" per pixel (prototype-major, like the model) and writes
//! one value, or read-modify-writes the 10 weights, through a different
//! kind of memory access; it prints the best of 15 dispatches.
//!
//!     cargo run --release --example memory_probe [PIXELS] [NAME,NAME...]
//!
//! PIXELS defaults to 1920·1080 and must be a multiple of 256. Raw ash, no
//! riskseg code: the kernels are not riskseg's, only their access patterns.

use ash::vk;
use std::time::Instant;

const K: u32 = 10;

struct Kernel {
    name: &'static str,
    /// GLSL body after the shared header.
    src: String,
    /// Descriptor type, buffer (0 prototypes, 1 weights, 2 output) and
    /// texel format of each binding.
    binds: Vec<(vk::DescriptorType, usize, vk::Format)>,
    /// Pixels per invocation.
    per_invocation: u32,
    /// Push the buffers' device addresses (buffer_reference).
    bda: bool,
}

fn compile(src: &str) -> Vec<u32> {
    let c = shaderc::Compiler::new().expect("shaderc");
    let mut o = shaderc::CompileOptions::new().expect("shaderc options");
    o.set_target_env(
        shaderc::TargetEnv::Vulkan,
        shaderc::EnvVersion::Vulkan1_2 as u32,
    );
    o.set_target_spirv(shaderc::SpirvVersion::V1_5);
    o.set_optimization_level(shaderc::OptimizationLevel::Performance);
    match c.compile_into_spirv(
        src,
        shaderc::ShaderKind::Compute,
        "probe.comp",
        "main",
        Some(&o),
    ) {
        Ok(a) => a.as_binary().to_vec(),
        Err(e) => panic!("{e}\n{src}"),
    }
}

fn kernels() -> Vec<Kernel> {
    use vk::DescriptorType as T;
    use vk::Format as F;
    let (sb, st, ut) = (
        T::STORAGE_BUFFER,
        T::STORAGE_TEXEL_BUFFER,
        T::UNIFORM_TEXEL_BUFFER,
    );
    let u = F::UNDEFINED;
    let ssbo = "layout(std430, binding = 0) readonly buffer P { uint protos[]; };\n\
                layout(std430, binding = 1) readonly buffer W { float weights[]; };\n\
                layout(std430, binding = 2) writeonly buffer O { float outv[]; };\n";
    // 10 prototype and weight loads per pixel through LP / LW.
    let body = "uint p = gl_GlobalInvocationID.x; float acc = 0.0;\n\
                [[unroll]] for (uint i = 0u; i < 10u; ++i) {\n\
                    acc += LW(i * pc.npix + p) * float(LP(i * pc.npix + p) & 255u);\n\
                }\n";
    // The same, four pixels per invocation with four-texel loads; INDEX(i)
    // is the quad's texel of prototype i.
    let body4 = "uint p = gl_GlobalInvocationID.x; uint nq = pc.npix / 4u; vec4 acc = vec4(0.0);\n\
                 [[unroll]] for (uint i = 0u; i < 10u; ++i) {\n\
                     uvec4 q = imageLoad(protos, int(INDEX(i)));\n\
                     acc += imageLoad(weights, int(INDEX(i))) * vec4(q & 255u);\n\
                 }\n\
                 imageStore(outv, int(p), acc);\n";
    let img4 = "layout(binding = 0, rgba32ui) readonly uniform uimageBuffer protos;\n\
                layout(binding = 1, rgba32f) readonly uniform imageBuffer weights;\n\
                layout(binding = 2, rgba32f) writeonly uniform imageBuffer outv;\n";
    vec![
        Kernel {
            name: "empty",
            src: format!("{ssbo}void main() {{}}"),
            binds: vec![(sb, 0, u), (sb, 1, u), (sb, 2, u)],
            per_invocation: 1,
            bda: false,
        },
        Kernel {
            name: "copy_ssbo",
            src: format!("{ssbo}void main() {{ uint p = gl_GlobalInvocationID.x; outv[p] = weights[p]; }}"),
            binds: vec![(sb, 0, u), (sb, 1, u), (sb, 2, u)],
            per_invocation: 1,
            bda: false,
        },
        Kernel {
            name: "load_ssbo",
            src: format!("{ssbo}#define LP(j) protos[j]\n#define LW(j) weights[j]\nvoid main() {{ {body} outv[p] = acc; }}"),
            binds: vec![(sb, 0, u), (sb, 1, u), (sb, 2, u)],
            per_invocation: 1,
            bda: false,
        },
        Kernel {
            name: "load_bda",
            src: format!(
                "layout(buffer_reference, std430) readonly buffer U {{ uint v[]; }};\n\
                 layout(buffer_reference, std430) buffer Fl {{ float v[]; }};\n\
                 layout(push_constant) uniform Addr {{ U protos; Fl weights; Fl outv; uint npix; }} pc;\n\
                 #define LP(j) pc.protos.v[j]\n#define LW(j) pc.weights.v[j]\n\
                 void main() {{ {body} pc.outv.v[p] = acc; }}"
            ),
            binds: vec![],
            per_invocation: 1,
            bda: true,
        },
        Kernel {
            name: "load_uniform_texel",
            src: format!(
                "layout(binding = 0) uniform usamplerBuffer protos;\n\
                 layout(binding = 1) uniform samplerBuffer weights;\n\
                 layout(std430, binding = 2) writeonly buffer O {{ float outv[]; }};\n\
                 #define LP(j) texelFetch(protos, int(j)).r\n#define LW(j) texelFetch(weights, int(j)).r\n\
                 void main() {{ {body} outv[p] = acc; }}"
            ),
            binds: vec![(ut, 0, F::R32_UINT), (ut, 1, F::R32_SFLOAT), (sb, 2, u)],
            per_invocation: 1,
            bda: false,
        },
        Kernel {
            name: "load_storage_texel",
            src: format!(
                "layout(binding = 0, r32ui) readonly uniform uimageBuffer protos;\n\
                 layout(binding = 1, r32f) readonly uniform imageBuffer weights;\n\
                 layout(std430, binding = 2) writeonly buffer O {{ float outv[]; }};\n\
                 #define LP(j) imageLoad(protos, int(j)).r\n#define LW(j) imageLoad(weights, int(j)).r\n\
                 void main() {{ {body} outv[p] = acc; }}"
            ),
            binds: vec![(st, 0, F::R32_UINT), (st, 1, F::R32_SFLOAT), (sb, 2, u)],
            per_invocation: 1,
            bda: false,
        },
        Kernel {
            name: "load_storage_texel4",
            src: format!("{img4}#define INDEX(i) (i * nq + p)\nvoid main() {{ {body4} }}"),
            binds: vec![(st, 0, F::R32G32B32A32_UINT), (st, 1, F::R32G32B32A32_SFLOAT), (st, 2, F::R32G32B32A32_SFLOAT)],
            per_invocation: 4,
            bda: false,
        },
        Kernel {
            name: "load_storage_texel4_blocked",
            // Prototype-major within blocks of 8 quads (32 pixels).
            src: format!("{img4}#define INDEX(i) (((p >> 3) * 10u + i) * 8u + (p & 7u))\nvoid main() {{ {body4} }}"),
            binds: vec![(st, 0, F::R32G32B32A32_UINT), (st, 1, F::R32G32B32A32_SFLOAT), (st, 2, F::R32G32B32A32_SFLOAT)],
            per_invocation: 4,
            bda: false,
        },
        Kernel {
            name: "load_ssbo4_blocked",
            // The blocked texel4 kernel with vec4 storage-buffer loads, to
            // compare drivers (Mesa 22.3 runs each as a loop over the lanes).
            src: "layout(std430, binding = 0) readonly buffer P { uvec4 protos[]; };\n\
                  layout(std430, binding = 1) readonly buffer W { vec4 weights[]; };\n\
                  layout(std430, binding = 2) writeonly buffer O { vec4 outv[]; };\n\
                  void main() { uint p = gl_GlobalInvocationID.x; vec4 acc = vec4(0.0);\n\
                  [[unroll]] for (uint i = 0u; i < 10u; ++i) { uint j = ((p >> 3) * 10u + i) * 8u + (p & 7u);\n\
                  acc += weights[j] * vec4(protos[j] & 255u); }\n\
                  outv[p] = acc; }"
                .into(),
            binds: vec![(sb, 0, u), (sb, 1, u), (sb, 2, u)],
            per_invocation: 4,
            bda: false,
        },
        Kernel {
            name: "rmw_ssbo",
            src: "layout(std430, binding = 0) buffer W { float weights[]; };\n\
                  void main() { uint p = gl_GlobalInvocationID.x;\n\
                  [[unroll]] for (uint i = 0u; i < 10u; ++i) { uint j = i * pc.npix + p; weights[j] = weights[j] * 0.99 + 0.001; } }"
                .into(),
            binds: vec![(sb, 1, u)],
            per_invocation: 1,
            bda: false,
        },
        Kernel {
            name: "rmw_texel_load_ssbo_store",
            src: "layout(binding = 0, r32f) readonly uniform imageBuffer wt;\n\
                  layout(std430, binding = 1) buffer W { float weights[]; };\n\
                  void main() { uint p = gl_GlobalInvocationID.x;\n\
                  [[unroll]] for (uint i = 0u; i < 10u; ++i) { uint j = i * pc.npix + p; weights[j] = imageLoad(wt, int(j)).r * 0.99 + 0.001; } }"
                .into(),
            binds: vec![(st, 1, F::R32_SFLOAT), (sb, 1, u)],
            per_invocation: 1,
            bda: false,
        },
        Kernel {
            name: "rmw_texel4_load_ssbo4_store",
            src: "layout(binding = 0, rgba32f) readonly uniform imageBuffer wt;\n\
                  layout(std430, binding = 1) buffer W { vec4 weights[]; };\n\
                  void main() { uint p = gl_GlobalInvocationID.x; uint nq = pc.npix / 4u;\n\
                  [[unroll]] for (uint i = 0u; i < 10u; ++i) { uint j = i * nq + p; weights[j] = imageLoad(wt, int(j)) * 0.99 + 0.001; } }"
                .into(),
            binds: vec![(st, 1, F::R32G32B32A32_SFLOAT), (sb, 1, u)],
            per_invocation: 4,
            bda: false,
        },
        Kernel {
            name: "rmw_texel4_load_ssbo_u64x2_store",
            src: "#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require\n\
                  layout(binding = 0, rgba32f) readonly uniform imageBuffer wt;\n\
                  layout(std430, binding = 1) buffer W { u64vec2 weights[]; };\n\
                  void main() { uint p = gl_GlobalInvocationID.x; uint nq = pc.npix / 4u;\n\
                  [[unroll]] for (uint i = 0u; i < 10u; ++i) { uint j = i * nq + p; uvec4 b = floatBitsToUint(imageLoad(wt, int(j)) * 0.99 + 0.001);\n\
                  weights[j] = u64vec2(pack64(b.xy), pack64(b.zw)); } }"
                .into(),
            binds: vec![(st, 1, F::R32G32B32A32_SFLOAT), (sb, 1, u)],
            per_invocation: 4,
            bda: false,
        },
        Kernel {
            name: "rmw_texel4_load_texel4_store",
            src: "layout(binding = 0, rgba32f) readonly uniform imageBuffer wt;\n\
                  layout(binding = 1, rgba32f) writeonly uniform imageBuffer wo;\n\
                  void main() { uint p = gl_GlobalInvocationID.x; uint nq = pc.npix / 4u;\n\
                  [[unroll]] for (uint i = 0u; i < 10u; ++i) { uint j = i * nq + p; imageStore(wo, int(j), imageLoad(wt, int(j)) * 0.99 + 0.001); } }"
                .into(),
            binds: vec![(st, 1, F::R32G32B32A32_SFLOAT), (st, 1, F::R32G32B32A32_SFLOAT)],
            per_invocation: 4,
            bda: false,
        },
    ]
}

fn main() {
    let n: u32 = std::env::args()
        .nth(1)
        .map_or(1920 * 1080, |s| s.parse().expect("PIXELS"));
    assert!(n % 256 == 0, "PIXELS must be a multiple of 256");
    let only: Option<String> = std::env::args().nth(2);
    // SAFETY: a throwaway probe; every handle is used on the device that
    // made it, and the process exits without teardown.
    unsafe {
        let entry = ash::Entry::load().expect("Vulkan loader");
        let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_2);
        let instance = entry
            .create_instance(
                &vk::InstanceCreateInfo::default().application_info(&app),
                None,
            )
            .expect("instance");
        let pd = instance.enumerate_physical_devices().expect("devices")[0];
        let name = instance.get_physical_device_properties(pd);
        println!(
            "{:?}, {n} pixels",
            name.device_name_as_c_str().unwrap_or_default()
        );
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default().buffer_device_address(true);
        let qi = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(0)
            .queue_priorities(&[1.0])];
        let feats = vk::PhysicalDeviceFeatures::default().shader_int64(true);
        let info = vk::DeviceCreateInfo::default()
            .enabled_features(&feats)
            .queue_create_infos(&qi)
            .push_next(&mut f12);
        let dev = instance.create_device(pd, &info, None).expect("device");
        let queue = dev.get_device_queue(0, 0);
        let mp = instance.get_physical_device_memory_properties(pd);
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let mt = (0..mp.memory_type_count)
            .find(|&i| mp.memory_types[i as usize].property_flags.contains(host))
            .expect("host-visible memory");
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER
            | vk::BufferUsageFlags::STORAGE_TEXEL_BUFFER
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
        let mut bufs = vec![];
        let mut addrs = vec![];
        for (i, size) in [K * n * 4, K * n * 4, n * 4].into_iter().enumerate() {
            let size = u64::from(size);
            let b = dev
                .create_buffer(
                    &vk::BufferCreateInfo::default().size(size).usage(usage),
                    None,
                )
                .expect("buffer");
            let req = dev.get_buffer_memory_requirements(b);
            let mut flags = vk::MemoryAllocateFlagsInfo::default()
                .flags(vk::MemoryAllocateFlags::DEVICE_ADDRESS);
            let alloc = vk::MemoryAllocateInfo::default()
                .allocation_size(req.size)
                .memory_type_index(mt)
                .push_next(&mut flags);
            let m = dev.allocate_memory(&alloc, None).expect("memory");
            dev.bind_buffer_memory(b, m, 0).expect("bind");
            let ptr = dev
                .map_memory(m, 0, size, vk::MemoryMapFlags::empty())
                .expect("map") as *mut u32;
            for j in 0..(size / 4) as usize {
                *ptr.add(j) = match i {
                    0 => (j as u32).wrapping_mul(2_654_435_761) | 0xFF00_0000,
                    1 => 0.5f32.to_bits(),
                    _ => 0,
                };
            }
            addrs.push(
                dev.get_buffer_device_address(&vk::BufferDeviceAddressInfo::default().buffer(b)),
            );
            bufs.push(b);
        }
        let types = [
            vk::DescriptorType::STORAGE_BUFFER,
            vk::DescriptorType::UNIFORM_TEXEL_BUFFER,
            vk::DescriptorType::STORAGE_TEXEL_BUFFER,
        ];
        let sizes = types.map(|ty| vk::DescriptorPoolSize {
            ty,
            descriptor_count: 64,
        });
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(32)
            .pool_sizes(&sizes);
        let pool = dev.create_descriptor_pool(&pool_info, None).expect("pool");
        let cpool = dev
            .create_command_pool(
                &vk::CommandPoolCreateInfo::default().queue_family_index(0),
                None,
            )
            .expect("command pool");
        let cb_info = vk::CommandBufferAllocateInfo::default()
            .command_pool(cpool)
            .command_buffer_count(1);
        let cb = dev
            .allocate_command_buffers(&cb_info)
            .expect("command buffer")[0];
        let fence = dev
            .create_fence(&vk::FenceCreateInfo::default(), None)
            .expect("fence");
        let header = "#version 460\n#extension GL_EXT_buffer_reference : require\n\
                      #extension GL_EXT_control_flow_attributes : require\n\
                      layout(local_size_x = 64) in;\n";
        for k in kernels() {
            if only
                .as_ref()
                .is_some_and(|o| !o.split(',').any(|x| x == k.name))
            {
                continue;
            }
            let push_block = if k.bda {
                ""
            } else {
                "layout(push_constant) uniform Push { uint npix; } pc;\n"
            };
            let code = compile(&format!("{header}{push_block}{}", k.src));
            let binds: Vec<_> = k
                .binds
                .iter()
                .enumerate()
                .map(|(i, b)| {
                    vk::DescriptorSetLayoutBinding::default()
                        .binding(i as u32)
                        .descriptor_type(b.0)
                        .descriptor_count(1)
                        .stage_flags(vk::ShaderStageFlags::COMPUTE)
                })
                .collect();
            let set_layout = dev
                .create_descriptor_set_layout(
                    &vk::DescriptorSetLayoutCreateInfo::default().bindings(&binds),
                    None,
                )
                .expect("set layout");
            let ranges = [vk::PushConstantRange::default()
                .stage_flags(vk::ShaderStageFlags::COMPUTE)
                .size(32)];
            let layouts = [set_layout];
            let pl_info = vk::PipelineLayoutCreateInfo::default()
                .set_layouts(&layouts)
                .push_constant_ranges(&ranges);
            let layout = dev
                .create_pipeline_layout(&pl_info, None)
                .expect("pipeline layout");
            let module = dev
                .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&code), None)
                .expect("module");
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module)
                .name(c"main");
            let pipe_info = [vk::ComputePipelineCreateInfo::default()
                .stage(stage)
                .layout(layout)];
            let pipe = dev
                .create_compute_pipelines(vk::PipelineCache::null(), &pipe_info, None)
                .map_err(|(_, e)| e)
                .expect("pipeline")[0];
            let set_info = vk::DescriptorSetAllocateInfo::default()
                .descriptor_pool(pool)
                .set_layouts(&layouts);
            let set = dev.allocate_descriptor_sets(&set_info).expect("set")[0];
            for (i, &(ty, b, format)) in k.binds.iter().enumerate() {
                let write = vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(i as u32)
                    .descriptor_type(ty);
                let info = [vk::DescriptorBufferInfo::default()
                    .buffer(bufs[b])
                    .range(vk::WHOLE_SIZE)];
                if ty == vk::DescriptorType::STORAGE_BUFFER {
                    dev.update_descriptor_sets(&[write.buffer_info(&info)], &[]);
                } else {
                    let view_info = vk::BufferViewCreateInfo::default()
                        .buffer(bufs[b])
                        .format(format)
                        .range(vk::WHOLE_SIZE);
                    let view = [dev.create_buffer_view(&view_info, None).expect("view")];
                    dev.update_descriptor_sets(&[write.texel_buffer_view(&view)], &[]);
                }
            }
            let mut push = [0u8; 32];
            if k.bda {
                for (i, a) in addrs.iter().enumerate() {
                    push[8 * i..8 * i + 8].copy_from_slice(&a.to_ne_bytes());
                }
                push[24..28].copy_from_slice(&n.to_ne_bytes());
            } else {
                push[0..4].copy_from_slice(&n.to_ne_bytes());
            }
            let mut best = f64::INFINITY;
            for _ in 0..15 {
                dev.begin_command_buffer(cb, &vk::CommandBufferBeginInfo::default())
                    .expect("begin");
                dev.cmd_bind_pipeline(cb, vk::PipelineBindPoint::COMPUTE, pipe);
                if !k.binds.is_empty() {
                    dev.cmd_bind_descriptor_sets(
                        cb,
                        vk::PipelineBindPoint::COMPUTE,
                        layout,
                        0,
                        &[set],
                        &[],
                    );
                }
                dev.cmd_push_constants(cb, layout, vk::ShaderStageFlags::COMPUTE, 0, &push);
                dev.cmd_dispatch(cb, n / k.per_invocation / 64, 1, 1);
                dev.end_command_buffer(cb).expect("end");
                let cbs = [cb];
                let t = Instant::now();
                dev.queue_submit(
                    queue,
                    &[vk::SubmitInfo::default().command_buffers(&cbs)],
                    fence,
                )
                .expect("submit");
                dev.wait_for_fences(&[fence], true, u64::MAX).expect("wait");
                best = best.min(t.elapsed().as_secs_f64() * 1e3);
                dev.reset_fences(&[fence]).expect("reset");
            }
            println!(
                "{:30} {:8.2} ms  {:6.2} ns/pixel",
                k.name,
                best,
                best * 1e6 / f64::from(n)
            );
        }
    }
}
