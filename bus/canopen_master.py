#!/usr/bin/env python3
"""python-canopen as an independent CANopen master against `tandem plant`
on a SocketCAN interface (the test cli/tests/vcan_canopen.rs runs it in the
VM over vcan0). Usage:

    canopen_master.py IFACE JOINTS

The plant must be running on IFACE with JOINTS drives and the F/T node.
The script walks, for every node: SDO reads of every object of the
dictionary (hostio/src/node/od.rs), expedited and segmented, and writes of
every writable one, read back; the abort codes; the PDO mapping procedure;
malformed frames; every NMT command with its CiA 301/402 effect (0x6007
options 0-3 on stop and pre-operational, no resume without the enable
sequence, reset communication, reset node); every CiA 402 transition by
RPDO; statusword bit 12; offsets beyond their limits (EMCY and fault, no
motion); the heartbeat consumer; and commission -> enable -> drive ->
reset -> re-enable with SDO and PDO alone. On success it prints one JSON
line of counts and exits 0; on the first failure it prints what failed and
exits 1. Waits are hang guards (GUARD s), never timing assertions.
"""
import json
import queue
import struct
import sys
import threading
import time

import can
import canopen

GUARD = 30.0
FT = 0x10
MASTER = 0x7F

# CiA 301 abort codes.
TOGGLE = 0x05030000
TIMEOUT = 0x05040000
COMMAND = 0x05040001
WRITE_ONLY = 0x06010001
READ_ONLY = 0x06010002
UNSUPPORTED = 0x06010000
NO_OBJECT = 0x06020000
NOT_MAPPABLE = 0x06040041
INCOMPATIBLE = 0x06040043
LENGTH_HIGH = 0x06070012
LENGTH_LOW = 0x06070013
NO_SUB = 0x06090011
INVALID = 0x06090030
TOO_HIGH = 0x06090031
TOO_LOW = 0x06090032
MAX_BELOW_MIN = 0x06090036
DEVICE_STATE = 0x08000022

RPDO1 = [0x60400010, 0x607A0020, 0x60B10020, 0x60B20010]
TPDO1 = [0x60410010, 0x60640020, 0x606C0018, 0x60770018]
WRENCH = [0x22000118, 0x22000218, 0x22000318, 0x22000418, 0x22000518, 0x22000618, 0x22010008, 0x22020008]

counts = {"sdo_reads": 0, "sdo_writes": 0, "segmented_reads": 0, "segmented_writes": 0, "aborts": 0,
          "transitions": 0, "nmt": 0, "malformed": 0, "cycles": 0, "emcy": 0, "reset_reenable": 0}


