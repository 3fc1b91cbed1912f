//! The C API from C (that the committed header is what cbindgen makes of
//! src/capi/ is checked by dev/tests/header.rs). The example
//! (examples/c/detect.c) is built with the system C
//! compiler against the shared and the static library, the C tests
//! (tests/c/) against the shared one; they run on the default device
//! (lavapipe in CI), and again under valgrind.
//!
//! Needs `cc`, valgrind (set RISKSEG_SKIP_VALGRIND=1 to skip those runs)
//! and, for the embedded-device test, the Vulkan headers (Debian:
//! libvulkan-dev).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use riskseg::capi::{riskseg_last_error, riskseg_status, status};
use riskseg::{Engine, EngineConfig, Params};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Where the libraries of this build are: cargo builds the crate's cdylib
/// and staticlib next to the rlib this test links, in target/<profile>/deps.
struct Libs {
    dir: PathBuf,
    shared: PathBuf,
    static_lib: PathBuf,
}

fn libs() -> Libs {
    let exe = std::env::current_exe().expect("test binary path");
    let deps = exe.parent().expect("deps directory").to_path_buf();
    for dir in [
        deps.clone(),
        deps.parent().map(Path::to_path_buf).unwrap_or_default(),
    ] {
        let shared = dir.join("libriskseg.so");
        let static_lib = dir.join("libriskseg.a");
        if shared.is_file() && static_lib.is_file() {
            soname_link(&dir);
            return Libs {
                dir,
                shared,
                static_lib,
            };
        }
    }
    panic!(
        "libriskseg.so / libriskseg.a not found next to {} (Cargo.toml [lib] crate-type must \
         list cdylib and staticlib)",
        exe.display()
    );
}

