/*
 * Embedding riskseg on the caller's Vulkan device, from C.
 *
 * The program loads the Vulkan loader itself, creates its own instance and
 * device (Vulkan 1.3 with storageBuffer8BitAccess and synchronization2),
 * hands them to riskseg_engine_create_external, and records riskseg's work
 * into its own command buffer, two frames at a time, reading from and
 * writing to its own VkBuffers with the barriers the header's contract asks
 * for. Every frame must match what riskseg computes on its own device
 * (riskseg_engine_create) within 1e-5, as must a stream of the external
 * engine that submits by itself (riskseg_stream_process).
 *
 *   embed_test [--validation]
 *
 * With --validation the program enables the Khronos validation layer with
 * synchronization validation on its own instance and fails on any error
 * message, riskseg's commands included.
 */

#define VK_NO_PROTOTYPES
#include <vulkan/vulkan.h>

#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "riskseg.h"

/* riskseg_external_device as first published (commit 0ddfc0d), without
 * enabled_features: a program built then passes this size. */
struct external_device_v1 {
    uint32_t struct_size;
    uint32_t version;
    riskseg_pfn_get_instance_proc_addr get_instance_proc_addr;
    riskseg_vk_instance instance;
    riskseg_vk_physical_device physical_device;
    riskseg_vk_device device;
    uint32_t queue_family;
    riskseg_vk_queue queue;
};

/* The header's Vulkan types are vulkan.h's: these convert without casts. */
_Static_assert(sizeof(riskseg_vk_buffer) == sizeof(VkBuffer), "VkBuffer size");
_Static_assert(sizeof(riskseg_vk_instance) == sizeof(VkInstance), "VkInstance size");

enum { W = 40, H = 24, FRAMES = 8, PAIR = 2 };
static const VkDeviceSize FRAME_BYTES = (VkDeviceSize)W * H * 4;

static int failures;
static unsigned validation_errors;

#define FAIL(...)                                                                     \
    do {                                                                              \
        fprintf(stderr, "embed_test.c:%d: ", __LINE__);                               \
        fprintf(stderr, __VA_ARGS__);                                                 \
        fprintf(stderr, "\n");                                                        \
        failures++;                                                                   \
    } while (0)

