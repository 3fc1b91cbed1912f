//! `riskseg devices`: the Vulkan devices and which one `run` picks.

use riskseg::{DeviceInfo, Engine};
use serde_json::json;

use super::CliResult;

/// Bytes in binary units.
pub fn human_bytes(b: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// A device as JSON.
pub fn device_json(d: &DeviceInfo) -> serde_json::Value {
    json!({
        "index": d.index,
        "name": d.name,
        "type": d.device_type,
        "driver": d.driver,
        "api_version": d.api_version,
        "subgroup_size": d.subgroup_size,
        "subgroup_ops": d.subgroup_ops,
        "heaps": d.heaps.iter().map(|&(size, local)| json!({"bytes": size, "device_local": local})).collect::<Vec<_>>(),
        "usable": d.usable.is_ok(),
        "unusable_reason": d.usable.as_ref().err(),
    })
}

/// The text listing of the devices.
pub fn describe(devices: &[DeviceInfo], picked: Option<usize>) -> String {
    let mut s = String::new();
    if devices.is_empty() {
        s.push_str("no Vulkan devices found (install a Vulkan driver, e.g. mesa-vulkan-drivers)\n");
        return s;
    }
    for d in devices {
        let mark = if picked == Some(d.index) {
            "  <- `riskseg run` uses this one"
        } else {
            ""
        };
        s += &format!("[{}] {}{mark}\n", d.index, d.name);
        s += &format!("    type:      {}\n", d.device_type);
        s += &format!("    driver:    {}\n", d.driver);
        s += &format!("    Vulkan:    {}\n", d.api_version);
        let ops = if d.subgroup_ops.is_empty() {
            "none".to_string()
        } else {
            d.subgroup_ops.join(", ")
        };
        s += &format!(
            "    subgroups: size {}; operations: {ops}\n",
            d.subgroup_size
        );
        for (i, &(size, local)) in d.heaps.iter().enumerate() {
            let kind = if local { "device-local" } else { "host" };
            s += &format!("    heap {i}:    {} {kind}\n", human_bytes(size));
        }
        match &d.usable {
            Ok(()) => s.push_str("    usable:    yes\n"),
            Err(why) => s += &format!("    usable:    no ({why})\n"),
        }
    }
    match picked {
        Some(i) => {
            s += &format!("`riskseg run` picks device {i} (choose another with --device N|NAME)\n")
        }
        None => s.push_str("no device is usable by riskseg\n"),
    }
    s
}

/// Runs `riskseg devices`.
pub fn cmd_devices(as_json: bool) -> CliResult<()> {
    let (devices, picked) = Engine::devices()?;
    if as_json {
        let v = json!({
            "devices": devices.iter().map(device_json).collect::<Vec<_>>(),
            "picked": picked,
        });
        let text = serde_json::to_string_pretty(&v).map_err(|e| super::CliError(e.to_string()))?;
        super::stdout::println(&text)
    } else {
        super::stdout::print(&describe(&devices, picked))
    }
}