/// The shared library's SONAME is libriskseg.so.0 (build.rs), which is what
/// a program linked with -lriskseg asks for at run time: cargo writes only
/// libriskseg.so, so the build directory gets the link an install makes.
fn soname_link(dir: &Path) {
    let link = dir.join("libriskseg.so.0");
    if std::fs::read_link(&link).is_ok_and(|t| t == Path::new("libriskseg.so")) {
        return;
    }
    // Made aside and renamed over, so a test running at the same time
    // never sees it missing.
    let tmp = dir.join(format!("libriskseg.so.0.tmp{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink("libriskseg.so", &tmp).expect("link libriskseg.so.0");
    std::fs::rename(&tmp, &link).expect("link libriskseg.so.0");
}

/// `Libs.private` of scripts/riskseg.pc.in: what `rustc --print
/// native-static-libs` lists for the staticlib (ash opens libvulkan at run
/// time, so it is not linked).
fn libs_private() -> Vec<String> {
    let pc = std::fs::read_to_string(root().join("scripts/riskseg.pc.in"))
        .expect("scripts/riskseg.pc.in");
    let line = pc
        .lines()
        .find_map(|l| l.strip_prefix("Libs.private:"))
        .expect("riskseg.pc.in has Libs.private");
    line.split_whitespace().map(str::to_owned).collect()
}

/// A fresh scratch directory for one test, under the target directory.
fn scratch(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .join("c-api-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch directory");
    dir
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Link {
    Shared,
    Static,
}

/// Compiles C sources with the system compiler, strictly, against
/// include/riskseg.h.
fn compile(sources: &[&str], out: &Path, link: Link) -> PathBuf {
    compile_with(sources, out, link, "include")
}

/// Compiles C sources against the riskseg.h in `include` (relative to the
/// repository root).
fn compile_with(sources: &[&str], out: &Path, link: Link, include: &str) -> PathBuf {
    let libs = libs();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let mut cmd = Command::new(&cc);
    cmd.args(["-std=c11", "-D_DEFAULT_SOURCE", "-g", "-O1"])
        .args(["-Wall", "-Wextra", "-Werror"])
        .arg("-I")
        .arg(root().join(include));
    for s in sources {
        cmd.arg(root().join(s));
    }
    cmd.arg("-o").arg(out);
    match link {
        Link::Shared => {
            cmd.arg(format!("-L{}", libs.dir.display()))
                .arg("-lriskseg")
                .arg(format!("-Wl,-rpath,{}", libs.dir.display()));
        }
        Link::Static => {
            cmd.arg(&libs.static_lib).args(libs_private());
        }
    }
    cmd.args(["-lpthread", "-lm", "-ldl"]);
    let output = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler `{cc}`: {e}"));
    assert!(
        output.status.success(),
        "{cc} failed for {sources:?}:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    if link == Link::Static {
        // The static executable must not need the shared library.
        let ldd = Command::new("ldd").arg(out).output();
        if let Ok(ldd) = ldd {
            let text = String::from_utf8_lossy(&ldd.stdout);
            assert!(
                !text.contains("libriskseg"),
                "static build links libriskseg.so:\n{text}"
            );
        }
    }
    let _ = libs.shared;
    out.to_path_buf()
}

fn command(program: &Path) -> Command {
    let mut cmd = Command::new(program);
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        cmd.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    cmd
}

fn run(mut cmd: Command) -> Output {
    let text = format!("{cmd:?}");
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {text}: {e}"));
    assert!(
        out.status.success(),
        "{text} failed ({}):\n--- stdout\n{}\n--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The frames of examples/c/frames.ppm: (width, height, RGB frames).
fn fixture_frames() -> (u32, u32, Vec<Vec<u8>>) {
    let bytes = std::fs::read(root().join("examples/c/frames.ppm")).expect("frames.ppm");
    let mut frames = Vec::new();
    let (mut w, mut h) = (0u32, 0u32);
    let mut rest = &bytes[..];
    while !rest.is_empty() {
        // The fixture's headers are exactly "P6\n<w> <h>\n255\n".
        let mut fields = Vec::new();
        let mut at = 0;
        while fields.len() < 4 {
            let end = rest[at..]
                .iter()
                .position(|c| c.is_ascii_whitespace())
                .expect("PPM header")
                + at;
            fields.push(std::str::from_utf8(&rest[at..end]).expect("ASCII header"));
            at = end + 1;
        }
        assert_eq!((fields[0], fields[3]), ("P6", "255"));
        w = fields[1].parse().expect("width");
        h = fields[2].parse().expect("height");
        let n = (w * h * 3) as usize;
        frames.push(rest[at..at + n].to_vec());
        rest = &rest[at + n..];
    }
    (w, h, frames)
}

fn read_pgm(path: &Path, w: u32, h: u32) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = format!("P5\n{w} {h}\n255\n");
    assert!(
        bytes.starts_with(header.as_bytes()),
        "{}: header",
        path.display()
    );
    let px = bytes[header.len()..].to_vec();
    assert_eq!(px.len(), (w * h) as usize, "{}: size", path.display());
    px
}

const BOOTSTRAP: u32 = 6;

/// detect.c, linked both ways and fed the frames in different layouts,
/// writes the same maps, and they are the Rust API's p(obstacle) as u8.
#[test]
fn detect_example_shared_and_static() {
    let dir = scratch("detect");
    let shared = compile(&["examples/c/detect.c"], &dir.join("detect"), Link::Shared);
    let static_exe = compile(
        &["examples/c/detect.c"],
        &dir.join("detect-static"),
        Link::Static,
    );
    let frames = root().join("examples/c/frames.ppm");
    let bootstrap = BOOTSTRAP.to_string();
    let runs: [(&Path, &str, &[&str]); 3] = [
        (
            &shared,
            "shared-bgra",
            &["--format", "bgra", "--pad", "7", "--validation"],
        ),
        (
            &static_exe,
            "static-rgb-sync",
            &["--format", "rgb", "--sync"],
        ),
        (
            &static_exe,
            "static-bgr",
            &["--format", "bgr", "--pad", "1"],
        ),
    ];
    let (w, h, input) = fixture_frames();

    // The same frames through the Rust API.
    let engine = Engine::new(&EngineConfig::default()).expect("engine");
    let params = Params {
        bootstrap_frames: BOOTSTRAP,
        ..Params::default()
    };
    let mut stream = engine.create_stream(w, h, &params).expect("stream");
    let expected: Vec<Vec<u8>> = input
        .iter()
        .map(|rgb| {
            let (p, _) = stream.process(rgb).expect("process");
            p.iter()
                .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
                .collect()
        })
        .collect();

    for (exe, name, args) in runs {
        let out = dir.join(name);
        std::fs::create_dir_all(&out).expect("output directory");
        let mut cmd = command(exe);
        cmd.args(args)
            .args(["--bootstrap", &bootstrap])
            .arg(&frames)
            .arg(&out);
        let stdout = String::from_utf8_lossy(&run(cmd).stdout).into_owned();
        assert!(stdout.contains("16 frames written"), "{name}: {stdout}");
        for (i, want) in expected.iter().enumerate() {
            let got = read_pgm(&out.join(format!("prob_{i:03}.pgm")), w, h);
            assert!(got == *want, "{name}: frame {i} differs from the Rust API");
        }
    }

    // The square (12x12 at rows 12..24, x from 9 in the last frame) is an
    // obstacle and the background is not.
    let last = &expected[expected.len() - 1];
    let (mut inside, mut outside, mut n_in, mut n_out) = (0u32, 0u32, 0u32, 0u32);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let v = u32::from(last[y * w as usize + x]);
            if (12..24).contains(&y) && (9..21).contains(&x) {
                inside += v;
                n_in += 1;
            } else if !(10..26).contains(&y) || x > 23 {
                outside += v;
                n_out += 1;
            }
        }
    }
    assert!(inside / n_in > 200, "square mean {}", inside / n_in);
    assert!(outside / n_out < 40, "background mean {}", outside / n_out);
}

/// Runs tests/c/status_test.c in its three modes, tests/c/model_test.c,
/// tests/c/misuse_test.c and tests/c/v1_test.c;
/// together with the panic check below (a panic cannot be provoked from C
/// without a bug) every status code is produced.
#[test]
fn every_status_code_from_c() {
    let dir = scratch("status");
    let exe = compile(
        &["tests/c/status_test.c"],
        &dir.join("status_test"),
        Link::Shared,
    );
    let mut produced = BTreeSet::new();
    let mut collect = |out: Output| {
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            if let Some(code) = line.strip_prefix("produced ") {
                produced.insert(code.parse::<i32>().expect("status code"));
            }
        }
    };

    let mut main = command(&exe);
    main.arg("--validation");
    collect(run(main));

    // A Vulkan loader that cannot be loaded: LD_LIBRARY_PATH finds a file
    // named libvulkan.so.1 that is not a library.
    let fake = dir.join("fake-loader");
    std::fs::create_dir_all(&fake).expect("fake loader directory");
    std::fs::write(fake.join("libvulkan.so.1"), b"not a shared object\n").expect("fake loader");
    std::fs::write(fake.join("libvulkan.so"), b"not a shared object\n").expect("fake loader");
    let mut loader = command(&exe);
    loader
        .args(["--expect", "loader"])
        .env("LD_LIBRARY_PATH", &fake);
    collect(run(loader));

    // A loader with no driver: vkCreateInstance fails.
    let missing = dir.join("no-such-driver.json");
    let mut vulkan = command(&exe);
    vulkan
        .args(["--expect", "vulkan"])
        .env("VK_ICD_FILENAMES", &missing)
        .env("VK_DRIVER_FILES", &missing);
    collect(run(vulkan));

    // Model files, masks and batches (tests/c/model_test.c): the file
    // statuses, and the new calls' results against the old ones.
    let model = compile(
        &["tests/c/model_test.c"],
        &dir.join("model_test"),
        Link::Shared,
    );
    let files = dir.join("model-files");
    std::fs::create_dir_all(&files).expect("model file directory");
    let mut features = command(&model);
    features.arg(&files);
    let out = run(features);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("model_test: ok"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    collect(out);

    // Misuse (tests/c/misuse_test.c): stale handles whose memory a new
    // handle reuses, short buffers, the header's types.
    let misuse = compile(
        &["tests/c/misuse_test.c"],
        &dir.join("misuse_test"),
        Link::Shared,
    );
    let out = run(command(&misuse));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("misuse_test: ok"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    collect(out);

    // A program built against the first published header
    // (tests/c/v1/riskseg.h) with its struct layouts.
    let v1 = compile_with(
        &["tests/c/v1_test.c"],
        &dir.join("v1_test"),
        Link::Shared,
        "tests/c/v1",
    );
    let out = run(command(&v1));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("v1_test: ok"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    collect(out);

    // A panic inside a call: the guard every extern function runs in.
    let got = status::guard(|| panic!("deliberate test panic"));
    assert_eq!(got, riskseg_status::Panic);
    // SAFETY: riskseg_last_error returns a NUL-terminated string.
    let message = unsafe { std::ffi::CStr::from_ptr(riskseg_last_error()) };
    assert!(message.to_string_lossy().contains("deliberate test panic"));
    produced.insert(got as i32);

    let all: BTreeSet<i32> = riskseg_status::all().iter().map(|&s| s as i32).collect();
    let missing: Vec<_> = all.difference(&produced).collect();
    assert!(
        missing.is_empty(),
        "status codes no test produced: {missing:?}"
    );
}

fn vulkan_headers() -> bool {
    Path::new("/usr/include/vulkan/vulkan.h").is_file()
        || std::env::var_os("RISKSEG_VULKAN_HEADERS_ELSEWHERE").is_some()
}

/// tests/c/embed_test.c: riskseg on the C program's own instance and
/// device, recording into its command buffer, matches the owned device.
#[test]
fn embedded_device_from_c() {
    assert!(
        vulkan_headers(),
        "the embedded-device C test needs <vulkan/vulkan.h> (Debian: apt-get install \
         libvulkan-dev)"
    );
    let dir = scratch("embed");
    let exe = compile(
        &["tests/c/embed_test.c"],
        &dir.join("embed_test"),
        Link::Shared,
    );
    let mut cmd = command(&exe);
    cmd.arg("--validation");
    let out = run(cmd);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("embed_test: ok"), "{stdout}");
    assert!(stdout.contains("8 frames compared"), "{stdout}");
}

/// The header compiles on its own as C99, and with vulkan.h before or
/// after it (its Vulkan types are vulkan.h's); and as C++ where a C++
/// compiler is installed.
#[test]
fn header_compiles_alone_and_with_vulkan() {
    let dir = scratch("header");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let mut variants: Vec<(&str, &str, String)> = vec![(
        "c99",
        "-std=c99",
        "#include \"riskseg.h\"\nint main(void) { return riskseg_stream_destroy(0); }\n".into(),
    )];
    if vulkan_headers() {
        let body = "int main(void) {\n\
                    VkBuffer vb = VK_NULL_HANDLE; riskseg_vk_buffer rb = vb; vb = rb;\n\
                    VkInstance vi = VK_NULL_HANDLE; riskseg_vk_instance ri = vi; vi = ri;\n\
                    VkCommandBuffer vc = VK_NULL_HANDLE; riskseg_vk_command_buffer rc = vc;\n\
                    PFN_vkGetInstanceProcAddr vp = 0; riskseg_pfn_get_instance_proc_addr rp = vp;\n\
                    (void)rc; (void)rp; (void)vi; (void)vb; return 0; }\n";
        variants.push((
            "vulkan-first",
            "-std=c11",
            format!("#include <vulkan/vulkan.h>\n#include \"riskseg.h\"\n{body}"),
        ));
        variants.push((
            "vulkan-after",
            "-std=c11",
            format!("#include \"riskseg.h\"\n#include <vulkan/vulkan.h>\n{body}"),
        ));
    }
    for (name, std, text) in variants {
        let src = dir.join(format!("{name}.c"));
        std::fs::write(&src, text).expect("write source");
        let out = Command::new(&cc)
            .args([
                std,
                "-pedantic",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-fsyntax-only",
            ])
            .arg("-I")
            .arg(root().join("include"))
            .arg(&src)
            .output()
            .expect("run the C compiler");
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".into());
    let src = dir.join("header.cpp");
    std::fs::write(
        &src,
        "#include \"riskseg.h\"\nint main() { return riskseg_stream_destroy(nullptr); }\n",
    )
    .expect("write source");
    match Command::new(&cxx)
        .args(["-std=c++11", "-Wall", "-Wextra", "-Werror", "-fsyntax-only"])
        .arg("-I")
        .arg(root().join("include"))
        .arg(&src)
        .output()
    {
        Ok(out) => assert!(
            out.status.success(),
            "C++: {}",
            String::from_utf8_lossy(&out.stderr)
        ),
        Err(e) => eprintln!("no C++ compiler `{cxx}` ({e}); C++ check skipped"),
    }
}

/// valgrind with riskseg's suppressions (tests/c/valgrind.supp: driver and
/// ld.so reports only); fails on any error and on definite or possible
/// leaks.
fn valgrind(name: &str, exe: &Path, args: &[&str]) -> Option<Output> {
    if std::env::var("RISKSEG_SKIP_VALGRIND").is_ok_and(|v| v == "1") {
        eprintln!("RISKSEG_SKIP_VALGRIND=1: {name} not run under valgrind");
        return None;
    }
    let probe = Command::new("valgrind").arg("--version").output();
    assert!(
        probe.is_ok_and(|o| o.status.success()),
        "valgrind is not installed (Debian: apt-get install valgrind; or set \
         RISKSEG_SKIP_VALGRIND=1)"
    );
    let mut cmd = command(Path::new("valgrind"));
    cmd.args([
        "--error-exitcode=99",
        "--leak-check=full",
        "--errors-for-leak-kinds=definite,possible",
        "--show-leak-kinds=definite,possible",
        "--num-callers=40",
    ])
    .arg(format!(
        "--suppressions={}",
        root().join("tests/c/valgrind.supp").display()
    ))
    .arg(exe)
    .args(args);
    Some(run(cmd))
}

#[test]
fn valgrind_detect_example() {
    let dir = scratch("valgrind-detect");
    let exe = compile(&["examples/c/detect.c"], &dir.join("detect"), Link::Shared);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).expect("output directory");
    let frames = root().join("examples/c/frames.ppm");
    let args = [
        "--format",
        "rgba",
        "--bootstrap",
        "6",
        frames.to_str().expect("UTF-8 path"),
        out.to_str().expect("UTF-8 path"),
    ];
    valgrind("detect", &exe, &args);
}

#[test]
fn valgrind_status_test() {
    let dir = scratch("valgrind-status");
    let exe = compile(
        &["tests/c/status_test.c"],
        &dir.join("status_test"),
        Link::Shared,
    );
    // No address-space limit under valgrind, which manages memory itself.
    valgrind("status_test", &exe, &["--no-oom"]);
}

#[test]
fn valgrind_embed_test() {
    if !vulkan_headers() {
        panic!("the embedded-device C test needs <vulkan/vulkan.h> (Debian: libvulkan-dev)");
    }
    let dir = scratch("valgrind-embed");
    let exe = compile(
        &["tests/c/embed_test.c"],
        &dir.join("embed_test"),
        Link::Shared,
    );
    valgrind("embed_test", &exe, &[]);
}

#[test]
fn valgrind_model_test() {
    let dir = scratch("valgrind-model");
    let exe = compile(
        &["tests/c/model_test.c"],
        &dir.join("model_test"),
        Link::Shared,
    );
    let files = dir.join("model-files");
    std::fs::create_dir_all(&files).expect("model file directory");
    let files = files.to_string_lossy().into_owned();
    valgrind("model_test", &exe, &[&files]);
}

#[test]
fn valgrind_misuse_test() {
    let dir = scratch("valgrind-misuse");
    let exe = compile(
        &["tests/c/misuse_test.c"],
        &dir.join("misuse_test"),
        Link::Shared,
    );
    valgrind("misuse_test", &exe, &["--quick"]);
}

#[test]
fn valgrind_v1_test() {
    let dir = scratch("valgrind-v1");
    let exe = compile_with(
        &["tests/c/v1_test.c"],
        &dir.join("v1_test"),
        Link::Shared,
        "tests/c/v1",
    );
    valgrind("v1_test", &exe, &[]);
}

/// riskseg_params carries every field of Params both ways.
#[test]
fn params_round_trip() {
    use riskseg::capi::{riskseg_params, riskseg_params_default};
    use riskseg::{Criterion, Learning, NewWeight};
    let mut c = std::mem::MaybeUninit::<riskseg_params>::uninit();
    // SAFETY: a writable riskseg_params.
    let status = unsafe { riskseg_params_default(c.as_mut_ptr()) };
    assert_eq!(status, riskseg_status::Ok);
    // SAFETY: riskseg_params_default filled it.
    let c = unsafe { c.assume_init() };
    assert_eq!(c.to_params().expect("defaults"), Params::default());

    // Fields the library adds later keep their defaults here, so that this
    // file still compiles; riskseg_params must then grow (a new version).
    #[allow(clippy::needless_update)]
    let odd = Params {
        k: 7,
        beta: 0.25,
        theta_act: 0.5,
        w_init: 0.3,
        k_max: 5,
        w_stat: 0.7,
        w_spat: 0.9,
        theta_edge: 0.2,
        t0: 0.6,
        sigma: 9.0,
        novelty: 0.05,
        theta_replace: 0.6,
        bootstrap_frames: 4,
        bootstrap_weight: 0.5,
        criterion: Criterion::PaperEq3,
        learning: Learning::Traditional,
        new_weight: NewWeight::Posterior,
        ..Params::default()
    };
    let back = riskseg_params::from_params(&odd)
        .to_params()
        .expect("valid");
    assert_eq!(back, odd);
}

/// The complete example of docs/c-api.md compiles and runs.
#[test]
fn docs_example_runs() {
    let doc = std::fs::read_to_string(root().join("docs/c-api.md")).expect("docs/c-api.md");
    let section = doc
        .split("## A complete example")
        .nth(1)
        .expect("docs/c-api.md has a complete example");
    let code = section
        .split("```c\n")
        .nth(1)
        .and_then(|s| s.split("\n```").next())
        .expect("a ```c block");
    let dir = scratch("docs-example");
    let src = dir.join("example.c");
    std::fs::write(&src, code).expect("write example");
    let libs = libs();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let exe = dir.join("example");
    let out = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror"])
        .arg("-I")
        .arg(root().join("include"))
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .arg(format!("-L{}", libs.dir.display()))
        .arg("-lriskseg")
        .arg(format!("-Wl,-rpath,{}", libs.dir.display()))
        .output()
        .expect("run the C compiler");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&run(command(&exe)).stdout).into_owned();
    assert!(stdout.contains("frame 29:"), "{stdout}");
}

/// The defined global symbols of an object, archive or (with `-D`) shared
/// library, as `nm` lists them.
fn defined_globals(path: &Path, dynamic: bool) -> BTreeSet<String> {
    let mut cmd = Command::new("nm");
    if dynamic {
        cmd.arg("-D");
    }
    cmd.args(["-g", "--defined-only"]).arg(path);
    let out = run(cmd);
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (f.len() == 3).then(|| f[2].to_owned())
        })
        .collect()
}