#define VK(call)                                                                      \
    do {                                                                              \
        VkResult vk_result_ = (call);                                                 \
        if (vk_result_ != VK_SUCCESS) {                                               \
            FAIL("%s: VkResult %d", #call, (int)vk_result_);                          \
            goto done;                                                                \
        }                                                                             \
    } while (0)

#define EXPECT_RS(call, want, needle)                                                 \
    do {                                                                              \
        riskseg_status rs_status_ = (call);                                           \
        if (rs_status_ != (want))                                                     \
            FAIL("%s: got %s, want %s: %s", #call, riskseg_status_str(rs_status_),    \
                 riskseg_status_str(want), riskseg_last_error());                     \
        else if (strstr(riskseg_last_error(), (needle)) == NULL)                      \
            FAIL("%s: message without \"%s\": %s", #call, (needle),                   \
                 riskseg_last_error());                                               \
    } while (0)

#define RS(call)                                                                      \
    do {                                                                              \
        riskseg_status rs_status_ = (call);                                           \
        if (rs_status_ != RISKSEG_STATUS_OK) {                                        \
            FAIL("%s: %s: %s", #call, riskseg_status_str(rs_status_),                 \
                 riskseg_last_error());                                               \
            goto done;                                                                \
        }                                                                             \
    } while (0)

/* Entry points, loaded through vkGetInstanceProcAddr / vkGetDeviceProcAddr. */
static PFN_vkGetInstanceProcAddr vkGetInstanceProcAddr;
#define ENTRY(name) static PFN_##name name
ENTRY(vkCreateInstance);
ENTRY(vkEnumerateInstanceLayerProperties);
ENTRY(vkDestroyInstance);
ENTRY(vkEnumeratePhysicalDevices);
ENTRY(vkGetPhysicalDeviceProperties);
ENTRY(vkGetPhysicalDeviceQueueFamilyProperties);
ENTRY(vkGetPhysicalDeviceMemoryProperties);
ENTRY(vkCreateDevice);
ENTRY(vkGetDeviceProcAddr);
ENTRY(vkCreateDebugUtilsMessengerEXT);
ENTRY(vkDestroyDebugUtilsMessengerEXT);
ENTRY(vkDestroyDevice);
ENTRY(vkGetDeviceQueue);
ENTRY(vkCreateBuffer);
ENTRY(vkDestroyBuffer);
ENTRY(vkGetBufferMemoryRequirements);
ENTRY(vkAllocateMemory);
ENTRY(vkFreeMemory);
ENTRY(vkBindBufferMemory);
ENTRY(vkMapMemory);
ENTRY(vkCreateCommandPool);
ENTRY(vkDestroyCommandPool);
ENTRY(vkResetCommandPool);
ENTRY(vkAllocateCommandBuffers);
ENTRY(vkBeginCommandBuffer);
ENTRY(vkEndCommandBuffer);
ENTRY(vkCmdPipelineBarrier2);
ENTRY(vkCmdFillBuffer);
ENTRY(vkQueueSubmit);
ENTRY(vkCreateFence);
ENTRY(vkDestroyFence);
ENTRY(vkWaitForFences);
ENTRY(vkResetFences);
ENTRY(vkDeviceWaitIdle);

#define LOAD_I(inst, name) (name = (PFN_##name)vkGetInstanceProcAddr((inst), #name))
#define LOAD_D(dev, name) (name = (PFN_##name)vkGetDeviceProcAddr((dev), #name))

static VKAPI_ATTR VkBool32 VKAPI_CALL on_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                 VkDebugUtilsMessageTypeFlagsEXT types,
                                                 const VkDebugUtilsMessengerCallbackDataEXT *data,
                                                 void *user) {
    (void)types;
    (void)user;
    if (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT) {
        validation_errors++;
        fprintf(stderr, "validation: %s\n", data && data->pMessage ? data->pMessage : "?");
    }
    return VK_FALSE;
}

/* Frame f as packed RGBA8 words (R in the low byte), which is both what
 * riskseg_stream_record reads and RGBA8 bytes on a little-endian host. */
static void make_frame(unsigned f, uint32_t *px) {
    for (unsigned y = 0; y < H; y++)
        for (unsigned x = 0; x < W; x++) {
            unsigned t = (x * 29u + y * 53u) % 19u;
            unsigned r = 40 + 3 * x + t, g = 70 + 5 * y + t, b = 110 + t + (f & 1);
            unsigned bx = 2 + 3 * f;
            if (f >= 4 && x >= bx && x < bx + 8 && y >= 6 && y < 14) {
                r = 245;
                g = 20;
                b = 180;
            }
            px[y * W + x] = r | g << 8 | b << 16 | 0xFFu << 24;
        }
}

static uint32_t find_memory(VkPhysicalDevice pd, uint32_t bits, VkMemoryPropertyFlags want) {
    VkPhysicalDeviceMemoryProperties mp;
    vkGetPhysicalDeviceMemoryProperties(pd, &mp);
    for (uint32_t i = 0; i < mp.memoryTypeCount; i++)
        if ((bits & (1u << i)) && (mp.memoryTypes[i].propertyFlags & want) == want) return i;
    return UINT32_MAX;
}

struct host_buffer {
    VkBuffer buffer;
    VkDeviceMemory memory;
    void *map;
};

static int make_buffer(VkPhysicalDevice pd, VkDevice dev, VkDeviceSize size,
                       VkBufferUsageFlags usage, struct host_buffer *b) {
    VkBufferCreateInfo bi = {.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
                             .size = size,
                             .usage = usage,
                             .sharingMode = VK_SHARING_MODE_EXCLUSIVE};
    if (vkCreateBuffer(dev, &bi, NULL, &b->buffer) != VK_SUCCESS) return -1;
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(dev, b->buffer, &req);
    uint32_t type = find_memory(
        pd, req.memoryTypeBits,
        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
    if (type == UINT32_MAX) return -1;
    VkMemoryAllocateInfo ai = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
                               .allocationSize = req.size,
                               .memoryTypeIndex = type};
    if (vkAllocateMemory(dev, &ai, NULL, &b->memory) != VK_SUCCESS) return -1;
    if (vkBindBufferMemory(dev, b->buffer, b->memory, 0) != VK_SUCCESS) return -1;
    return vkMapMemory(dev, b->memory, 0, VK_WHOLE_SIZE, 0, &b->map) == VK_SUCCESS ? 0 : -1;
}

