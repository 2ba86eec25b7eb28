#!/usr/bin/env python3
"""Writes bus/tandem.dbc: the fixed CANopen / CiA 402 mapping of the tandem
joint bus (hal/src/canopen/mod.rs). Run from the repository root:
    python3 bus/gen_dbc.py > bus/tandem.dbc
The codec test (cli/tests/dbc.rs) checks the file against the Rust codec."""

JOINTS = 8
FT_NODE = 0x10

out = []
w = out.append
w('VERSION "tandem joint bus 1"\n\nNS_ :\n\tBA_\n\tBA_DEF_\n\tBA_DEF_DEF_\n\tVAL_\n\tCM_\n\nBS_:\n')
nodes = ["Master"] + [f"Drive{j}" for j in range(1, JOINTS + 1)] + ["FTSensor"]
w("BU_: " + " ".join(nodes) + "\n\n")
fd_ids = []
vals = []
comments = []


def msg(cob, name, length, sender, signals, fd=False, comment=None):
    w(f"BO_ {cob} {name}: {length} {sender}\n")
    for s in signals:
        (sname, start, size, signed, scale, lo, hi, unit, recv) = s
        sign = "-" if signed else "+"
        w(f' SG_ {sname} : {start}|{size}@1{sign} ({scale:g},0) [{lo:.12g}|{hi:.12g}] "{unit}" {recv}\n')
    w("\n")
    if fd:
        fd_ids.append(cob)
    if comment:
        comments.append((cob, comment))


msg(0x000, "NMT", 2, "Master", [
    ("NMT_Command", 0, 8, False, 1, 0, 255, "", "Vector__XXX"),
    ("NMT_Node", 8, 8, False, 1, 0, 127, "", "Vector__XXX"),
], comment="NMT module control: command, node id (0 = all)")
vals.append((0x000, "NMT_Command", [(1, "Start"), (2, "Stop"), (0x80, "EnterPreOperational"), (0x81, "ResetNode"), (0x82, "ResetCommunication")]))
msg(0x080, "SYNC", 1, "Master", [("SyncCounter", 0, 8, False, 1, 1, 240, "", "Vector__XXX")],
    comment="SYNC with the CiA 301 counter (1..240), sent every control cycle (1 kHz)")
i32 = (-2147483648, 2147483647)
i24 = (-8388608, 8388607)
i16 = (-32768, 32767)
for j in range(1, JOINTS + 1):
    drive = f"Drive{j}"
    msg(0x200 + j, f"RPDO1_J{j}", 12, "Master", [
        ("Controlword", 0, 16, False, 1, 0, 65535, "", drive),
        ("TargetPosition", 16, 32, True, 1e-6, i32[0] * 1e-6, i32[1] * 1e-6, "m", drive),
        ("VelocityOffset", 48, 32, True, 1e-6, i32[0] * 1e-6, i32[1] * 1e-6, "m/s", drive),
        ("TorqueOffset", 80, 16, True, 0.1, i16[0] * 0.1, i16[1] * 0.1, "N", drive),
    ], fd=True, comment=f"CSP set-point of joint {j - 1} (node {j})")
    msg(0x180 + j, f"TPDO1_J{j}", 12, drive, [
        ("Statusword", 0, 16, False, 1, 0, 65535, "", "Master"),
        ("ActualPosition", 16, 32, True, 1e-6, i32[0] * 1e-6, i32[1] * 1e-6, "m", "Master"),
        ("ActualVelocity", 48, 24, True, 1e-5, i24[0] * 1e-5, i24[1] * 1e-5, "m/s", "Master"),
        ("ActualEffort", 72, 24, True, 0.01, i24[0] * 0.01, i24[1] * 0.01, "N", "Master"),
    ], fd=True, comment=f"Status and actual values of joint {j - 1} (node {j}); "
       "Statusword bits 14-15 echo the two low bits of the SYNC counter this TPDO answers")
    msg(0x080 + j, f"EMCY_J{j}", 8, drive, [
        ("ErrorCode", 0, 16, False, 1, 0, 65535, "", "Master"),
        ("ErrorRegister", 16, 8, False, 1, 0, 255, "", "Master"),
        ("Manufacturer", 24, 40, False, 1, 0, 1099511627775, "", "Master"),
    ], comment=f"Emergency of node {j}")
    msg(0x700 + j, f"HEARTBEAT_J{j}", 1, drive, [("NmtState", 0, 8, False, 1, 0, 127, "", "Master")],
        comment=f"Heartbeat of node {j}")
    vals.append((0x700 + j, "NmtState", [(0, "BootUp"), (4, "Stopped"), (5, "Operational"), (0x7F, "PreOperational")]))
    vals.append((0x080 + j, "ErrorCode", [(0, "NoError"), (0x1000, "Generic"), (0x2310, "OverCurrent"), (0x8130, "Heartbeat"), (0x8210, "PdoLength"), (0x8611, "FollowingError"), (0x8612, "PositionLimit"), (0x8100, "Communication"), (0x8300, "TorqueLimit"), (0x8400, "VelocityLimit")]))