/// `pkg-config ARGS riskseg` with the installed tree's .pc, split as a
/// shell would split it (the output has no quoting).
fn pkg_config(pc_dir: &Path, args: &[&str]) -> Vec<String> {
    let mut cmd = Command::new("pkg-config");
    cmd.env("PKG_CONFIG_PATH", pc_dir)
        .env_remove("PKG_CONFIG_LIBDIR")
        .args(args)
        .arg("riskseg");
    let out = run(cmd);
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(str::to_owned)
        .collect()
}

/// scripts/install.sh lays out PREFIX as C users expect it (header, the
/// versioned shared library with its SONAME links, a static library with
/// only riskseg_* global, riskseg.pc), and detect.c builds against the
/// installed tree through pkg-config, shared and static, and runs.
#[test]
fn install_and_pkg_config() {
    let probe = Command::new("pkg-config").arg("--version").output();
    assert!(
        probe.is_ok_and(|o| o.status.success()),
        "pkg-config is not installed (Debian: apt-get install pkg-config; scripts/setup.sh)"
    );
    let libs = libs();
    let dir = scratch("install");
    let prefix = dir.join("prefix");
    let mut install = Command::new("bash");
    install
        .arg(root().join("scripts/install.sh"))
        .arg(&prefix)
        .env("RISKSEG_PREBUILT", &libs.dir);
    run(install);

    // The layout.
    let version = env!("CARGO_PKG_VERSION");
    let lib = prefix.join("lib");
    let header = std::fs::read(prefix.join("include/riskseg.h")).expect("installed header");
    assert!(header == std::fs::read(root().join("include/riskseg.h")).expect("header"));
    let real = format!("libriskseg.so.{version}");
    assert!(lib.join(&real).is_file(), "no lib/{real}");
    let link = |name: &str| std::fs::read_link(lib.join(name)).expect(name);
    assert_eq!(link("libriskseg.so.0"), Path::new(&real));
    assert_eq!(link("libriskseg.so"), Path::new("libriskseg.so.0"));
    let objdump = run({
        let mut c = Command::new("objdump");
        c.arg("-p").arg(lib.join(&real));
        c
    });
    assert!(
        String::from_utf8_lossy(&objdump.stdout)
            .lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["SONAME", "libriskseg.so.0"]),
        "the shared library's SONAME is not libriskseg.so.0"
    );
    let pc = lib.join("pkgconfig");
    assert!(pc.join("riskseg.pc").is_file());
    assert_eq!(pkg_config(&pc, &["--modversion"]), [version]);

    // The static library defines no global symbol but riskseg_*, and the
    // same ones the shared library exports; cargo's has thousands.
    let installed = defined_globals(&lib.join("libriskseg.a"), false);
    let foreign: Vec<_> = installed
        .iter()
        .filter(|s| !s.starts_with("riskseg_"))
        .collect();
    assert!(
        foreign.is_empty(),
        "installed libriskseg.a defines {} global symbols besides riskseg_*, e.g. {:?}",
        foreign.len(),
        &foreign[..foreign.len().min(5)]
    );
    let exported = defined_globals(&lib.join(&real), true);
    assert_eq!(installed, exported);
    assert!(installed.contains("riskseg_version"));
    assert!(defined_globals(&libs.static_lib, false).len() > installed.len() + 100);

    // detect.c through pkg-config, shared and static. For the static link,
    // a libdir holding only libriskseg.a (next to libriskseg.so the linker
    // takes the shared one): what `--static` adds must be all it needs.
    let only_static = dir.join("static-only");
    std::fs::create_dir_all(&only_static).expect("static-only directory");
    let _ = std::fs::remove_file(only_static.join("libriskseg.a"));
    std::os::unix::fs::symlink(lib.join("libriskseg.a"), only_static.join("libriskseg.a"))
        .expect("link libriskseg.a");
    let libdir_var = format!("--define-variable=libdir={}", only_static.display());
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let frames = root().join("examples/c/frames.ppm");
    let mut maps = Vec::new();
    for (name, flags) in [
        ("shared", pkg_config(&pc, &["--cflags", "--libs"])),
        (
            "static",
            pkg_config(&pc, &[&libdir_var, "--static", "--cflags", "--libs"]),
        ),
    ] {
        let exe = dir.join(format!("detect-{name}"));
        let mut build = Command::new(&cc);
        build
            .args(["-std=c11", "-Wall", "-Wextra", "-Werror"])
            .arg(root().join("examples/c/detect.c"))
            .arg("-o")
            .arg(&exe)
            .args(&flags);
        run(build);
        let ldd = run({
            let mut c = Command::new("ldd");
            c.arg(&exe);
            c
        });
        let needs_shared = String::from_utf8_lossy(&ldd.stdout).contains("libriskseg.so.0");
        assert_eq!(
            needs_shared,
            name == "shared",
            "{name}: ldd {:?}",
            ldd.stdout
        );
        let out = dir.join(format!("out-{name}"));
        std::fs::create_dir_all(&out).expect("output directory");
        let mut cmd = command(&exe);
        cmd.args(["--bootstrap", "6"]).arg(&frames).arg(&out);
        if name == "shared" {
            // Not a system directory: found as an installed library would
            // be after ldconfig.
            cmd.env("LD_LIBRARY_PATH", &lib);
        }
        let stdout = String::from_utf8_lossy(&run(cmd).stdout).into_owned();
        assert!(stdout.contains("16 frames written"), "{name}: {stdout}");
        maps.push(std::fs::read(out.join("prob_015.pgm")).expect("last map"));
    }
    assert!(maps[0] == maps[1], "shared and static builds differ");
}

