"""Choosing the vcan mode: a clear reason when neither native vcan nor QEMU can be had."""

import pytest

from support import vcan as vcan_support


def test_no_mode_available_raises_with_both_reasons(monkeypatch):
    """With both modes ruled out, VcanUnavailable names both reasons."""
    monkeypatch.setenv(vcan_support.vcan_vm.DISABLE_NATIVE_ENV, '1')
    monkeypatch.setenv(vcan_support.vcan_vm.DISABLE_QEMU_ENV, '1')
    with pytest.raises(vcan_support.VcanUnavailable) as unavailable:
        vcan_support.open_vcan_environment()
    message = str(unavailable.value)
    assert 'native vcan disabled by PPM_VCAN_DISABLE_NATIVE' in message
    assert 'QEMU disabled by PPM_VCAN_DISABLE_QEMU' in message


def test_qemu_missing_is_named_in_the_reason(monkeypatch):
    """A missing QEMU binary is named, with the set-up command that installs it."""
    monkeypatch.delenv(vcan_support.vcan_vm.DISABLE_QEMU_ENV, raising=False)
    monkeypatch.setattr(vcan_support.vcan_vm, 'QEMU_BINARY', 'qemu-system-none-such')
    available, reason = vcan_support.vcan_vm.qemu_status()
    assert not available
    assert 'no qemu-system-none-such' in reason and 'tools/dev setup' in reason