static void barrier(VkCommandBuffer cb, VkPipelineStageFlags2 src_stage, VkAccessFlags2 src,
                    VkPipelineStageFlags2 dst_stage, VkAccessFlags2 dst) {
    VkMemoryBarrier2 mb = {.sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER_2,
                           .srcStageMask = src_stage,
                           .srcAccessMask = src,
                           .dstStageMask = dst_stage,
                           .dstAccessMask = dst};
    VkDependencyInfo di = {.sType = VK_STRUCTURE_TYPE_DEPENDENCY_INFO,
                           .memoryBarrierCount = 1,
                           .pMemoryBarriers = &mb};
    vkCmdPipelineBarrier2(cb, &di);
}

/* Largest |a - b|, and whether every value is a probability. */
static double compare(const float *a, const float *b, int *valid) {
    double worst = 0;
    *valid = 1;
    for (unsigned i = 0; i < W * H; i++) {
        if (!(a[i] >= 0.0f && a[i] <= 1.0f)) *valid = 0;
        double d = fabs((double)a[i] - (double)b[i]);
        if (!(d <= worst)) worst = d; /* NaN propagates */
    }
    return worst;
}

int main(int argc, char **argv) {
    int validation = argc > 1 && !strcmp(argv[1], "--validation");
    void *lib = NULL;
    VkInstance instance = VK_NULL_HANDLE;
    VkDebugUtilsMessengerEXT messenger = VK_NULL_HANDLE;
    VkDevice dev = VK_NULL_HANDLE;
    VkCommandPool pool = VK_NULL_HANDLE;
    VkFence fence = VK_NULL_HANDLE;
    struct host_buffer in = {0}, out = {0};
    riskseg_engine *ext_engine = NULL, *own_engine = NULL;
    riskseg_stream *recorded = NULL, *ext_owned = NULL, *own = NULL;
    static uint32_t frames[PAIR][W * H];
    static float expect[PAIR][W * H], got[W * H];
    double worst = 0;
    unsigned compared = 0;
    int detected = 0;

    lib = dlopen("libvulkan.so.1", RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        FAIL("cannot load libvulkan.so.1: %s", dlerror());
        return 1;
    }
    *(void **)&vkGetInstanceProcAddr = dlsym(lib, "vkGetInstanceProcAddr");
    if (vkGetInstanceProcAddr == NULL) {
        FAIL("libvulkan.so.1 has no vkGetInstanceProcAddr");
        goto done;
    }
    LOAD_I(VK_NULL_HANDLE, vkCreateInstance);
    LOAD_I(VK_NULL_HANDLE, vkEnumerateInstanceLayerProperties);

    /* --- the caller's instance, physical device and device --- */
    const char *layers[] = {"VK_LAYER_KHRONOS_validation"};
    const char *instance_exts[] = {VK_EXT_DEBUG_UTILS_EXTENSION_NAME};
    VkValidationFeatureEnableEXT enables[] = {
        VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT};
    VkValidationFeaturesEXT features = {.sType = VK_STRUCTURE_TYPE_VALIDATION_FEATURES_EXT,
                                        .enabledValidationFeatureCount = 1,
                                        .pEnabledValidationFeatures = enables};
    VkDebugUtilsMessengerCreateInfoEXT mi = {
        .sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
        .messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
        .messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
        .pfnUserCallback = on_message};
    VkApplicationInfo app = {.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
                             .pApplicationName = "riskseg embed_test",
                             .apiVersion = VK_API_VERSION_1_3};
    VkInstanceCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
                                .pApplicationInfo = &app};
    if (validation) {
        uint32_t n = 0;
        VK(vkEnumerateInstanceLayerProperties(&n, NULL));
        VkLayerProperties *props = calloc(n ? n : 1, sizeof *props);
        int found = 0;
        if (props && vkEnumerateInstanceLayerProperties(&n, props) == VK_SUCCESS)
            for (uint32_t i = 0; i < n; i++)
                if (!strcmp(props[i].layerName, layers[0])) found = 1;
        free(props);
        if (!found) {
            FAIL("--validation: VK_LAYER_KHRONOS_validation is not installed");
            goto done;
        }
        features.pNext = &mi;
        ici.pNext = &features;
        ici.enabledLayerCount = 1;
        ici.ppEnabledLayerNames = layers;
        ici.enabledExtensionCount = 1;
        ici.ppEnabledExtensionNames = instance_exts;
    }
    VK(vkCreateInstance(&ici, NULL, &instance));
    LOAD_I(instance, vkDestroyInstance);
    LOAD_I(instance, vkEnumeratePhysicalDevices);
    LOAD_I(instance, vkGetPhysicalDeviceProperties);
    LOAD_I(instance, vkGetPhysicalDeviceQueueFamilyProperties);
    LOAD_I(instance, vkGetPhysicalDeviceMemoryProperties);
    LOAD_I(instance, vkCreateDevice);
    LOAD_I(instance, vkGetDeviceProcAddr);
    if (validation) {
        LOAD_I(instance, vkCreateDebugUtilsMessengerEXT);
        LOAD_I(instance, vkDestroyDebugUtilsMessengerEXT);
        VK(vkCreateDebugUtilsMessengerEXT(instance, &mi, NULL, &messenger));
    }

    uint32_t count = 8;
    VkPhysicalDevice pds[8], pd = VK_NULL_HANDLE;
    VkResult r = vkEnumeratePhysicalDevices(instance, &count, pds);
    if (r != VK_SUCCESS && r != VK_INCOMPLETE) VK(r);
    uint32_t family = UINT32_MAX;
    for (uint32_t i = 0; i < count && pd == VK_NULL_HANDLE; i++) {
        VkPhysicalDeviceProperties p;
        vkGetPhysicalDeviceProperties(pds[i], &p);
        if (p.apiVersion < VK_API_VERSION_1_3) continue;
        uint32_t nq = 16;
        VkQueueFamilyProperties qf[16];
        vkGetPhysicalDeviceQueueFamilyProperties(pds[i], &nq, qf);
        for (uint32_t q = 0; q < nq; q++)
            if (qf[q].queueFlags & VK_QUEUE_COMPUTE_BIT) {
                pd = pds[i];
                family = q;
                printf("device: %s\n", p.deviceName);
                break;
            }
    }
    if (pd == VK_NULL_HANDLE) {
        FAIL("no Vulkan 1.3 device with a compute queue");
        goto done;
    }
    float priority = 1.0f;
    VkDeviceQueueCreateInfo qci = {.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
                                   .queueFamilyIndex = family,
                                   .queueCount = 1,
                                   .pQueuePriorities = &priority};
    VkPhysicalDeviceVulkan13Features f13 = {
        .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES,
        .synchronization2 = VK_TRUE};
    VkPhysicalDeviceVulkan12Features f12 = {
        .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES,
        .pNext = &f13,
        .storageBuffer8BitAccess = VK_TRUE};
    VkDeviceCreateInfo dci = {.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
                              .pNext = &f12,
                              .queueCreateInfoCount = 1,
                              .pQueueCreateInfos = &qci};
    VK(vkCreateDevice(pd, &dci, NULL, &dev));
    LOAD_D(dev, vkDestroyDevice);
    LOAD_D(dev, vkGetDeviceQueue);
    LOAD_D(dev, vkCreateBuffer);
    LOAD_D(dev, vkDestroyBuffer);
    LOAD_D(dev, vkGetBufferMemoryRequirements);
    LOAD_D(dev, vkAllocateMemory);
    LOAD_D(dev, vkFreeMemory);
    LOAD_D(dev, vkBindBufferMemory);
    LOAD_D(dev, vkMapMemory);
    LOAD_D(dev, vkCreateCommandPool);
    LOAD_D(dev, vkDestroyCommandPool);
    LOAD_D(dev, vkResetCommandPool);
    LOAD_D(dev, vkAllocateCommandBuffers);
    LOAD_D(dev, vkBeginCommandBuffer);
    LOAD_D(dev, vkEndCommandBuffer);
    LOAD_D(dev, vkCmdPipelineBarrier2);
    LOAD_D(dev, vkCmdFillBuffer);
    LOAD_D(dev, vkQueueSubmit);
    LOAD_D(dev, vkCreateFence);
    LOAD_D(dev, vkDestroyFence);
    LOAD_D(dev, vkWaitForFences);
    LOAD_D(dev, vkResetFences);
    LOAD_D(dev, vkDeviceWaitIdle);
    VkQueue queue;
    vkGetDeviceQueue(dev, family, 0, &queue);

    /* two frames of input and of output, host-visible */
    if (make_buffer(pd, dev, PAIR * FRAME_BYTES,
                    VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT, &in) ||
        make_buffer(pd, dev, PAIR * FRAME_BYTES,
                    VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT, &out)) {
        FAIL("cannot make host-visible buffers");
        goto done;
    }
    VkCommandPoolCreateInfo cpi = {.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
                                   .queueFamilyIndex = family};
    VK(vkCreateCommandPool(dev, &cpi, NULL, &pool));
    VkCommandBufferAllocateInfo cai = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
                                       .commandPool = pool,
                                       .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
                                       .commandBufferCount = 1};
    VkCommandBuffer cb;
    VK(vkAllocateCommandBuffers(dev, &cai, &cb));
    VkFenceCreateInfo fci = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    VK(vkCreateFence(dev, &fci, NULL, &fence));

    /* --- riskseg on the caller's device, and on its own --- */
    riskseg_external_device x = {.struct_size = sizeof x,
                                 .version = RISKSEG_EXTERNAL_DEVICE_VERSION};
    x.get_instance_proc_addr = vkGetInstanceProcAddr; /* no casts needed */
    x.instance = instance;
    x.physical_device = pd;
    x.device = dev;
    x.queue_family = family;
    x.queue = queue;
    x.enabled_features = dci.pNext; /* the features the device was created with */

    /* --- devices without the features riskseg needs are refused --- */
    {
        /* through the loader, for any device */
        PFN_vkGetDeviceQueue get_queue =
            (PFN_vkGetDeviceQueue)vkGetInstanceProcAddr(instance, "vkGetDeviceQueue");
        PFN_vkDestroyDevice destroy_device =
            (PFN_vkDestroyDevice)vkGetInstanceProcAddr(instance, "vkDestroyDevice");
        VkPhysicalDeviceVulkan12Features only8 = {
            .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES,
            .storageBuffer8BitAccess = VK_TRUE};
        const void *chains[2] = {NULL, &only8};
        const char *missing[2] = {"storageBuffer8BitAccess", "synchronization2"};
        for (int i = 0; i < 2; i++) {
            VkDeviceCreateInfo bare_info = {.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
                                            .pNext = chains[i],
                                            .queueCreateInfoCount = 1,
                                            .pQueueCreateInfos = &qci};
            VkDevice bare;
            VK(vkCreateDevice(pd, &bare_info, NULL, &bare));
            riskseg_external_device b = x;
            b.device = bare;
            get_queue(bare, family, 0, &b.queue);
            b.enabled_features = bare_info.pNext;
            riskseg_engine *refused = (riskseg_engine *)&b;
            EXPECT_RS(riskseg_engine_create_external(&b, &refused), RISKSEG_STATUS_NO_DEVICE,
                      missing[i]);
            if (refused != NULL) FAIL("a refused engine is not NULL");
            destroy_device(bare, NULL);
        }
        /* the features in their extension structs count as well, and other
         * structs are skipped */
        VkPhysicalDeviceVulkan12Features no8 = {
            .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
        VkPhysicalDevice8BitStorageFeatures ext8 = {
            .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_8BIT_STORAGE_FEATURES,
            .pNext = &no8,
            .storageBuffer8BitAccess = VK_TRUE};
        riskseg_external_device c = x;
        riskseg_engine *refused = NULL;
        c.enabled_features = &ext8;
        EXPECT_RS(riskseg_engine_create_external(&c, &refused), RISKSEG_STATUS_NO_DEVICE,
                  "synchronization2");
        /* a chain that never ends */
        VkPhysicalDeviceVulkan12Features loop = {
            .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
        loop.pNext = &loop;
        c.enabled_features = &loop;
        EXPECT_RS(riskseg_engine_create_external(&c, &refused), RISKSEG_STATUS_INVALID_ARGUMENT,
                  "cycle");
        /* the same device described by the extension structs: accepted */
        VkPhysicalDeviceSynchronization2Features ext_sync2 = {
            .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SYNCHRONIZATION_2_FEATURES,
            .synchronization2 = VK_TRUE};
        ext8.pNext = &ext_sync2;
        c.enabled_features = &ext8;
        RS(riskseg_engine_create_external(&c, &refused));
        RS(riskseg_engine_destroy(refused));
        /* The first layout has no enabled_features: accepted unchecked. */
        struct external_device_v1 v1 = {.struct_size = sizeof v1,
                                        .version = RISKSEG_EXTERNAL_DEVICE_VERSION,
                                        .get_instance_proc_addr = vkGetInstanceProcAddr,
                                        .instance = instance,
                                        .physical_device = pd,
                                        .device = dev,
                                        .queue_family = family,
                                        .queue = queue};
        riskseg_engine *old = NULL;
        RS(riskseg_engine_create_external((const riskseg_external_device *)(const void *)&v1,
                                          &old));
        RS(riskseg_engine_destroy(old));
    }

    RS(riskseg_engine_create_external(&x, &ext_engine));
    RS(riskseg_engine_create(NULL, &own_engine));
    riskseg_params params;
    RS(riskseg_params_default(&params));
    params.bootstrap_frames = 3;
    RS(riskseg_stream_create(ext_engine, W, H, &params, &recorded));
    RS(riskseg_stream_create(ext_engine, W, H, &params, &ext_owned));
    RS(riskseg_stream_create(own_engine, W, H, &params, &own));

    for (unsigned f0 = 0; f0 < FRAMES; f0 += PAIR) {
        for (unsigned k = 0; k < PAIR; k++) {
            make_frame(f0 + k, frames[k]);
            memcpy((char *)in.map + k * FRAME_BYTES, frames[k], FRAME_BYTES);
            RS(riskseg_stream_process(own, frames[k], W * 4, RISKSEG_PIXEL_FORMAT_RGBA8,
                                      expect[k], W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL));
        }
        VK(vkResetCommandPool(dev, pool, 0));
        VkCommandBufferBeginInfo bi = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
                                       .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT};
        VK(vkBeginCommandBuffer(cb, &bi));
        /* Poison the output, so every value must come from riskseg. */
        vkCmdFillBuffer(cb, out.buffer, 0, VK_WHOLE_SIZE, 0xFFFFFFFFu);
        /* Before: the input's host writes (made available by the submit)
         * and the fill of the output, ordered before riskseg's copies. */
        barrier(cb, VK_PIPELINE_STAGE_2_HOST_BIT | VK_PIPELINE_STAGE_2_CLEAR_BIT,
                VK_ACCESS_2_HOST_WRITE_BIT | VK_ACCESS_2_TRANSFER_WRITE_BIT,
                VK_PIPELINE_STAGE_2_COPY_BIT,
                VK_ACCESS_2_TRANSFER_READ_BIT | VK_ACCESS_2_TRANSFER_WRITE_BIT);
        for (unsigned k = 0; k < PAIR; k++)
            RS(riskseg_stream_record(recorded, cb, in.buffer, k * FRAME_BYTES, out.buffer,
                                     k * FRAME_BYTES));
        /* After: riskseg's last write to the output is a copy. */
        barrier(cb, VK_PIPELINE_STAGE_2_COPY_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT,
                VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
        VK(vkEndCommandBuffer(cb));
        VkSubmitInfo si = {.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
                           .commandBufferCount = 1,
                           .pCommandBuffers = &cb};
        VK(vkQueueSubmit(queue, 1, &si, fence));
        VK(vkWaitForFences(dev, 1, &fence, VK_TRUE, UINT64_MAX));
        VK(vkResetFences(dev, 1, &fence));

        for (unsigned k = 0; k < PAIR; k++) {
            int valid;
            memcpy(got, (char *)out.map + k * FRAME_BYTES, sizeof got);
            double d = compare(got, expect[k], &valid);
            if (!valid) FAIL("frame %u: recorded output is not a probability", f0 + k);
            if (!(d <= 1e-5)) FAIL("frame %u: recorded differs from owned by %g", f0 + k, d);
            worst = d > worst ? d : worst;
            /* the external engine submitting by itself, on the caller's queue */
            RS(riskseg_stream_process(ext_owned, frames[k], W * 4, RISKSEG_PIXEL_FORMAT_RGBA8,
                                      got, W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL));
            d = compare(got, expect[k], &valid);
            if (!(d <= 1e-5)) FAIL("frame %u: external process differs by %g", f0 + k, d);
            compared++;
            if (f0 + k == FRAMES - 1) /* the middle of the block */
                detected = expect[k][10 * W + 2 + 3 * (FRAMES - 1) + 4] > 0.5f;
        }
    }
    uint64_t index = 0;
    RS(riskseg_stream_frame_index(recorded, &index));
    if (index != FRAMES) FAIL("frame index %llu, want %d", (unsigned long long)index, FRAMES);
    if (!detected) FAIL("the block of the last frames was not detected");
    printf("%u frames compared, largest difference %g\n", compared, worst);

    /* riskseg owns nothing of the caller's: after destroying riskseg's
     * objects the device still works. */
    RS(riskseg_stream_destroy(recorded));
    recorded = NULL;
    RS(riskseg_stream_destroy(ext_owned));
    ext_owned = NULL;
    RS(riskseg_engine_destroy(ext_engine));
    ext_engine = NULL;
    VK(vkResetCommandPool(dev, pool, 0));
    VkCommandBufferBeginInfo bi = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    VK(vkBeginCommandBuffer(cb, &bi));
    vkCmdFillBuffer(cb, out.buffer, 0, VK_WHOLE_SIZE, 0);
    VK(vkEndCommandBuffer(cb));
    VkSubmitInfo si = {.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
                       .commandBufferCount = 1,
                       .pCommandBuffers = &cb};
    VK(vkQueueSubmit(queue, 1, &si, fence));
    VK(vkWaitForFences(dev, 1, &fence, VK_TRUE, UINT64_MAX));

done:
    riskseg_stream_destroy(recorded);
    riskseg_stream_destroy(ext_owned);
    riskseg_stream_destroy(own);
    riskseg_engine_destroy(ext_engine);
    riskseg_engine_destroy(own_engine);
    if (dev != VK_NULL_HANDLE) {
        vkDeviceWaitIdle(dev);
        if (fence) vkDestroyFence(dev, fence, NULL);
        if (pool) vkDestroyCommandPool(dev, pool, NULL);
        if (in.buffer) vkDestroyBuffer(dev, in.buffer, NULL);
        if (out.buffer) vkDestroyBuffer(dev, out.buffer, NULL);
        if (in.memory) vkFreeMemory(dev, in.memory, NULL);
        if (out.memory) vkFreeMemory(dev, out.memory, NULL);
        vkDestroyDevice(dev, NULL);
    }
    if (messenger) vkDestroyDebugUtilsMessengerEXT(instance, messenger, NULL);
    if (instance) vkDestroyInstance(instance, NULL);
    if (lib) dlclose(lib);
    if (validation_errors) FAIL("%u validation errors", validation_errors);
    if (failures) fprintf(stderr, "embed_test: %d failures\n", failures);
    else printf("embed_test: ok\n");
    return failures ? 1 : 0;
}