/// RISKSEG_VERSION_MAJOR/MINOR/PATCH in the header are Cargo.toml's
/// version, and riskseg_version()'s.
#[test]
fn version_macros_match_the_library() {
    let dir = scratch("version");
    let src = dir.join("version.c");
    std::fs::write(
        &src,
        "#include <stdio.h>\n#include \"riskseg.h\"\n\
         int main(void) {\n\
         printf(\"%d.%d.%d %s\\n\", RISKSEG_VERSION_MAJOR, RISKSEG_VERSION_MINOR,\n\
         RISKSEG_VERSION_PATCH, riskseg_version());\n\
         return 0;\n}\n",
    )
    .expect("write source");
    let exe = dir.join("version");
    let libs = libs();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let mut build = Command::new(&cc);
    build
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror"])
        .arg("-I")
        .arg(root().join("include"))
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .arg(format!("-L{}", libs.dir.display()))
        .arg("-lriskseg")
        .arg(format!("-Wl,-rpath,{}", libs.dir.display()));
    run(build);
    let out = String::from_utf8_lossy(&run(command(&exe)).stdout).into_owned();
    let v = env!("CARGO_PKG_VERSION");
    assert_eq!(out.trim(), format!("{v} {v}"));
}

/// The fields of `riskseg_params` in the header: (C type, name, doc text).
fn header_params_fields() -> Vec<(String, String, String)> {
    let header = std::fs::read_to_string(root().join("include/riskseg.h")).expect("header");
    let body = header
        .split("typedef struct riskseg_params {")
        .nth(1)
        .and_then(|s| s.split("} riskseg_params;").next())
        .expect("riskseg_params in the header");
    let mut fields = Vec::new();
    let mut doc = String::new();
    for line in body.lines().map(str::trim) {
        if let Some(text) = line.strip_prefix("* ").or_else(|| line.strip_prefix("/**")) {
            doc.push_str(text);
            doc.push(' ');
        } else if let Some(decl) = line.strip_suffix(';') {
            let (ty, name) = decl.rsplit_once(' ').expect("a field");
            fields.push((ty.to_owned(), name.to_owned(), std::mem::take(&mut doc)));
        }
    }
    fields
}

