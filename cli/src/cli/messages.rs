//! The library's errors in the command's terms: what is wrong, said of the
//! user's input, and what to do about it; without Vulkan limit names, Rust
//! type names or doubled words.

use riskseg::model_file::ModelFileError;
use riskseg::Error;

use super::devices::human_bytes;

/// The last number in `text`.
fn last_number(text: &str) -> Option<u64> {
    let b = text.as_bytes();
    let end = b.iter().rposition(u8::is_ascii_digit)? + 1;
    let start = b[..end]
        .iter()
        .rposition(|c| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    text[start..end].parse().ok()
}

/// Why the device refuses frames of `width × height` with `k` prototypes
/// a pixel, from `Error::InvalidFrameSize`'s reason, in words.
pub fn frame_size_reason(width: u32, height: u32, k: u32, reason: &str) -> String {
    let npix = u64::from(width) * u64::from(height);
    let k64 = u64::from(k.max(1));
    let fewer = |most: u64| {
        format!(
            "at k={k} it takes frames of at most {most} pixels (about {side}x{side}): use \
             smaller frames, or fewer prototypes a pixel (--set k=N)",
            side = (most as f64).sqrt().floor() as u64
        )
    };
    if reason.contains("maxStorageBufferRange") {
        let range = last_number(reason).unwrap_or(0);
        format!(
            "its model needs {} in one buffer ({k} prototype weights of 4 bytes a pixel), over \
             the {} this device allows; {}",
            human_bytes(4 * k64 * npix),
            human_bytes(range),
            fewer(range / (4 * k64))
        )
    } else if reason.contains("maxTexelBufferElements") {
        let texels = last_number(reason).unwrap_or(0);
        format!(
            "the model's {k} prototypes a pixel need {} texels, over the {texels} this device \
             allows; {}",
            k64 * npix,
            fewer(texels / k64)
        )
    } else if reason.contains("2^31") {
        format!(
            "{npix} pixels, over the {} riskseg handles",
            riskseg::model_file::MAX_PIXELS
        )
    } else if reason.contains("at least 1") {
        "a frame needs at least one pixel".to_string()
    } else if reason.contains("dispatch") {
        "more pixels than this device's compute dispatches cover; use smaller frames".to_string()
    } else {
        reason.to_string()
    }
}

/// A frame size the device refuses: `frame size WxH is too large for this
/// device (NAME): why`.
pub fn frame_too_large(width: u32, height: u32, k: u32, device: &str, reason: &str) -> String {
    format!(
        "frame size {width}x{height} is too large for this device ({device}): {}",
        frame_size_reason(width, height, k, reason)
    )
}

/// An engine error in words. Frame-size errors are worded by the caller,
/// which knows the input ([`frame_too_large`]).
pub fn engine_error(e: &Error) -> String {
    match e {
        Error::Loader(why) => format!(
            "cannot load the Vulkan loader ({why}); install it and a driver (on Debian: \
             libvulkan1 and mesa-vulkan-drivers)"
        ),
        Error::NoDevice(why) => format!("no usable Vulkan device: {why}"),
        Error::MissingFeature { device, feature } => format!(
            "device `{device}` cannot run riskseg: it lacks {feature}; `riskseg devices` lists \
             the others (choose one with --device)"
        ),
        Error::Vulkan { call, result } => format!(
            "the Vulkan device failed ({call} returned {result}); if it happens again, try \
             another device or driver"
        ),
        Error::Allocation { what, source } => format!(
            "not enough device memory (for {what}: {source}); use smaller frames or fewer \
             prototypes a pixel (--set k=N)"
        ),
        Error::InvalidFrameSize {
            width,
            height,
            reason,
        } => format!(
            "frame size {width}x{height} is refused: {}",
            frame_size_reason(*width, *height, 0, reason)
        ),
        other => other.to_string(),
    }
}

/// A model file error in words (for `--load-model FILE: ...` and
/// `--save-model FILE: ...`; the caller names the file).
pub fn model_file_error(e: &ModelFileError) -> String {
    match e {
        ModelFileError::Io { op, source, .. } => {
            let what = match *op {
                "open" | "read" => "cannot read it",
                "create" => "cannot create its temporary file",
                "rename" => "cannot put it in place",
                _ => "cannot write it",
            };
            format!("{what}: {source}")
        }
        ModelFileError::Truncated { expected, got } => format!(
            "truncated model file: it has {got} bytes, its header says {expected}; it was cut \
             short (an interrupted copy?): use a whole copy, or start without --load-model"
        ),
        ModelFileError::BadMagic { .. } => {
            "not a riskseg model file (it does not start with RISKSEGM)".to_string()
        }
        ModelFileError::UnsupportedVersion { found, supported } => {
            format!("model file format version {found}; this riskseg reads version {supported}")
        }
        ModelFileError::Checksum { region, .. } => {
            let part = if *region == "header" {
                "header"
            } else {
                "contents"
            };
            format!(
                "damaged model file: the checksum of its {part} does not match (its bytes \
                 changed after it was saved); use an intact copy, or start without --load-model"
            )
        }
        ModelFileError::SizeMismatch {
            file_width,
            file_height,
            file_k,
            width,
            height,
            k,
        } => format!(
            "the model is for {file_width}x{file_height} frames with k={file_k}, these frames \
             are {width}x{height} with k={k}"
        ),
        ModelFileError::ParamsMismatch { differences } => format!(
            "the run's parameters differ from the model's ({}); drop the --set or --config \
             values that change them, or start a new model without --load-model",
            differences.join(", ")
        ),
        ModelFileError::Corrupt(why) => format!("corrupt model file: {why}"),
        ModelFileError::Inconsistent(why) => format!("inconsistent model: {why}"),
        ModelFileError::Engine(e) => engine_error(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn size_reasons_in_words() {
        let r = frame_size_reason(
            20000,
            20000,
            10,
            "the 10 prototype weights take 16000000000 bytes, over the device's \
             maxStorageBufferRange of 2147483648",
        );
        assert!(!r.contains("maxStorageBufferRange"), "{r}");
        assert!(r.contains("53687091 pixels"), "{r}");
        assert!(r.contains("--set k="), "{r}");
        assert_eq!(last_number("of 12 and 345"), Some(345));
    }

    #[test]
    fn checksum_has_no_doubled_word() {
        let m = model_file_error(&ModelFileError::Checksum {
            region: "file",
            stored: 1,
            computed: 2,
        });
        assert!(!m.contains("file file"), "{m}");
        assert!(m.contains("checksum"), "{m}");
    }
}