class Fail(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Fail(what)


def state_of(sw):
    """CiA 402 table 30."""
    if sw & 0x4F == 0x00:
        return "not-ready"
    if sw & 0x4F == 0x40:
        return "switch-on-disabled"
    if sw & 0x6F == 0x21:
        return "ready"
    if sw & 0x6F == 0x23:
        return "switched-on"
    if sw & 0x6F == 0x27:
        return "operation-enabled"
    if sw & 0x6F == 0x07:
        return "quick-stop"
    if sw & 0x4F == 0x0F:
        return "fault-reaction"
    if sw & 0x4F == 0x08:
        return "fault"
    return f"invalid {sw:#06x}"


class Bus:
    def __init__(self, iface, joints):
        self.net = canopen.Network()
        self.net.connect(interface="socketcan", channel=iface, fd=True)
        self.joints = list(range(1, joints + 1))
        self.ids = self.joints + [FT]
        self.nodes = {}
        for n in self.ids:
            node = self.net.add_node(n, canopen.ObjectDictionary())
            node.sdo.RESPONSE_TIMEOUT = 5.0
            self.nodes[n] = node
        self.cond = threading.Condition()
        self.boots = {n: 0 for n in self.ids}
        self.hb = {n: None for n in self.ids}
        self.emcy = {n: [] for n in self.ids}
        self.tpdo = {n: None for n in self.ids}
        self.tpdo_count = {n: 0 for n in self.ids}
        self.raw = {n: queue.Queue() for n in self.ids}
        self.counter = 0
        for n in self.ids:
            self.net.subscribe(0x700 + n, self._heartbeat)
            self.net.subscribe(0x080 + n, self._emcy)
            self.net.subscribe(0x180 + n, self._tpdo)
            self.net.subscribe(0x580 + n, self._sdo)

    def _heartbeat(self, cob, data, ts):
        n = cob - 0x700
        with self.cond:
            if len(data) == 1:
                self.hb[n] = data[0]
                if data[0] == 0:
                    self.boots[n] += 1
            self.cond.notify_all()

    def _emcy(self, cob, data, ts):
        with self.cond:
            code, reg = struct.unpack_from("<HB", bytes(data))
            self.emcy[cob - 0x80].append((code, reg))
            self.cond.notify_all()

    def _tpdo(self, cob, data, ts):
        n = cob - 0x180
        d = bytes(data)
        with self.cond:
            if n == FT:
                self.tpdo[n] = d
            else:
                sw, pos = struct.unpack_from("<Hi", d)
                self.tpdo[n] = (sw, pos)
            self.tpdo_count[n] += 1
            self.cond.notify_all()

    def _sdo(self, cob, data, ts):
        self.raw[cob - 0x580].put(bytes(data))

    def wait(self, pred, what):
        end = time.monotonic() + GUARD
        with self.cond:
            while not pred():
                left = end - time.monotonic()
                check(left > 0, f"hang guard ({GUARD} s): {what}")
                self.cond.wait(min(left, 0.5))

    # --- SDO -------------------------------------------------------------
    def read(self, n, index, sub=0):
        v = self.nodes[n].sdo.upload(index, sub)
        counts["sdo_reads"] += 1
        if len(v) > 4:
            counts["segmented_reads"] += 1
        return v

    def read_u(self, n, index, sub=0, signed=False):
        v = self.read(n, index, sub)
        return int.from_bytes(v, "little", signed=signed)

    def write(self, n, index, sub, data, segmented=False):
        self.nodes[n].sdo.download(index, sub, data, force_segment=segmented)
        counts["sdo_writes"] += 1
        if segmented:
            counts["segmented_writes"] += 1

    def abort_of(self, fn, *args, **kw):
        try:
            fn(*args, **kw)
        except canopen.SdoAbortedError as e:
            counts["aborts"] += 1
            return e.code
        return None

    def expect_abort(self, code, fn, *args, what="", **kw):
        got = self.abort_of(fn, *args, **kw)
        check(got == code, f"{what}: expected abort {code:#010x}, got {got if got is None else hex(got)}")

    def raw_sdo(self, n, data, answer=True, timeout=GUARD):
        q = self.raw[n]
        while not q.empty():
            q.get_nowait()
        self.net.send_message(0x600 + n, bytes(data))
        if not answer:
            return None
        try:
            return q.get(timeout=timeout)
        except queue.Empty:
            raise Fail(f"node {n}: no SDO answer to {bytes(data).hex()}")

    # --- NMT, PDO, SYNC ----------------------------------------------------
    def nmt(self, cmd, n=0):
        self.net.send_message(0, [cmd, n])
        counts["nmt"] += 1

    def reset(self, cmd, n=0):
        """Reset node (0x81) / communication (0x82); waits for the boot-ups."""
        targets = self.ids if n == 0 else [n]
        with self.cond:
            before = {t: self.boots[t] for t in targets}
        self.nmt(cmd, n)
        self.wait(lambda: all(self.boots[t] > before[t] for t in targets), f"boot-up after NMT {cmd:#x} to {n}")

    def wait_hb(self, n, state):
        self.wait(lambda: self.hb[n] == state, f"node {n}: heartbeat state {state:#x}")

    def rpdo(self, n, cw, target_um, vel=0, torque=0):
        data = struct.pack("<Hiih", cw, target_um, vel, torque)
        self.net.bus.send(can.Message(arbitration_id=0x200 + n, data=data, is_fd=True, bitrate_switch=True,
                                      is_extended_id=False))

    def sync(self, answer=()):
        """One SYNC; waits for the TPDO of every node in `answer`; returns {node: (sw, pos)}."""
        with self.cond:
            before = {n: self.tpdo_count[n] for n in answer}
        self.counter = self.counter % 240 + 1
        c = self.counter
        self.net.send_message(0x80, [c])
        counts["cycles"] += 1

        def done():
            return all(self.tpdo_count[n] > before[n] and (n == FT or (self.tpdo[n][0] >> 14) == c % 4)
                       for n in answer)
        self.wait(done, f"TPDOs of {list(answer)} for SYNC {c}")
        with self.cond:
            return {n: self.tpdo[n] for n in answer}

    def step(self, n, cw, target_um, vel=0, torque=0):
        self.rpdo(n, cw, target_um, vel, torque)
        sw, pos = self.sync([n])[n]
        return sw, pos

    def state(self, n):
        return state_of(self.read_u(n, 0x6041))

    def emcy_since(self, n, k):
        with self.cond:
            return self.emcy[n][k:]

    def emcy_mark(self, n):
        with self.cond:
            return len(self.emcy[n])

    def wait_emcy(self, n, mark, code):
        self.wait(lambda: any(c == code for c, _ in self.emcy[n][mark:]), f"node {n}: EMCY {code:#06x}")
        counts["emcy"] += 1


def u32(v):
    return struct.pack("<I", v)


def i32(v):
    return struct.pack("<i", v)


def walk_sdo(b, n):
    """Every object of node n read, every writable one written and read back, every abort."""
    drive = n != FT
    check(b.read_u(n, 0x1000) == (0x00020192 if drive else 0x00000194), f"node {n}: 0x1000")
    b.read_u(n, 0x1001)
    name = b.read(n, 0x1008).decode()
    check(name.startswith("tandem"), f"node {n}: 0x1008 {name!r}")
    b.read(n, 0x100A)
    check(b.read_u(n, 0x1016, 0) == 1, "0x1016:0")
    check(b.read_u(n, 0x1016, 1) == 0, "0x1016:1")
    check(b.read_u(n, 0x1017) == 100, f"node {n}: 0x1017")
    check(b.read_u(n, 0x1018, 0) == 4, "0x1018:0")
    check(b.read_u(n, 0x1018, 1) == 0x0054444D, "0x1018:1 vendor")
    b.read_u(n, 0x1018, 2)
    b.read_u(n, 0x1018, 3)
    check(b.read_u(n, 0x1018, 4) == n, "0x1018:4 serial")
    for k in range(4):
        check(b.read_u(n, 0x1400 + k, 0) == 2, "0x140x:0")
        cob = b.read_u(n, 0x1400 + k, 1)
        check(cob & 0x7FF == 0x200 + 0x100 * k + n, f"node {n}: 0x{0x1400 + k:x}:1 {cob:#x}")
        check((cob >> 31) == (0 if (k == 0 and drive) else 1), f"node {n}: RPDO{k + 1} validity")
        b.read_u(n, 0x1400 + k, 2)
        check(b.read_u(n, 0x1800 + k, 0) == 5, "0x180x:0")
        cob = b.read_u(n, 0x1800 + k, 1)
        check(cob & 0x7FF == 0x180 + 0x100 * k + n, f"node {n}: 0x{0x1800 + k:x}:1 {cob:#x}")
        check((cob >> 31) == (0 if k == 0 else 1), f"node {n}: TPDO{k + 1} validity")
        for s in (2, 3, 5):
            b.read_u(n, 0x1800 + k, s)
        b.expect_abort(NO_SUB, b.read, n, 0x1800 + k, 4, what="0x180x:4 reserved")
        rmap = b.read_u(n, 0x1600 + k, 0)
        tmap = b.read_u(n, 0x1A00 + k, 0)
        check(rmap == (4 if (k == 0 and drive) else 0), f"node {n}: 0x{0x1600 + k:x}:0 = {rmap}")
        check(tmap == ((4 if drive else 8) if k == 0 else 0), f"node {n}: 0x{0x1A00 + k:x}:0 = {tmap}")
        for s in range(1, 9):
            r = b.read_u(n, 0x1600 + k, s)
            t = b.read_u(n, 0x1A00 + k, s)
            if k == 0 and s <= rmap:
                check(r == RPDO1[s - 1], f"node {n}: 0x1600:{s} {r:#x}")
            if k == 0 and s <= tmap:
                check(t == (TPDO1 if drive else WRENCH)[s - 1], f"node {n}: 0x1A00:{s} {t:#x}")
    if drive:
        check(b.read_u(n, 0x6007, signed=True) == 1, "0x6007 default 1")
        b.read_u(n, 0x603F)
        b.read_u(n, 0x6040)
        b.read_u(n, 0x6041)
        check(b.read_u(n, 0x6060, signed=True) == 8, "0x6060")
        check(b.read_u(n, 0x6061, signed=True) == 8, "0x6061")
        b.read_u(n, 0x6064, signed=True)
        check(b.read_u(n, 0x6065) == 50000, "0x6065 following error window 5 cm")
        b.read_u(n, 0x606C, signed=True)
        check(b.read_u(n, 0x6072) == 20000, "0x6072 max torque 2000 N")
        b.read_u(n, 0x6077, signed=True)
        b.read_u(n, 0x607A, signed=True)
        check(b.read_u(n, 0x607D, 0) == 2, "0x607D:0")
        check(b.read_u(n, 0x607D, 1, signed=True) == -3000000, "0x607D:1")
        check(b.read_u(n, 0x607D, 2, signed=True) == 3000000, "0x607D:2")
        check(b.read_u(n, 0x607F) == 2000000, "0x607F")
        check(b.read_u(n, 0x6080) == 2000000, "0x6080")
        check(b.read_u(n, 0x6085) == 10000000, "0x6085")
        b.read_u(n, 0x60B1, signed=True)
        b.read_u(n, 0x60B2, signed=True)
    else:
        check(b.read_u(n, 0x2200, 0) == 6, "0x2200:0")
        for s in range(1, 7):
            b.read_u(n, 0x2200, s, signed=True)
        b.read_u(n, 0x2201)
        b.read_u(n, 0x2202)
    # Writes, expedited and segmented, read back.
    for seg in (False, True):
        b.write(n, 0x1017, 0, struct.pack("<H", 250 if seg else 200), segmented=seg)
        check(b.read_u(n, 0x1017) == (250 if seg else 200), "0x1017 read back")
        b.write(n, 0x1016, 1, u32((MASTER << 16) | 0), segmented=seg)
        check(b.read_u(n, 0x1016, 1) == MASTER << 16, "0x1016:1 read back")
    b.write(n, 0x1800, 2, bytes([1]))
    b.write(n, 0x1800, 3, struct.pack("<H", 0))
    b.write(n, 0x1800, 5, struct.pack("<H", 0), segmented=True)
    b.write(n, 0x1400, 2, bytes([1]))
    # PDO comm: invalid and valid again; the CAN-ID is fixed.
    tcob = 0x180 + n
    b.write(n, 0x1800, 1, u32(0x80000000 | tcob))
    b.write(n, 0x1800, 1, u32(tcob))
    b.expect_abort(INVALID, b.write, n, 0x1800, 1, u32(0x300 + n), what="TPDO1 CAN-ID change")
    b.expect_abort(INVALID, b.write, n, 0x1800, 2, bytes([0]), what="TPDO1 transmission type 0")
    # Mapping, CiA 301 procedure (pre-operational): disable, entries, enable.
    mapping = TPDO1 if drive else WRENCH
    b.expect_abort(UNSUPPORTED, b.write, n, 0x1A00, 1, u32(mapping[0]), what="entry while enabled")
    b.write(n, 0x1A00, 0, bytes([0]))
    for k, e in enumerate(mapping):
        b.write(n, 0x1A00, k + 1, u32(e), segmented=(k == 0))
    b.expect_abort(NOT_MAPPABLE, b.write, n, 0x1A00, 1, u32(0x10170010), what="not mappable")
    b.expect_abort(NO_OBJECT, b.write, n, 0x1A00, 1, u32(0x43210010), what="mapping a missing object")
    b.expect_abort(INCOMPATIBLE, b.write, n, 0x1A00, 0, bytes([len(mapping) - 1]), what="other layout")
    b.write(n, 0x1A00, 0, bytes([len(mapping)]))
    b.expect_abort(NO_OBJECT, b.write, n, 0x1A01, 0, bytes([1]), what="TPDO2 with an empty entry")
    if drive:
        b.write(n, 0x1600, 0, bytes([0]))
        b.expect_abort(NOT_MAPPABLE, b.write, n, 0x1600, 1, u32(0x60410010), what="statusword in an RPDO")
        for k, e in enumerate(RPDO1):
            b.write(n, 0x1600, k + 1, u32(e))
        b.write(n, 0x1600, 0, bytes([4]))
        for seg in (False, True):
            b.write(n, 0x6007, 0, struct.pack("<h", 3 if seg else 2), segmented=seg)
            check(b.read_u(n, 0x6007, signed=True) == (3 if seg else 2), "0x6007 read back")
        b.write(n, 0x6007, 0, struct.pack("<h", 1))
        b.write(n, 0x6040, 0, struct.pack("<H", 0x0000))
        b.write(n, 0x6060, 0, bytes([8]))
        pos = b.read_u(n, 0x6064, signed=True)
        b.write(n, 0x607A, 0, i32(pos), segmented=True)
        check(b.read_u(n, 0x607A, signed=True) == pos, "0x607A read back")
        for index, value in ((0x6065, 40000), (0x607F, 1500000), (0x6080, 1800000), (0x6085, 9000000)):
            b.write(n, index, 0, u32(value), segmented=(index == 0x6085))
            check(b.read_u(n, index) == value, f"0x{index:x} read back")
        check(b.read_u(n, 0x607F) == 1800000, "0x607F and 0x6080 are one value")
        b.write(n, 0x6072, 0, struct.pack("<H", 15000))
        check(b.read_u(n, 0x6072) == 15000, "0x6072 read back")
        b.write(n, 0x607D, 1, i32(-2000000))
        b.write(n, 0x607D, 2, i32(2500000), segmented=True)
        check(b.read_u(n, 0x607D, 2, signed=True) == 2500000, "0x607D:2 read back")
        b.write(n, 0x60B1, 0, i32(1000))
        check(b.read_u(n, 0x60B1, signed=True) == 1000, "0x60B1 read back")
        b.write(n, 0x60B2, 0, struct.pack("<h", -50))
        check(b.read_u(n, 0x60B2, signed=True) == -50, "0x60B2 read back")
        b.write(n, 0x60B1, 0, i32(0))
        b.write(n, 0x60B2, 0, struct.pack("<h", 0))
        # Aborts of the drive objects.
        b.expect_abort(WRITE_ONLY, b.read, n, 0x2100, 0, what="0x2100 write-only")
        b.expect_abort(READ_ONLY, b.write, n, 0x6041, 0, struct.pack("<H", 0), what="0x6041 read-only")
        b.expect_abort(READ_ONLY, b.write, n, 0x6064, 0, i32(0), what="0x6064 read-only")
        b.expect_abort(TOO_HIGH, b.write, n, 0x6007, 0, struct.pack("<h", 4), what="0x6007 = 4")
        b.expect_abort(TOO_LOW, b.write, n, 0x6007, 0, struct.pack("<h", -1), what="0x6007 = -1")
        b.expect_abort(INVALID, b.write, n, 0x6060, 0, bytes([1]), what="0x6060 = 1")
        b.expect_abort(TOO_HIGH, b.write, n, 0x607A, 0, i32(2600000), what="0x607A beyond 0x607D:2")
        b.expect_abort(TOO_LOW, b.write, n, 0x607A, 0, i32(-2100000), what="0x607A beyond 0x607D:1")
        b.expect_abort(MAX_BELOW_MIN, b.write, n, 0x607D, 2, i32(-2500000), what="0x607D max < min")
        b.expect_abort(TOO_LOW, b.write, n, 0x60B1, 0, i32(-0x80000000), what="0x60B1 = 0x80000000")
        b.expect_abort(TOO_HIGH, b.write, n, 0x60B1, 0, i32(1900000), what="0x60B1 beyond 0x607F")
        b.expect_abort(TOO_LOW, b.write, n, 0x60B2, 0, struct.pack("<h", -32768), what="0x60B2 beyond 0x6072")
        b.expect_abort(INVALID, b.write, n, 0x6065, 0, u32(0), what="0x6065 = 0")
        b.expect_abort(LENGTH_LOW, b.write, n, 0x6040, 0, bytes([6]), what="0x6040 one byte")
    b.expect_abort(NO_OBJECT, b.read, n, 0x5555, 0, what="missing object")
    b.expect_abort(NO_SUB, b.read, n, 0x1018, 5, what="missing sub-index")
    b.expect_abort(READ_ONLY, b.write, n, 0x1000, 0, u32(0), what="0x1000 read-only")
    b.expect_abort(READ_ONLY, b.write, n, 0x1008, 0, b"renamed drive", segmented=True, what="0x1008 read-only")
    b.expect_abort(LENGTH_HIGH, b.write, n, 0x1017, 0, u32(100), what="0x1017 four bytes")
    b.expect_abort(LENGTH_LOW, b.write, n, 0x1016, 1, bytes([1, 2]), what="0x1016:1 two bytes")
    # Raw frames: toggle error, unknown command, block transfer, timeout.
    r = b.raw_sdo(n, [0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0])
    check(r[0] == 0x41, f"node {n}: segmented upload initiate {r.hex()}")
    r = b.raw_sdo(n, [0x70, 0, 0, 0, 0, 0, 0, 0])
    check(r[0] == 0x80 and struct.unpack_from("<I", r, 4)[0] == TOGGLE, f"toggle abort {r.hex()}")
    for cs in (0xE0, 0xA0, 0xC0):
        r = b.raw_sdo(n, [cs, 0x00, 0x10, 0x00, 0, 0, 0, 0])
        check(r[0] == 0x80 and struct.unpack_from("<I", r, 4)[0] == COMMAND and r[1:4] == bytes([0, 0x10, 0]),
              f"command {cs:#x}: {r.hex()}")
    r = b.raw_sdo(n, [0x60, 0, 0, 0, 0, 0, 0, 0])
    check(r[0] == 0x80 and struct.unpack_from("<I", r, 4)[0] == COMMAND, f"segment without transfer {r.hex()}")
    r = b.raw_sdo(n, [0x21, 0x17, 0x10, 0x00, 2, 0, 0, 0])
    check(r[0] == 0x60, f"segmented download initiate {r.hex()}")
    r = b.raw[n].get(timeout=GUARD)
    check(r[0] == 0x80 and struct.unpack_from("<I", r, 4)[0] == TIMEOUT and r[1:4] == bytes([0x17, 0x10, 0]),
          f"timeout abort {r.hex()}")
    counts["aborts"] += 8


def malformed(b):
    """Frames no node may act on; every node still answers afterwards."""
    send = b.net.bus.send
    frames = [
        can.Message(arbitration_id=0x601, data=[0x40, 0x00, 0x10], is_extended_id=False),       # short SDO
        can.Message(arbitration_id=0x601, data=bytes(12), is_fd=True, is_extended_id=False),    # FD SDO
        can.Message(arbitration_id=0x201, data=bytes(8), is_extended_id=False),                 # classic RPDO
        can.Message(arbitration_id=0x201, data=bytes([0x0F, 0] + [0] * 14), is_fd=True,
                    is_extended_id=False),                                                      # 16-byte RPDO
        can.Message(arbitration_id=0x000, data=[0x55, 0], is_extended_id=False),                # bad NMT command
        can.Message(arbitration_id=0x000, data=[0x81], is_extended_id=False),                   # short NMT
        can.Message(arbitration_id=0x000, data=[0x81, 0x50], is_extended_id=False),             # NMT to node 0x50
        can.Message(arbitration_id=0x080, data=[1, 2], is_extended_id=False),                   # 2-byte SYNC
        can.Message(arbitration_id=0x77F, data=[0x33], is_extended_id=False),                   # bad heartbeat
        can.Message(arbitration_id=0x601, data=[0x40, 0, 0x10, 0, 0, 0, 0, 0], is_extended_id=True),
        can.Message(arbitration_id=0x601, is_remote_frame=True, dlc=8, is_extended_id=False),
    ]
    with b.cond:
        boots = dict(b.boots)
    for f in frames:
        send(f)
        counts["malformed"] += 1
    for n in b.ids:
        check(b.read_u(n, 0x1000) in (0x00020192, 0x194), f"node {n} after malformed frames")
    with b.cond:
        check(b.boots == boots, "a malformed NMT frame reset a node")
    for n in b.joints:
        check(b.state(n) == "switch-on-disabled", f"node {n}: malformed frames changed the drive")


def enable_by_pdo(b, n, pos):
    for cw, want in ((0x80, "switch-on-disabled"), (0x06, "ready"), (0x07, "switched-on"),
                     (0x0F, "operation-enabled")):
        sw, _ = b.step(n, cw, pos)
        check(state_of(sw) == want, f"node {n}: controlword {cw:#x} -> {state_of(sw)}, want {want}")
        counts["transitions"] += 1
    return sw


def transitions(b, n):
    """Every CiA 402 transition by RPDO (operational)."""
    pos = b.read_u(n, 0x6064, signed=True)

    def go(cw, want, what):
        sw, _ = b.step(n, cw, pos)
        check(state_of(sw) == want, f"node {n}: {what}: controlword {cw:#x} -> {state_of(sw)}, want {want}")
        counts["transitions"] += 1
        return sw

    go(0x00, "switch-on-disabled", "T1/T7")
    go(0x0F, "switch-on-disabled", "refused 0x00 -> 0x0F jump")
    go(0x06, "ready", "T2")
    go(0x00, "switch-on-disabled", "T7")
    go(0x06, "ready", "T2")
    go(0x07, "switched-on", "T3")
    go(0x06, "ready", "T6")
    go(0x07, "switched-on", "T3")
    go(0x00, "switch-on-disabled", "T10")
    go(0x06, "ready", "T2")
    go(0x07, "switched-on", "T3")
    sw = go(0x0F, "operation-enabled", "T4")
    check(sw & (1 << 12), f"node {n}: bit 12 not set in operation enabled (CSP) {sw:#06x}")
    sw = go(0x07, "switched-on", "T5")
    check(not sw & (1 << 12), "bit 12 outside operation enabled")
    go(0x0F, "operation-enabled", "T4")
    go(0x06, "ready", "T8")
    go(0x07, "switched-on", "T3")
    go(0x0F, "operation-enabled", "T4")
    go(0x00, "switch-on-disabled", "T9")
    enable_by_pdo(b, n, pos)
    go(0x80, "switch-on-disabled", "0x80 from operation enabled is disable voltage at once")
    enable_by_pdo(b, n, pos)
    sw, _ = b.step(n, 0x02, pos)
    check(state_of(sw) in ("quick-stop", "switch-on-disabled"), f"T11: {state_of(sw)}")
    for _ in range(5):
        sw, _ = b.step(n, 0x02, pos)
    check(state_of(sw) == "switch-on-disabled", f"node {n}: T12 after quick stop: {state_of(sw)}")
    counts["transitions"] += 2
    enable_by_pdo(b, n, pos)
    mark = b.emcy_mark(n)
    b.write(n, 0x2100, 0, struct.pack("<H", 0x1000))
    for _ in range(3):
        sw, _ = b.step(n, 0x0F, pos)
    b.wait_emcy(n, mark, 0x1000)
    check(state_of(sw) == "fault", f"node {n}: T13/T14: {state_of(sw)}")
    check(b.read_u(n, 0x603F) == 0x1000, "0x603F after the fault")
    check(b.read_u(n, 0x1001) & 1, "0x1001 error register")
    go(0x0F, "fault", "no reset without the edge of bit 7")
    mark = b.emcy_mark(n)
    go(0x80, "switch-on-disabled", "T15 fault reset")
    b.wait_emcy(n, mark, 0x0000)
    counts["transitions"] += 2


def offsets(b, n):
    """Out-of-range RPDO values: EMCY and fault, never motion."""
    pos = b.read_u(n, 0x6064, signed=True)
    for vel, torque, target, code in ((-0x80000000, 0, pos, 0x8400), (0x7FFFFFFF, 0, pos, 0x8400),
                                      (0, -32768, pos, 0x8300), (0, 0, 3000001, 0x8612)):
        enable_by_pdo(b, n, pos)
        mark = b.emcy_mark(n)
        sw, p = b.step(n, 0x0F, target, vel, torque)
        b.wait_emcy(n, mark, code)
        for _ in range(3):
            sw, p = b.step(n, 0x0F, pos)
        check(state_of(sw) == "fault", f"node {n}: offset {vel:#x}/{torque}: {state_of(sw)}")
        check(p == pos, f"node {n}: the drive moved from {pos} to {p} µm")
        b.step(n, 0x00, pos)


def nmt_effects(b, n):
    """Stop / pre-operational while enabled, per 0x6007; the next start does not resume."""
    pos = b.read_u(n, 0x6064, signed=True)
    for option, cmd in ((1, 0x80), (2, 0x80), (3, 0x80), (0, 0x80), (1, 0x02), (2, 0x02), (3, 0x02), (0, 0x02)):
        b.nmt(0x80, n)
        b.wait_hb(n, 0x7F)
        b.write(n, 0x6007, 0, struct.pack("<h", option))
        b.nmt(0x01, n)
        b.wait_hb(n, 0x05)
        enable_by_pdo(b, n, pos)
        mark = b.emcy_mark(n)
        b.nmt(cmd, n)
        b.wait_hb(n, 0x7F if cmd == 0x80 else 0x04)
        # PDO-less: a SYNC gets no TPDO (checked by count), and steps the drive.
        with b.cond:
            before = b.tpdo_count[n]
        for _ in range(5):
            b.rpdo(n, 0x0F, pos)
            b.sync()
        if cmd == 0x80:
            check(b.read_u(n, 0x1000) == 0x00020192, "SDO in pre-operational")
        else:
            got = b.raw_sdo(n, [0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0], answer=False)
            try:
                got = b.raw[n].get(timeout=1.0)
            except queue.Empty:
                got = None
            check(got is None, f"node {n}: SDO answered in stopped: {got}")
        with b.cond:
            check(b.tpdo_count[n] == before, f"node {n}: TPDO outside operational")
        if option == 1 and cmd == 0x80:
            b.wait_emcy(n, mark, 0x8100)
        b.nmt(0x01, n)
        b.wait_hb(n, 0x05)
        for _ in range(5):
            sw, _ = b.step(n, 0x0F, pos)
        want = {0: "operation-enabled", 1: "fault", 2: "switch-on-disabled", 3: "switch-on-disabled"}[option]
        check(state_of(sw) == want, f"node {n}: 0x6007 = {option}, NMT {cmd:#x}, start: {state_of(sw)}, want {want}")
        b.step(n, 0x00, pos)
        counts["transitions"] += 1
    b.write(n, 0x6007, 0, struct.pack("<h", 1))


def heartbeat_consumer(b, n):
    pos = b.read_u(n, 0x6064, signed=True)
    task = b.net.send_periodic(0x700 + MASTER, [0x05], 0.02)
    try:
        b.write(n, 0x1016, 1, u32((MASTER << 16) | 200))
        # Not a timing assertion: let a master heartbeat or two arm the consumer.
        time.sleep(0.1)
        enable_by_pdo(b, n, pos)
        mark = b.emcy_mark(n)
    finally:
        task.stop()
    b.wait_emcy(n, mark, 0x8130)
    sw, _ = b.step(n, 0x0F, pos)
    check(state_of(sw) in ("fault", "fault-reaction"), f"node {n}: heartbeat lost: {state_of(sw)}")
    b.write(n, 0x1016, 1, u32(0))
    b.step(n, 0x00, pos)
    b.step(n, 0x80, pos)


def commission_drive_reset(b, n):
    """Commission -> enable -> drive -> reset -> re-enable, SDO and PDO alone."""
    for _ in range(2):
        check(b.read_u(n, 0x1000) & 0xFFFF == 0x0192, "CiA 402 device")
        b.read_u(n, 0x1018, 1)
        for k, e in enumerate(RPDO1):
            check(b.read_u(n, 0x1600, k + 1) == e, "RPDO1 mapping")
        for k, e in enumerate(TPDO1):
            check(b.read_u(n, 0x1A00, k + 1) == e, "TPDO1 mapping")
        b.write(n, 0x1017, 0, struct.pack("<H", 50))
        b.write(n, 0x6060, 0, bytes([8]))
        b.nmt(0x01, n)
        b.wait_hb(n, 0x05)
        pos = b.read_u(n, 0x6064, signed=True)
        b.step(n, 0x00, pos)
        enable_by_pdo(b, n, pos)
        # 1 mm in 100 cycles.
        for k in range(1, 101):
            sw, p = b.step(n, 0x0F, pos + 10 * k)
            check(state_of(sw) == "operation-enabled" and sw & (1 << 12), f"node {n}: driving {sw:#06x}")
        for _ in range(100):
            sw, p = b.step(n, 0x0F, pos + 1000)
        check(abs(p - (pos + 1000)) <= 2, f"node {n}: at {p}, target {pos + 1000}")
        check(b.read_u(n, 0x6064, signed=True) == p, "0x6064 = TPDO position")
        b.reset(0x81, n)
        check(b.read_u(n, 0x1017) == 100, "0x1017 back to its default after reset node")
        b.sync()
        check(b.state(n) == "switch-on-disabled", f"node {n}: after reset node: {b.state(n)}")
        check(b.read_u(n, 0x607A, signed=True) == p and b.read_u(n, 0x6040) == 0, "set-points cleared")
        counts["reset_reenable"] += 1


def main():
    iface, joints = sys.argv[1], int(sys.argv[2])
    b = Bus(iface, joints)
    try:
        # Reset node (all): every node boots, pre-operational.
        b.reset(0x81)
        for n in b.ids:
            b.wait_hb(n, 0x7F)
        b.sync()
        malformed(b)
        for n in b.ids:
            walk_sdo(b, n)
        # Reset communication: comm objects back (0x1017, mapping), app objects kept.
        b.reset(0x82)
        for n in b.ids:
            check(b.read_u(n, 0x1017) == 100, f"node {n}: 0x1017 after reset communication")
            check(b.read_u(n, 0x1016, 1) == 0, f"node {n}: 0x1016 after reset communication")
        for n in b.joints:
            check(b.read_u(n, 0x607F) == 1800000, "0x607F kept by reset communication")
        b.reset(0x81)
        for n in b.joints:
            check(b.read_u(n, 0x607F) == 2000000, "0x607F back by reset node")
        # Operational: TPDOs, wrench.
        b.nmt(0x01)
        for n in b.ids:
            b.wait_hb(n, 0x05)
        b.sync(b.ids)
        for n in b.joints:
            transitions(b, n)
            offsets(b, n)
        for n in b.joints:
            nmt_effects(b, n)
        for n in b.joints:
            heartbeat_consumer(b, n)
        b.reset(0x81)
        for n in b.joints:
            commission_drive_reset(b, n)
        # Stop and pre-operational of the F/T node: no wrench outside operational.
        b.nmt(0x01, FT)
        b.wait_hb(FT, 0x05)
        b.sync([FT])
        b.nmt(0x02, FT)
        b.wait_hb(FT, 0x04)
        with b.cond:
            before = b.tpdo_count[FT]
        for _ in range(3):
            b.sync()
        b.nmt(0x80, FT)
        b.wait_hb(FT, 0x7F)
        check(b.read_u(FT, 0x1000) == 0x194, "F/T SDO in pre-operational")
        with b.cond:
            check(b.tpdo_count[FT] == before, "F/T wrench outside operational")
        print(json.dumps({"ok": True, "counts": counts}), flush=True)
        return 0
    except (Fail, canopen.SdoAbortedError, canopen.SdoCommunicationError) as e:
        print(json.dumps({"ok": False, "error": f"{type(e).__name__}: {e}", "counts": counts}), flush=True)
        return 1
    finally:
        b.net.disconnect()


if __name__ == "__main__":
    sys.exit(main())
