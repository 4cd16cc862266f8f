"""Where the pinned figures were computed, so that a pin is bit for bit only there.

The pins (``test_dataset_pins``, ``test_servo_pins``) were taken on an Intel Xeon, except those
a test's ``PIN_CPU`` names (pinned again, on that vendor's CPU, after a change by design). numba
compiles for the host CPU and OpenBLAS picks its kernels by CPU, so on another CPU the same
code rounds differently in the last bits (seen on an AMD EPYC: data-set files with other
bytes but the same moments to 1e-12, servo figures 1e-10 to 1e-6 apart, and a servo run that
does not converge amplifying that to 16 %).
"""

from __future__ import annotations

from pathlib import Path


def cpu_vendor() -> str | None:
    """The ``vendor_id`` of /proc/cpuinfo (GenuineIntel, AuthenticAMD), None where unreadable."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("vendor_id"):
                return line.split(":", 1)[1].strip()
    except OSError:
        return None
    return None


#: True on the kind of CPU the pins were computed on.
PINNING_CPU = cpu_vendor() == "GenuineIntel"