/// Every numeric field of riskseg_params states both ends of its range in
/// the header, and they are the ends `riskseg_stream_create` checks: the
/// bound itself is accepted when inclusive and refused when exclusive, and
/// the nearest value past it is refused.
#[test]
fn header_params_ranges_are_the_checked_ones() {
    let mut checked = 0;
    for (ty, name, doc) in header_params_fields() {
        if name == "struct_size" || name == "version" || ty.starts_with("riskseg_") {
            continue;
        }
        let accepts = |value: &str| {
            let mut p = Params::default();
            p.set(&name, value)
                .unwrap_or_else(|e| panic!("{name}={value}: {e}"));
            p.validate().is_ok()
        };
        match ty.as_str() {
            "uint32_t" => {
                // "lo..=hi"
                let range = doc
                    .split_whitespace()
                    .find(|w| w.contains("..="))
                    .unwrap_or_else(|| panic!("{name}: no lo..=hi range in `{doc}`"));
                let range = range.trim_end_matches([',', '.', ')']);
                let (lo, hi) = range.split_once("..=").expect("lo..=hi");
                let (lo, hi): (u32, u32) = (lo.parse().expect("lo"), hi.parse().expect("hi"));
                assert!(accepts(&lo.to_string()), "{name}: {lo} refused");
                assert!(accepts(&hi.to_string()), "{name}: {hi} refused");
                if lo > 0 {
                    assert!(
                        !accepts(&(lo - 1).to_string()),
                        "{name}: {} accepted",
                        lo - 1
                    );
                }
                if hi < u32::MAX {
                    assert!(
                        !accepts(&(hi + 1).to_string()),
                        "{name}: {} accepted",
                        hi + 1
                    );
                }
            }
            "float" => {
                // The first "[lo, hi]", "(lo, hi]", ... with two numbers.
                let parse = |s: &str| s.trim().replace('−', "-").parse::<f32>().ok();
                let (open_lo, lo, hi, open_hi) = doc
                    .match_indices(['[', '('])
                    .find_map(|(start, open)| {
                        let end = start + doc[start..].find([']', ')'])?;
                        let (lo, hi) = doc[start + 1..end].split_once(',')?;
                        Some((open == "(", parse(lo)?, parse(hi)?, &doc[end..=end] == ")"))
                    })
                    .unwrap_or_else(|| panic!("{name}: no interval in `{doc}`"));
                let next_up = |v: f32| {
                    if v == 0.0 {
                        f32::from_bits(1)
                    } else if v > 0.0 {
                        f32::from_bits(v.to_bits() + 1)
                    } else {
                        f32::from_bits(v.to_bits() - 1)
                    }
                };
                let next_down = |v: f32| -next_up(-v);
                assert_eq!(accepts(&lo.to_string()), !open_lo, "{name}: at {lo}");
                assert_eq!(accepts(&hi.to_string()), !open_hi, "{name}: at {hi}");
                assert!(!accepts(&next_down(lo).to_string()), "{name}: below {lo}");
                assert!(!accepts(&next_up(hi).to_string()), "{name}: above {hi}");
            }
            other => panic!("{name}: unexpected type {other}"),
        }
        checked += 1;
    }
    assert_eq!(checked, 16, "numeric fields of riskseg_params");
}

