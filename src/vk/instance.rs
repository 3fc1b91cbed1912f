//! Instance creation, the Khronos validation layer and a debug-utils
//! messenger that records every error message so tests can fail on them.

use std::ffi::{c_void, CStr};
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::error::{Error, Result, VkCall};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Validation messages recorded by the debug messenger.
#[derive(Default)]
pub struct Messages {
    errors: Mutex<Vec<String>>,
}

impl Messages {
    /// Takes every recorded error message.
    pub fn drain(&self) -> Vec<String> {
        match self.errors.lock() {
            Ok(mut v) => std::mem::take(&mut *v),
            Err(p) => std::mem::take(&mut *p.into_inner()),
        }
    }

    fn push(&self, m: String) {
        match self.errors.lock() {
            Ok(mut v) => v.push(m),
            Err(p) => p.into_inner().push(m),
        }
    }
}

unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR)
        && !data.is_null()
        && !user.is_null()
    {
        // SAFETY: `user` is the `Messages` owned by `Instance`, which outlives
        // the messenger; `data` is valid for the duration of the callback.
        let (messages, data) = unsafe { (&*(user as *const Messages), &*data) };
        let text = if data.p_message.is_null() {
            String::from("(no message)")
        } else {
            // SAFETY: the layer passes a NUL-terminated string.
            unsafe { CStr::from_ptr(data.p_message) }
                .to_string_lossy()
                .into_owned()
        };
        messages.push(text);
    }
    vk::FALSE
}

/// What to enable on the instance.
#[derive(Clone, Copy, Debug, Default)]
pub struct InstanceConfig {
    /// Enable VK_LAYER_KHRONOS_validation and the error-recording messenger.
    pub validation: bool,
    /// With validation: also enable synchronization validation.
    pub sync_validation: bool,
}

/// The Vulkan entry, instance and (with validation) the debug messenger.
pub struct Instance {
    /// Keeps the loader loaded for as long as the instance lives.
    _entry: ash::Entry,
    pub instance: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    pub messages: Arc<Messages>,
    /// False for a caller's instance, which riskseg never destroys.
    owned: bool,
}

impl Instance {
    pub fn new(config: InstanceConfig) -> Result<Self> {
        // SAFETY: loading libvulkan runs its initializers; nothing else is live.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;
        // SAFETY: plain global query.
        let loader_version = unsafe { entry.try_enumerate_instance_version() }
            .vk("vkEnumerateInstanceVersion")?
            .unwrap_or(vk::API_VERSION_1_0);
        if loader_version < vk::API_VERSION_1_2 {
            return Err(Error::NoDevice(format!(
                "the Vulkan loader offers only {}.{}; riskseg needs 1.2",
                vk::api_version_major(loader_version),
                vk::api_version_minor(loader_version)
            )));
        }
        let api_version = loader_version.min(vk::API_VERSION_1_3);

        let mut layers = Vec::new();
        let mut extensions = Vec::new();
        if config.validation {
            // SAFETY: plain global query.
            let available = unsafe { entry.enumerate_instance_layer_properties() }
                .vk("vkEnumerateInstanceLayerProperties")?;
            let found = available
                .iter()
                .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER));
            if !found {
                return Err(Error::Loader(
                    "validation was requested but VK_LAYER_KHRONOS_validation is not installed \
                     (Debian: vulkan-validationlayers)"
                        .into(),
                ));
            }
            layers.push(VALIDATION_LAYER.as_ptr());
            extensions.push(ash::ext::debug_utils::NAME.as_ptr());
            extensions.push(ash::ext::validation_features::NAME.as_ptr());
        }

        let app = vk::ApplicationInfo::default()
            .application_name(c"riskseg")
            .engine_name(c"riskseg")
            .api_version(api_version);
        let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
        let messages = Arc::new(Messages::default());
        let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                    | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(on_message))
            .user_data(Arc::as_ptr(&messages) as *mut c_void);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        if config.validation {
            // Chained so that instance creation and destruction are covered too.
            info = info.push_next(&mut messenger_info);
            if config.sync_validation {
                info = info.push_next(&mut features);
            }
        }
        // SAFETY: every pointer in `info` outlives the call.
        let instance = unsafe { entry.create_instance(&info, None) }.vk("vkCreateInstance")?;

        let debug = if config.validation {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &instance);
            // SAFETY: valid instance; `messages` outlives the messenger.
            match unsafe { loader.create_debug_utils_messenger(&messenger_info, None) } {
                Ok(m) => Some((loader, m)),
                Err(e) => {
                    // SAFETY: nothing else was created from the instance.
                    unsafe { instance.destroy_instance(None) };
                    return Err(Error::Vulkan {
                        call: "vkCreateDebugUtilsMessengerEXT",
                        result: e,
                    });
                }
            }
        } else {
            None
        };
        Ok(Instance {
            _entry: entry,
            instance,
            debug,
            messages,
            owned: true,
        })
    }

    /// Wraps a caller's instance, loading its functions through the
    /// caller's `vkGetInstanceProcAddr`; riskseg will not destroy it.
    ///
    /// # Safety
    /// `get_instance_proc_addr` and `instance` must be valid and outlive
    /// the returned value.
    pub unsafe fn external(
        get_instance_proc_addr: vk::PFN_vkGetInstanceProcAddr,
        instance: vk::Instance,
    ) -> Result<Self> {
        let static_fn = ash::StaticFn {
            get_instance_proc_addr,
        };
        // SAFETY: forwarded from the caller.
        let entry = unsafe { ash::Entry::from_static_fn(static_fn) };
        // SAFETY: as above.
        let instance = unsafe { ash::Instance::load(entry.static_fn(), instance) };
        Ok(Instance {
            _entry: entry,
            instance,
            debug: None,
            messages: Arc::new(Messages::default()),
            owned: false,
        })
    }

    /// Sends an error-severity message through the debug-utils messenger,
    /// as a layer would (the test harness's canary). No-op without
    /// validation.
    pub fn submit_error_message(&self, text: &CStr) {
        if let Some((loader, _)) = &self.debug {
            let data = vk::DebugUtilsMessengerCallbackDataEXT::default().message(text);
            // SAFETY: valid instance and callback data.
            unsafe {
                loader.submit_debug_utils_message(
                    vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
                    vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION,
                    &data,
                )
            };
        }
    }

    /// Whether validation (and so message recording) is on.
    pub fn validation(&self) -> bool {
        self.debug.is_some()
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: the device and everything made from it is gone (Context's
        // drop order); the messenger goes before the instance.
        unsafe {
            if let Some((loader, m)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(m, None);
            }
            if self.owned {
                self.instance.destroy_instance(None);
            }
        }
    }
}
