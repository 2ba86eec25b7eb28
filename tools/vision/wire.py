"""The host link's vision channel from Python: ctypes structs with exactly
the layout of ``tandem_hal::msg::VisionSummary`` and
``tandem_hostio::link::wire::WireHeader``, and an iceoryx2 (0.10) publisher
with the channel's QoS (``tandem_hostio::link::config::Channel::Vision``)."""

from __future__ import annotations

import ctypes
import math
import time

RESOURCE_PREFIX = "tandem_"  # tandem_hostio::link::config::RESOURCE_PREFIX
WIRE_MAGIC = int.from_bytes(b"TNDM", "little")
VISION_KIND, VISION_LAYOUT = 1, 1


class WireHeader(ctypes.Structure):
    """tandem_hostio::link::wire::WireHeader (16 bytes)."""

    _fields_ = [
        ("magic", ctypes.c_uint32),
        ("kind", ctypes.c_uint16),
        ("layout", ctypes.c_uint16),
        ("size", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "tandem::WireHeader"


class VisionSummary(ctypes.Structure):
    """tandem_hal::msg::VisionSummary (#[repr(C)], 56 bytes)."""

    _fields_ = [
        ("stamp", ctypes.c_uint64),  # ns of CLOCK_MONOTONIC (the kernel's clock)
        ("sequence", ctypes.c_uint32),
        ("tracked", ctypes.c_uint32),
        ("inliers", ctypes.c_uint32),
        ("moving", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 3),
        ("mean_flow", ctypes.c_double * 2),
        ("mean_direction", ctypes.c_double),
        ("coherence", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "tandem::VisionSummary"


assert ctypes.sizeof(WireHeader) == 16
assert ctypes.sizeof(VisionSummary) == 56 and ctypes.alignment(VisionSummary) == 8


def message(summary, stamp_ns: int, sequence: int) -> VisionSummary:
    """A wire message from a ``flow.Summary``."""
    v = VisionSummary()
    v.stamp = max(0, int(stamp_ns))
    v.sequence = sequence & 0xFFFFFFFF
    v.tracked, v.inliers, v.moving = summary.tracked, summary.inliers, int(summary.moving)
    v.mean_flow[0], v.mean_flow[1] = summary.mean_flow
    d = summary.mean_direction
    v.mean_direction = math.pi if d <= -math.pi else d
    v.coherence = summary.coherence
    return v


class Publisher:
    """An iceoryx2 publisher on ``tandem/<instance>/vision``."""

    def __init__(self, instance: str, node_name: str = "tandem-vision-cv"):
        import iceoryx2 as iox2

        self.iox2 = iox2
        iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
        config = iox2.config.default()
        config.global_cfg.prefix = iox2.FileName.new(RESOURCE_PREFIX)
        self.node = iox2.NodeBuilder.new().name(iox2.NodeName.new(f"{node_name}@{instance}")).config(config).create(iox2.ServiceType.Ipc)
        self.service = (
            self.node.service_builder(iox2.ServiceName.new(f"tandem/{instance}/vision"))
            .publish_subscribe(VisionSummary)
            .user_header(WireHeader)
            .enable_safe_overflow(True)
            .subscriber_max_buffer_size(4)
            .history_size(0)
            .max_publishers(2)
            .max_subscribers(4)
            .max_nodes(8)
            .open_or_create()
        )
        self.publisher = self.service.publisher_builder().backpressure_strategy(iox2.BackpressureStrategy.DiscardData).create()

    def subscribers(self) -> int:
        """Subscribers connected now."""
        return self.service.dynamic_config.number_of_subscribers

    def wait_for_subscriber(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a subscriber."""
        deadline = time.monotonic() + timeout_s
        while self.subscribers() == 0:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.005)
        return True

    def send(self, v: VisionSummary) -> None:
        """Send one summary with its header."""
        sample = self.publisher.loan_uninit()
        header = sample.user_header().contents
        header.magic, header.kind, header.layout = WIRE_MAGIC, VISION_KIND, VISION_LAYOUT
        header.size, header.reserved = ctypes.sizeof(VisionSummary), 0
        sample.write_payload(v).send()