/// The frame-info snippet of docs/c-api.md ("Known pixels") compiles as
/// strictly as the tests' own C code.
#[test]
fn docs_frame_info_snippet_compiles() {
    let doc = std::fs::read_to_string(root().join("docs/c-api.md")).expect("docs/c-api.md");
    let section = doc
        .split("## Known pixels and capture timestamps")
        .nth(1)
        .expect("docs/c-api.md has the known-pixels section");
    let code = section
        .split("```c\n")
        .nth(1)
        .and_then(|s| s.split("\n```").next())
        .expect("a ```c block");
    assert!(code.contains("riskseg_frame_info info"), "{code}");
    let dir = scratch("docs-snippet");
    let src = dir.join("snippet.c");
    std::fs::write(
        &src,
        format!(
            "#include <stdint.h>\n#include \"riskseg.h\"\n\
             void snippet(riskseg_stream *stream, const void *pixels, size_t pixels_bytes,\n\
             size_t stride, const uint8_t *robot_mask, uint64_t capture_ns, float *out,\n\
             uint32_t width, uint32_t height);\n\
             void snippet(riskseg_stream *stream, const void *pixels, size_t pixels_bytes,\n\
             size_t stride, const uint8_t *robot_mask, uint64_t capture_ns, float *out,\n\
             uint32_t width, uint32_t height) {{\n{code}\n}}\n"
        ),
    )
    .expect("write snippet");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-fsyntax-only"])
        .arg("-I")
        .arg(root().join("include"))
        .arg(&src)
        .output()
        .expect("run the C compiler");
    assert!(
        out.status.success(),
        "{}\n{code}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The hand-written function-pointer typedefs are inside `extern "C"`, so
/// in C++ they are function types of C language linkage like vulkan.h's.
#[test]
fn header_function_pointer_typedefs_have_c_linkage() {
    let header = std::fs::read_to_string(root().join("include/riskseg.h")).expect("header");
    for name in [
        "riskseg_vk_void_function)",
        "riskseg_pfn_get_instance_proc_addr)",
    ] {
        let at = header
            .find(name)
            .unwrap_or_else(|| panic!("{name} not in the header"));
        let before = &header[..at];
        let open = before.rfind("extern \"C\" {");
        let close = before.rfind('}');
        assert!(
            open.is_some_and(|o| close.map_or(true, |c| c < o)),
            "{name} is declared outside extern \"C\""
        );
    }
}
