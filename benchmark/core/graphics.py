"""Detect the headless rendering devices the tasks need, before any simulator starts.

MiniWorld renders with OpenGL on an EGL device; ManiSkill/SAPIEN renders with Vulkan.
On a CPU-only machine these are Mesa's software drivers (llvmpipe for EGL, lavapipe for
Vulkan; lavapipe must come from Mesa >= 23, docs/reference.md §7), on an NVIDIA machine the
vendor's drivers - the same code picks whichever is present at run time. When neither
is found the suite stops with one line naming ``scripts/setup-system.sh``, instead of a
simulator's traceback from deep inside a worker process.

The checks use ctypes only (no simulator import) and are cached per process.
``FGBENCH_LIBEGL`` / ``FGBENCH_LIBVULKAN`` override the library names (tests use this to
simulate a machine without the libraries).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
import re

from benchmark.core.errors import GraphicsUnavailableError

SETUP_HINT = "run 'sudo bash scripts/setup-system.sh' to install Mesa EGL and lavapipe Vulkan"
_ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")


def require(renderer: str) -> str:
    """Check the device for a task's renderer (``egl``, ``vulkan`` or ``none``)."""
    if renderer == "egl":
        return require_egl()
    if renderer == "vulkan":
        return require_vulkan()
    return "none"


@functools.cache
def require_egl() -> str:
    """Return a description of the EGL device, or raise GraphicsUnavailableError."""
    name = os.environ.get("FGBENCH_LIBEGL", "libEGL.so.1")
    try:
        egl = ctypes.CDLL(name)
    except OSError:
        raise GraphicsUnavailableError(
            f"no EGL library ({name} not found), needed by MiniWorld rendering; {SETUP_HINT}"
        ) from None
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    address = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
    if not address:
        raise GraphicsUnavailableError(
            f"{name} has no eglQueryDevicesEXT (no headless EGL device support); {SETUP_HINT}"
        )
    query = ctypes.CFUNCTYPE(
        ctypes.c_uint, ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_int)
    )(address)
    count = ctypes.c_int(0)
    if not query(0, None, ctypes.byref(count)) or count.value < 1:
        raise GraphicsUnavailableError(
            f"no EGL device found (Mesa's libegl-mesa0 missing?), needed by MiniWorld; {SETUP_HINT}"
        )
    return f"EGL ({count.value} device(s))"


class _ApplicationInfo(ctypes.Structure):
    _fields_ = (
        ("sType", ctypes.c_int),
        ("pNext", ctypes.c_void_p),
        ("pApplicationName", ctypes.c_char_p),
        ("applicationVersion", ctypes.c_uint32),
        ("pEngineName", ctypes.c_char_p),
        ("engineVersion", ctypes.c_uint32),
        ("apiVersion", ctypes.c_uint32),
    )


class _InstanceCreateInfo(ctypes.Structure):
    _fields_ = (
        ("sType", ctypes.c_int),
        ("pNext", ctypes.c_void_p),
        ("flags", ctypes.c_uint32),
        ("pApplicationInfo", ctypes.c_void_p),
        ("enabledLayerCount", ctypes.c_uint32),
        ("ppEnabledLayerNames", ctypes.c_void_p),
        ("enabledExtensionCount", ctypes.c_uint32),
        ("ppEnabledExtensionNames", ctypes.c_void_p),
    )


class _DriverProperties(ctypes.Structure):
    _fields_ = (
        ("sType", ctypes.c_int),
        ("pNext", ctypes.c_void_p),
        ("driverID", ctypes.c_uint32),
        ("driverName", ctypes.c_char * 256),
        ("driverInfo", ctypes.c_char * 256),
        ("conformanceVersion", ctypes.c_uint8 * 4),
    )


class _Properties2(ctypes.Structure):
    _fields_ = (
        ("sType", ctypes.c_int),
        ("pNext", ctypes.c_void_p),
        ("properties", ctypes.c_uint8 * 2048),  # VkPhysicalDeviceProperties (~824 bytes)
    )