def sdo(node, sender, label):
    """The default SDO of a node: request 0x600 + node, response 0x580 + node."""
    for cob, name, tx in ((0x600 + node, f"SDO_RX_{label}", "Master"), (0x580 + node, f"SDO_TX_{label}", sender)):
        recv = sender if tx == "Master" else "Master"
        msg(cob, name, 8, tx, [
            ("CommandSpecifier", 0, 8, False, 1, 0, 255, "", recv),
            ("Index", 8, 16, False, 1, 0, 65535, "", recv),
            ("SubIndex", 24, 8, False, 1, 0, 255, "", recv),
            ("Data", 32, 32, False, 1, 0, 4294967295, "", recv),
        ], comment=f"Default SDO of node {node} ({'client to server' if tx == 'Master' else 'server to client'}); "
           "the multiplexer and data of an initiate or abort frame (segments carry 7 data bytes from byte 1)")


for j in range(1, JOINTS + 1):
    sdo(j, f"Drive{j}", f"J{j}")
sdo(FT_NODE, "FTSensor", "FT")
msg(0x180 + FT_NODE, "TPDO1_FT", 20, "FTSensor", [
    ("ForceX", 0, 24, True, 1e-3, i24[0] * 1e-3, i24[1] * 1e-3, "N", "Master"),
    ("ForceY", 24, 24, True, 1e-3, i24[0] * 1e-3, i24[1] * 1e-3, "N", "Master"),
    ("ForceZ", 48, 24, True, 1e-3, i24[0] * 1e-3, i24[1] * 1e-3, "N", "Master"),
    ("TorqueX", 72, 24, True, 1e-4, i24[0] * 1e-4, i24[1] * 1e-4, "N.m", "Master"),
    ("TorqueY", 96, 24, True, 1e-4, i24[0] * 1e-4, i24[1] * 1e-4, "N.m", "Master"),
    ("TorqueZ", 120, 24, True, 1e-4, i24[0] * 1e-4, i24[1] * 1e-4, "N.m", "Master"),
    ("Status", 144, 8, False, 1, 0, 1, "", "Master"),
    ("Counter", 152, 8, False, 1, 0, 255, "", "Master"),
], fd=True, comment="Wrench of the F/T sensor node (sensor frame)")
msg(0x080 + FT_NODE, "EMCY_FT", 8, "FTSensor", [
    ("ErrorCode", 0, 16, False, 1, 0, 65535, "", "Master"),
    ("ErrorRegister", 16, 8, False, 1, 0, 255, "", "Master"),
    ("Manufacturer", 24, 40, False, 1, 0, 1099511627775, "", "Master"),
], comment="Emergency of the F/T node")
msg(0x700 + FT_NODE, "HEARTBEAT_FT", 1, "FTSensor", [("NmtState", 0, 8, False, 1, 0, 127, "", "Master")],
    comment="Heartbeat of the F/T node")
msg(0x700 + 0x7F, "HEARTBEAT_MASTER", 1, "Master", [("NmtState", 0, 8, False, 1, 0, 127, "", "Vector__XXX")],
    comment="Heartbeat of a master with node id 0x7F (the drives' heartbeat consumer, object 0x1016)")
vals.append((0x700 + 0x7F, "NmtState", [(0, "BootUp"), (4, "Stopped"), (5, "Operational"), (0x7F, "PreOperational")]))
vals.append((0x700 + FT_NODE, "NmtState", [(0, "BootUp"), (4, "Stopped"), (5, "Operational"), (0x7F, "PreOperational")]))

for cob, c in comments:
    w(f'CM_ BO_ {cob} "{c}";\n')
w('BA_DEF_ BO_ "VFrameFormat" ENUM "StandardCAN","ExtendedCAN","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","StandardCAN_FD","ExtendedCAN_FD";\n')
w('BA_DEF_ BU_ "NodeLayerModules" STRING ;\nBA_DEF_ "BusType" STRING ;\n')
w('BA_DEF_DEF_ "VFrameFormat" "StandardCAN";\nBA_DEF_DEF_ "NodeLayerModules" "";\nBA_DEF_DEF_ "BusType" "CAN FD";\n')
w('BA_ "BusType" "CAN FD";\n')
for cob in fd_ids:
    w(f'BA_ "VFrameFormat" BO_ {cob} 14;\n')
for cob, sig, table in vals:
    w(f"VAL_ {cob} {sig} " + " ".join(f'{v} "{n}"' for v, n in table) + " ;\n")
print("".join(out), end="")
