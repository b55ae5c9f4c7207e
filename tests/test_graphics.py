"""Rendering-device detection: real devices here, a clear error without them."""

from __future__ import annotations

import pytest

from benchmark.core import graphics
from benchmark.core.errors import GraphicsUnavailableError, UsageError


@pytest.fixture(autouse=True)
def fresh_cache():
    graphics.require_egl.cache_clear()
    graphics.require_vulkan.cache_clear()
    yield
    graphics.require_egl.cache_clear()
    graphics.require_vulkan.cache_clear()


def test_egl_device_present():
    # scripts/setup-system.sh (run by the README's test command) installs Mesa EGL.
    assert graphics.require_egl().startswith("EGL (")


def test_vulkan_device_present_and_new_enough():
    description = graphics.require_vulkan()
    assert description.startswith("Vulkan (")


def test_missing_libraries_raise_one_line_usage_errors(monkeypatch):
    monkeypatch.setenv("FGBENCH_LIBEGL", "libEGL-nope.so")
    monkeypatch.setenv("FGBENCH_LIBVULKAN", "libvulkan-nope.so")
    for check in (graphics.require_egl, graphics.require_vulkan):
        with pytest.raises(GraphicsUnavailableError) as info:
            check()
        assert isinstance(info.value, UsageError)
        assert "scripts/setup-system.sh" in str(info.value) and "\n" not in str(info.value)
    assert graphics.require("none") == "none"


def test_old_lavapipe_is_rejected():
    assert graphics._too_old_lavapipe("llvmpipe (LLVM 15.0.6, 256 bits)", "Mesa 22.3.6")
    assert not graphics._too_old_lavapipe("llvmpipe (LLVM 15.0.6, 256 bits)", "Mesa 25.0.7")
    assert not graphics._too_old_lavapipe("NVIDIA H100", "560.35")


def test_icd_selection_respects_user_setting(monkeypatch):
    monkeypatch.setenv("VK_ICD_FILENAMES", "/custom.json")
    graphics.configure_vulkan_icd()
    import os

    assert os.environ["VK_ICD_FILENAMES"] == "/custom.json"