def configure_vulkan_icd() -> None:
    """Point the Vulkan loader at lavapipe when it is the only usable driver.

    Several Mesa ICDs (intel, radeon, ...) come with mesa-vulkan-drivers; on a machine
    without their hardware they only slow the loader down. An NVIDIA ICD, or a user's
    own ``VK_ICD_FILENAMES``, is left alone.
    """
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        return
    icds = [p for d in _ICD_DIRS for p in glob.glob(os.path.join(d, "*.json"))]
    if any("nvidia" in os.path.basename(p) for p in icds):
        return
    lvp = [p for p in icds if os.path.basename(p).startswith("lvp_icd")]
    if lvp:
        os.environ["VK_ICD_FILENAMES"] = lvp[0]


@functools.cache
def require_vulkan() -> str:
    """Return a description of the Vulkan device, or raise GraphicsUnavailableError."""
    configure_vulkan_icd()
    name = os.environ.get("FGBENCH_LIBVULKAN", "libvulkan.so.1")
    try:
        vk = ctypes.CDLL(name)
    except OSError:
        raise GraphicsUnavailableError(
            f"no Vulkan loader ({name} not found), needed by ManiSkill/SAPIEN; {SETUP_HINT}"
        ) from None
    app = _ApplicationInfo(sType=0, apiVersion=(1 << 22) | (1 << 12))  # Vulkan 1.1
    info = _InstanceCreateInfo(
        sType=1, pApplicationInfo=ctypes.cast(ctypes.byref(app), ctypes.c_void_p)
    )
    instance = ctypes.c_void_p()
    if vk.vkCreateInstance(ctypes.byref(info), None, ctypes.byref(instance)) != 0:
        raise GraphicsUnavailableError(
            f"vkCreateInstance failed: no Vulkan driver installed; {SETUP_HINT}"
        )
    try:
        count = ctypes.c_uint32(0)
        vk.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), None)
        if count.value == 0:
            raise GraphicsUnavailableError(
                f"no Vulkan device found (needs Mesa >= 23 lavapipe or a GPU driver); {SETUP_HINT}"
            )
        devices = (ctypes.c_void_p * count.value)()
        vk.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), devices)
        found = [_device_properties(vk, d) for d in devices]
    finally:
        vk.vkDestroyInstance(instance, None)
    usable = [d for d in found if not _too_old_lavapipe(*d)]
    if not usable:
        raise GraphicsUnavailableError(
            f"Vulkan device '{found[0][0]}' is lavapipe from {found[0][1]}, but SAPIEN needs "
            f"Mesa >= 23; {SETUP_HINT}"
        )
    return f"Vulkan ({usable[0][0]}, {usable[0][1]})"


def _device_properties(vk: ctypes.CDLL, device: int) -> tuple[str, str]:
    """(device name, driver info such as 'Mesa 25.0.7') via vkGetPhysicalDeviceProperties2."""
    driver = _DriverProperties(sType=1000196000)  # ..._PHYSICAL_DEVICE_DRIVER_PROPERTIES
    props = _Properties2(sType=1000059001, pNext=ctypes.cast(ctypes.byref(driver), ctypes.c_void_p))
    vk.vkGetPhysicalDeviceProperties2(ctypes.c_void_p(device), ctypes.byref(props))
    # VkPhysicalDeviceProperties: 5 x uint32 (api/driver version, vendor, device, type),
    # then deviceName[256].
    name = bytes(props.properties[20:276]).split(b"\0", 1)[0].decode("utf-8", "replace")
    return name, driver.driverInfo.decode("utf-8", "replace")


def _too_old_lavapipe(name: str, driver_info: str) -> bool:
    match = re.search(r"Mesa (\d+)", driver_info)
    return "llvmpipe" in name and match is not None and int(match.group(1)) < 23
