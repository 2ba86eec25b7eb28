//! The object dictionaries of the simulated CANopen devices — the CiA 402
//! drives and the F/T sensor node — served by the default SDO server
//! ([`tandem_canopen::sdo::Server`]) of each node in [`super::plant`].
//!
//! Communication objects (CiA 301; reset by NMT reset communication and
//! reset node): 0x1000 device type, 0x1001 error register, 0x1008 device
//! name, 0x100A software version, 0x1016 consumer heartbeat time (one
//! entry), 0x1017 producer heartbeat time, 0x1018 identity, 0x1400–0x1403 /
//! 0x1600–0x1603 RPDO communication and mapping, 0x1800–0x1803 /
//! 0x1A00–0x1A03 TPDO communication and mapping.
//!
//! Drive objects (CiA 402; reset by NMT reset node): 0x6007 abort
//! connection option code, 0x603F error code, 0x6040 controlword, 0x6041
//! statusword, 0x6060 / 0x6061 modes of operation (8, cyclic synchronous
//! position, only), 0x6064 position actual value, 0x6065 following error
//! window, 0x606C velocity actual value, 0x6072 max torque, 0x6077 torque
//! actual value, 0x607A target position, 0x607D software position limits,
//! 0x607F max profile velocity and 0x6080 max motor speed (one value: the
//! drive's velocity limit), 0x6085 quick stop deceleration, 0x60B1 velocity
//! offset, 0x60B2 torque offset; 0x2100 (write-only) injects a fault with
//! that EMCY code. F/T objects: 0x2200 sub 1–6 the wrench, 0x2201 status,
//! 0x2202 sample counter (read-only).
//!
//! Units are the PDOs' (see `tandem_canopen`): 1 µm, 1 µm/s (offsets,
//! limits), 10 µm/s (actual velocity, INTEGER24), 0.1 N (torque offset,
//! max torque), 0.01 N (actual effort, INTEGER24), 1 µm/s² — CiA 402's
//! user-defined units, with INTEGER24 for the two actual values the TPDO
//! carries in 24 bits.
//!
//! PDO mapping follows the CiA 301 procedure in NMT pre-operational:
//! sub-index 0 to 0 (PDO disabled), entries written (each checked: the
//! object exists, is mappable in that direction, and the entry's length is
//! the object's), sub-index 0 to the number of entries. The nodes encode
//! and decode one layout per PDO, so enabling a mapping other than the
//! supported one (RPDO1 and TPDO1 as below, PDO2–4 empty) is refused with
//! abort 0x06040043 (general parameter incompatibility); more than 64 bytes
//! with 0x06040042. A PDO whose COB-ID has bit 31 set, or whose mapping is
//! disabled (sub 0 = 0), is not sent / not taken.

use tandem_canopen::sdo::{AbortCode, Dictionary, MAX_VALUE};
use tandem_canopen::{NmtState, WrenchTpdo, COB_RPDO1, COB_TPDO1};
use tandem_sim::plant::drive::Drive;

/// 0x1018 sub 1: the vendor id the simulated devices report. tandem has no
/// CiA-assigned vendor id; this value ("TDM" in ASCII) marks simulated
/// devices.
pub const VENDOR_ID: u32 = 0x0054_444D;
/// 0x1018 sub 2 of a drive.
pub const DRIVE_PRODUCT_CODE: u32 = 0x0402_0001;
/// 0x1018 sub 2 of the F/T node.
pub const FT_PRODUCT_CODE: u32 = 0x0404_0001;
/// 0x1018 sub 3 (major 1, minor 0).
pub const REVISION: u32 = 0x0001_0000;
/// 0x1000 of a drive: CiA 402 (0x192), servo drive (additional information 2).
pub const DRIVE_DEVICE_TYPE: u32 = 0x0002_0192;
/// 0x1000 of the F/T node: CiA 404 measuring device (0x194).
pub const FT_DEVICE_TYPE: u32 = tandem_canopen::DEVICE_PROFILE_404;
/// 0x6060: cyclic synchronous position mode, the only mode.
pub const MODE_CSP: i8 = 8;
/// Bit 31 of a PDO COB-ID: the PDO does not exist (is not valid).
pub const PDO_INVALID: u32 = 1 << 31;
/// Bit 30 of a PDO COB-ID: no RTR allowed.
pub const PDO_NO_RTR: u32 = 1 << 30;

/// The drive's RPDO1 mapping (the codec's).
pub const DRIVE_RPDO1: [u32; 4] = tandem_canopen::RPDO1_MAPPING;
/// The drive's TPDO1 mapping (the codec's).
pub const DRIVE_TPDO1: [u32; 4] = tandem_canopen::TPDO1_MAPPING;
/// The F/T node's TPDO1 mapping (the codec's).
pub const FT_TPDO1: [u32; 8] = tandem_canopen::WRENCH_MAPPING;

/// Which device a dictionary belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Device {
    /// A CiA 402 drive.
    Drive,
    /// The F/T sensor node.
    ForceTorque,
}

/// One PDO's communication and mapping parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pdo {
    /// Sub 1: COB-ID (bit 31 invalid, bit 30 no RTR).
    pub cob_id: u32,
    /// Sub 2: transmission type (1…240: every n-th SYNC).
    pub transmission: u8,
    /// Sub 3 (TPDO): inhibit time, 100 µs (kept, no effect on synchronous PDOs).
    pub inhibit: u16,
    /// Sub 5 (TPDO): event timer, ms (kept, no effect on synchronous PDOs).
    pub event_timer: u16,
    /// Mapping sub 0: number of mapped objects (0 = disabled).
    pub count: u8,
    /// Mapping sub 1…8.
    pub entries: [u32; 8],
}

impl Pdo {
    fn new(cob_id: u32, map: &[u32]) -> Pdo {
        let mut entries = [0u32; 8];
        for (e, m) in entries.iter_mut().zip(map) {
            *e = *m;
        }
        Pdo {
            cob_id,
            transmission: 1,
            inhibit: 0,
            event_timer: 0,
            count: map.len() as u8,
            entries,
        }
    }

    /// Valid (COB-ID bit 31 clear) and mapped (sub 0 > 0).
    pub fn active(&self) -> bool {
        self.cob_id & PDO_INVALID == 0 && self.count > 0
    }
}

/// The communication objects (0x1000–0x1FFF) of one node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Comm {
    /// The node id.
    pub node_id: u8,
    /// 0x1017: producer heartbeat time, ms (0 = off).
    pub heartbeat_ms: u16,
    /// 0x1016 sub 1: consumer heartbeat (bits 16–23 node id, 0–15 time in ms).
    pub consumer: u32,
    /// RPDO1…4 (0x1400…/0x1600…).
    pub rpdo: [Pdo; 4],
    /// TPDO1…4 (0x1800…/0x1A00…).
    pub tpdo: [Pdo; 4],
}

impl Comm {
    /// The power-on values of `device`'s communication objects.
    pub fn defaults(device: Device, node_id: u8, heartbeat_ms: u16) -> Comm {
        let id = u32::from(node_id);
        let rpdo1: &[u32] = match device {
            Device::Drive => &DRIVE_RPDO1,
            Device::ForceTorque => &[],
        };
        let tpdo1: &[u32] = match device {
            Device::Drive => &DRIVE_TPDO1,
            Device::ForceTorque => &FT_TPDO1,
        };
        let rpdo_valid = if rpdo1.is_empty() { PDO_INVALID } else { 0 };
        Comm {
            node_id,
            heartbeat_ms,
            consumer: 0,
            rpdo: [
                Pdo::new(rpdo_valid | (u32::from(COB_RPDO1) + id), rpdo1),
                Pdo::new(PDO_INVALID | (0x300 + id), &[]),
                Pdo::new(PDO_INVALID | (0x400 + id), &[]),
                Pdo::new(PDO_INVALID | (0x500 + id), &[]),
            ],
            tpdo: [
                Pdo::new(u32::from(COB_TPDO1) + id, tpdo1),
                Pdo::new(PDO_INVALID | (0x280 + id), &[]),
                Pdo::new(PDO_INVALID | (0x380 + id), &[]),
                Pdo::new(PDO_INVALID | (0x480 + id), &[]),
            ],
        }
    }

    /// The heartbeat consumer's producer node and timeout, if enabled
    /// (node id and time both non-zero).
    pub fn consumer(&self) -> Option<(u8, std::time::Duration)> {
        let node = ((self.consumer >> 16) & 0xFF) as u8;
        let ms = (self.consumer & 0xFFFF) as u64;
        (node != 0 && ms != 0).then(|| (node, std::time::Duration::from_millis(ms)))
    }

    /// TPDO1 goes out at SYNC number `sync` (1, 2, …).
    pub fn tpdo1_due(&self, sync: u64) -> bool {
        let p = &self.tpdo[0];
        p.active() && sync.is_multiple_of(u64::from(p.transmission.max(1)))
    }

    /// RPDO1 is taken.
    pub fn rpdo1_active(&self) -> bool {
        self.rpdo[0].active()
    }
}

/// Access of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    Ro,
    Rw,
    Wo,
}

/// In which PDO direction an object may be mapped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Map {
    No,
    Rx,
    Tx,
}

#[derive(Debug, Clone, Copy)]
struct Info {
    len: usize,
    access: Access,
    map: Map,
}

const fn info(len: usize, access: Access, map: Map) -> Info {
    Info { len, access, map }
}

const DRIVE_NAME: &str = "tandem CiA 402 drive (simulated)";
const FT_NAME: &str = "tandem F/T sensor (simulated)";
const SW_VERSION: &str = env!("CARGO_PKG_VERSION");

fn entry(device: Device, index: u16, sub: u8) -> Result<Info, AbortCode> {
    use Access::*;
    let only0 = |i: Info| {
        if sub == 0 {
            Ok(i)
        } else {
            Err(AbortCode::NO_SUBINDEX)
        }
    };
    match (device, index) {
        (_, 0x1000) => only0(info(4, Ro, Map::No)),
        (_, 0x1001) => only0(info(1, Ro, Map::No)),
        (Device::Drive, 0x1008) => only0(info(DRIVE_NAME.len(), Ro, Map::No)),
        (Device::ForceTorque, 0x1008) => only0(info(FT_NAME.len(), Ro, Map::No)),
        (_, 0x100A) => only0(info(SW_VERSION.len(), Ro, Map::No)),
        (_, 0x1016) => match sub {
            0 => Ok(info(1, Ro, Map::No)),
            1 => Ok(info(4, Rw, Map::No)),
            _ => Err(AbortCode::NO_SUBINDEX),
        },
        (_, 0x1017) => only0(info(2, Rw, Map::No)),
        (_, 0x1018) => match sub {
            0 => Ok(info(1, Ro, Map::No)),
            1..=4 => Ok(info(4, Ro, Map::No)),
            _ => Err(AbortCode::NO_SUBINDEX),
        },
        (_, 0x1400..=0x1403) => match sub {
            0 => Ok(info(1, Ro, Map::No)),
            1 => Ok(info(4, Rw, Map::No)),
            2 => Ok(info(1, Rw, Map::No)),
            _ => Err(AbortCode::NO_SUBINDEX),
        },
        (_, 0x1800..=0x1803) => match sub {
            0 => Ok(info(1, Ro, Map::No)),
            1 => Ok(info(4, Rw, Map::No)),
            2 => Ok(info(1, Rw, Map::No)),
            3 | 5 => Ok(info(2, Rw, Map::No)),
            _ => Err(AbortCode::NO_SUBINDEX),
        },
        (_, 0x1600..=0x1603 | 0x1A00..=0x1A03) => match sub {
            0 => Ok(info(1, Rw, Map::No)),
            1..=8 => Ok(info(4, Rw, Map::No)),
            _ => Err(AbortCode::NO_SUBINDEX),
        },
        (Device::Drive, 0x6007) => only0(info(2, Rw, Map::No)),
        (Device::Drive, 0x603F) => only0(info(2, Ro, Map::No)),
        (Device::Drive, 0x6040) => only0(info(2, Rw, Map::Rx)),
        (Device::Drive, 0x6041) => only0(info(2, Ro, Map::Tx)),
        (Device::Drive, 0x6060) => only0(info(1, Rw, Map::No)),
        (Device::Drive, 0x6061) => only0(info(1, Ro, Map::Tx)),
        (Device::Drive, 0x6064) => only0(info(4, Ro, Map::Tx)),
        (Device::Drive, 0x6065) => only0(info(4, Rw, Map::No)),
        (Device::Drive, 0x606C) => only0(info(3, Ro, Map::Tx)),
        (Device::Drive, 0x6072) => only0(info(2, Rw, Map::No)),
        (Device::Drive, 0x6077) => only0(info(3, Ro, Map::Tx)),
        (Device::Drive, 0x607A) => only0(info(4, Rw, Map::Rx)),
        (Device::Drive, 0x607D) => match sub {
            0 => Ok(info(1, Ro, Map::No)),
            1 | 2 => Ok(info(4, Rw, Map::No)),
            _ => Err(AbortCode::NO_SUBINDEX),
        },
        (Device::Drive, 0x607F | 0x6080 | 0x6085) => only0(info(4, Rw, Map::No)),
        (Device::Drive, 0x60B1) => only0(info(4, Rw, Map::Rx)),
        (Device::Drive, 0x60B2) => only0(info(2, Rw, Map::Rx)),
        (Device::Drive, 0x2100) => only0(info(2, Wo, Map::No)),
        (Device::ForceTorque, 0x2200) => match sub {
            0 => Ok(info(1, Ro, Map::No)),
            1..=6 => Ok(info(3, Ro, Map::Tx)),
            _ => Err(AbortCode::NO_SUBINDEX),
        },
        (Device::ForceTorque, 0x2201 | 0x2202) => only0(info(1, Ro, Map::Tx)),
        _ => Err(AbortCode::NO_OBJECT),
    }
}

/// The application objects of a drive that are not the drive model's own
/// state (reset by NMT reset node).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveObjects {
    /// 0x6007: abort connection option code (0 no action, 1 fault,
    /// 2 disable voltage, 3 quick stop). Default 1.
    pub abort_option: i16,
}

impl Default for DriveObjects {
    fn default() -> Self {
        DriveObjects { abort_option: 1 }
    }
}

/// One node's dictionary as the SDO server sees it: the node's objects and
/// the device state behind them.
pub struct Objects<'a> {
    /// Which device.
    pub device: Device,
    /// Its communication objects.
    pub comm: &'a mut Comm,
    /// Its NMT state (PDO mapping, COB-IDs and 0x6060 are writable in
    /// pre-operational only).
    pub nmt: NmtState,
    /// The drive (drives only).
    pub drive: Option<&'a mut Drive>,
    /// The drive's other application objects (drives only).
    pub app: Option<&'a mut DriveObjects>,
    /// The latest wrench sample (F/T node only).
    pub wrench: Option<WrenchTpdo>,
}

fn um(x: f64) -> i64 {
    (x * 1e6).round() as i64
}

fn sat_i32(v: i64) -> i32 {
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

fn i24_bytes(v: f64, scale: f64) -> [u8; 3] {
    let q = ((v / scale).round() as i64).clamp(-(1 << 23), (1 << 23) - 1) as i32;
    let [a, b, c, _] = q.to_le_bytes();
    [a, b, c]
}

fn bytes_u32(d: &[u8]) -> u32 {
    let mut b = [0u8; 4];
    for (x, y) in b.iter_mut().zip(d) {
        *x = *y;
    }
    u32::from_le_bytes(b)
}

fn bytes_i32(d: &[u8]) -> i32 {
    bytes_u32(d) as i32
}

fn bytes_u16(d: &[u8]) -> u16 {
    bytes_u32(d) as u16
}

fn bytes_i16(d: &[u8]) -> i16 {
    bytes_u16(d) as i16
}

impl Objects<'_> {
    fn pdo(&self, index: u16) -> Option<&Pdo> {
        match index {
            0x1400..=0x1403 | 0x1600..=0x1603 => self.comm.rpdo.get(usize::from(index & 3)),
            0x1800..=0x1803 | 0x1A00..=0x1A03 => self.comm.tpdo.get(usize::from(index & 3)),
            _ => None,
        }
    }

    fn pdo_mut(&mut self, index: u16) -> Option<&mut Pdo> {
        match index {
            0x1400..=0x1403 | 0x1600..=0x1603 => self.comm.rpdo.get_mut(usize::from(index & 3)),
            0x1800..=0x1803 | 0x1A00..=0x1A03 => self.comm.tpdo.get_mut(usize::from(index & 3)),
            _ => None,
        }
    }

    /// The mapping `device` supports for PDO `index` (a mapping index).
    fn supported_mapping(&self, index: u16) -> &'static [u32] {
        match (self.device, index) {
            (Device::Drive, 0x1600) => &DRIVE_RPDO1,
            (Device::Drive, 0x1A00) => &DRIVE_TPDO1,
            (Device::ForceTorque, 0x1A00) => &FT_TPDO1,
            _ => &[],
        }
    }

    /// The default COB-ID (without bits 30–31) of PDO communication object `index`.
    fn default_cob(&self, index: u16) -> u32 {
        let n = u32::from(self.comm.node_id);
        let k = u32::from(index & 3);
        if (0x1400..=0x1403).contains(&index) {
            0x200 + 0x100 * k + n
        } else {
            0x180 + 0x100 * k + n
        }
    }

    fn value(&self, index: u16, sub: u8, out: &mut [u8; MAX_VALUE]) -> Result<usize, AbortCode> {
        let mut put = |b: &[u8]| -> usize {
            for (o, v) in out.iter_mut().zip(b) {
                *o = *v;
            }
            b.len().min(MAX_VALUE)
        };
        let drive = self.drive.as_deref();
        let d = || drive.ok_or(AbortCode::NO_OBJECT);
        Ok(match index {
            0x1000 => put(&match self.device {
                Device::Drive => DRIVE_DEVICE_TYPE,
                Device::ForceTorque => FT_DEVICE_TYPE,
            }
            .to_le_bytes()),
            0x1001 => {
                let err = match (self.device, drive) {
                    (Device::Drive, Some(d)) => d.last_fault() != 0,
                    _ => self.wrench.is_some_and(|w| w.status != 0),
                };
                put(&[u8::from(err)])
            }
            0x1008 => put(match self.device {
                Device::Drive => DRIVE_NAME.as_bytes(),
                Device::ForceTorque => FT_NAME.as_bytes(),
            }),
            0x100A => put(SW_VERSION.as_bytes()),
            0x1016 if sub == 0 => put(&[1]),
            0x1016 => put(&self.comm.consumer.to_le_bytes()),
            0x1017 => put(&self.comm.heartbeat_ms.to_le_bytes()),
            0x1018 => put(&match sub {
                0 => return Ok(put(&[4])),
                1 => VENDOR_ID,
                2 => match self.device {
                    Device::Drive => DRIVE_PRODUCT_CODE,
                    Device::ForceTorque => FT_PRODUCT_CODE,
                },
                3 => REVISION,
                _ => u32::from(self.comm.node_id),
            }
            .to_le_bytes()),
            0x1400..=0x1403 | 0x1800..=0x1803 => {
                let p = self.pdo(index).ok_or(AbortCode::NO_OBJECT)?;
                match sub {
                    0 => put(&[if index < 0x1800 { 2 } else { 5 }]),
                    1 => put(&p.cob_id.to_le_bytes()),
                    2 => put(&[p.transmission]),
                    3 => put(&p.inhibit.to_le_bytes()),
                    _ => put(&p.event_timer.to_le_bytes()),
                }
            }
            0x1600..=0x1603 | 0x1A00..=0x1A03 => {
                let p = self.pdo(index).ok_or(AbortCode::NO_OBJECT)?;
                match sub {
                    0 => put(&[p.count]),
                    s => put(&p
                        .entries
                        .get(usize::from(s) - 1)
                        .copied()
                        .unwrap_or(0)
                        .to_le_bytes()),
                }
            }
            0x6007 => put(&self
                .app
                .as_deref()
                .map_or(1, |a| a.abort_option)
                .to_le_bytes()),
            0x603F => put(&d()?.last_fault().to_le_bytes()),
            0x6040 => put(&d()?.controlword().to_le_bytes()),
            0x6041 => put(&d()?.tpdo().statusword.to_le_bytes()),
            0x6060 | 0x6061 => put(&MODE_CSP.to_le_bytes()),
            0x6064 => put(&sat_i32(um(d()?.position())).to_le_bytes()),
            0x6065 => put(&(um(d()?.params.following_error_limit).max(0) as u32).to_le_bytes()),
            0x606C => put(&i24_bytes(d()?.velocity(), tandem_canopen::VELOCITY_SCALE)),
            0x6072 => put(
                &((d()?.params.max_effort / tandem_canopen::TORQUE_OFFSET_SCALE)
                    .round()
                    .clamp(0.0, 65535.0) as u16)
                    .to_le_bytes(),
            ),
            0x6077 => put(&i24_bytes(d()?.effort(), tandem_canopen::EFFORT_SCALE)),
            0x607A => put(&sat_i32(um(d()?.target())).to_le_bytes()),
            0x607D => {
                let [lo, hi] = d()?.params.position_limits;
                match sub {
                    0 => put(&[2]),
                    1 => put(&sat_i32(um(lo)).to_le_bytes()),
                    _ => put(&sat_i32(um(hi)).to_le_bytes()),
                }
            }
            0x607F | 0x6080 => put(&(um(d()?.params.max_velocity).max(0) as u32).to_le_bytes()),
            0x6085 => put(&(um(d()?.params.quick_stop_deceleration).max(0) as u32).to_le_bytes()),
            0x60B1 => put(&sat_i32(um(d()?.velocity_offset())).to_le_bytes()),
            0x60B2 => put(
                &((d()?.torque_offset() / tandem_canopen::TORQUE_OFFSET_SCALE)
                    .round()
                    .clamp(-32768.0, 32767.0) as i16)
                    .to_le_bytes(),
            ),
            0x2200 => {
                if sub == 0 {
                    return Ok(put(&[6]));
                }
                let w = self.wrench.unwrap_or_default();
                let a = w.wrench.to_array();
                let k = usize::from(sub) - 1;
                let scale = if k < 3 {
                    tandem_canopen::FORCE_SCALE
                } else {
                    tandem_canopen::TORQUE_SCALE
                };
                put(&i24_bytes(a.get(k).copied().unwrap_or(0.0), scale))
            }
            0x2201 => put(&[self.wrench.map_or(0, |w| w.status)]),
            0x2202 => put(&[self.wrench.map_or(0, |w| w.counter)]),
            _ => return Err(AbortCode::NO_OBJECT),
        })
    }

    /// Check one mapping entry against the dictionary: the object exists,
    /// is mappable in this PDO's direction, and the length is the object's.
    fn check_mapping_entry(&self, map_index: u16, mapped: u32) -> Result<(), AbortCode> {
        let index = (mapped >> 16) as u16;
        let sub = ((mapped >> 8) & 0xFF) as u8;
        let bits = (mapped & 0xFF) as usize;
        let i = entry(self.device, index, sub)?;
        let dir = if map_index < 0x1A00 { Map::Rx } else { Map::Tx };
        if i.map != dir || i.len * 8 != bits {
            return Err(AbortCode::NOT_MAPPABLE);
        }
        Ok(())
    }

    fn store(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        let preop = self.nmt == NmtState::PreOperational;
        match index {
            0x1016 => self.comm.consumer = bytes_u32(data),
            0x1017 => self.comm.heartbeat_ms = bytes_u16(data),
            0x1400..=0x1403 | 0x1800..=0x1803 => {
                let default_cob = self.default_cob(index);
                let tpdo = index >= 0x1800;
                let p = self.pdo_mut(index).ok_or(AbortCode::NO_OBJECT)?;
                match sub {
                    1 => {
                        let v = bytes_u32(data);
                        // The CAN-ID is fixed (bits 0–28 as by default);
                        // bits 31 (valid) and 30 (RTR) may change.
                        if v & 0x3FFF_FFFF != default_cob {
                            return Err(AbortCode::INVALID_VALUE);
                        }
                        p.cob_id = v;
                    }
                    2 => {
                        let t = data.first().copied().unwrap_or(0);
                        // Synchronous only: every 1…240 SYNCs (TPDO); 0…240 (RPDO).
                        if t > 240 || (tpdo && t == 0) {
                            return Err(AbortCode::INVALID_VALUE);
                        }
                        p.transmission = t;
                    }
                    3 => p.inhibit = bytes_u16(data),
                    _ => p.event_timer = bytes_u16(data),
                }
            }
            0x1600..=0x1603 | 0x1A00..=0x1A03 => {
                if !preop {
                    return Err(AbortCode::DEVICE_STATE);
                }
                let supported = self.supported_mapping(index);
                let current = *self.pdo(index).ok_or(AbortCode::NO_OBJECT)?;
                if sub == 0 {
                    let n = data.first().copied().unwrap_or(0);
                    if n > 8 {
                        return Err(AbortCode::VALUE_TOO_HIGH);
                    }
                    if n > 0 {
                        let entries = current.entries.get(..usize::from(n)).unwrap_or(&[]);
                        let mut bits = 0usize;
                        for e in entries {
                            self.check_mapping_entry(index, *e)?;
                            bits += (*e & 0xFF) as usize;
                        }
                        if bits > 64 * 8 {
                            return Err(AbortCode::PDO_LENGTH);
                        }
                        if entries != supported {
                            return Err(AbortCode::INCOMPATIBLE);
                        }
                    }
                    if let Some(p) = self.pdo_mut(index) {
                        p.count = n;
                    }
                } else {
                    if current.count != 0 {
                        // CiA 301: disable the mapping (sub 0 = 0) first.
                        return Err(AbortCode::UNSUPPORTED_ACCESS);
                    }
                    let e = bytes_u32(data);
                    self.check_mapping_entry(index, e)?;
                    if let Some(slot) = self
                        .pdo_mut(index)
                        .and_then(|p| p.entries.get_mut(usize::from(sub) - 1))
                    {
                        *slot = e;
                    }
                }
            }
            0x6007 => {
                let v = bytes_i16(data);
                match v {
                    0..=3 => {
                        if let Some(a) = self.app.as_deref_mut() {
                            a.abort_option = v;
                        }
                    }
                    v if v < 0 => return Err(AbortCode::VALUE_TOO_LOW),
                    _ => return Err(AbortCode::VALUE_TOO_HIGH),
                }
            }
            0x2100 => {
                let code = bytes_u16(data);
                if code == 0 {
                    return Err(AbortCode::INVALID_VALUE);
                }
                // Taken at the next SYNC, like a fault the drive detects.
                self.drive
                    .as_deref_mut()
                    .ok_or(AbortCode::NO_OBJECT)?
                    .inject_fault(code);
            }
            0x6060 => {
                if data.first().map(|b| *b as i8) != Some(MODE_CSP) {
                    return Err(AbortCode::INVALID_VALUE);
                }
            }
            _ => return self.store_drive(index, sub, data),
        }
        Ok(())
    }

    fn store_drive(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        let d = self.drive.as_deref_mut().ok_or(AbortCode::NO_OBJECT)?;
        let p = d.params;
        let [lo, hi] = p.position_limits;
        let pos = |v: i32| f64::from(v) * 1e-6;
        match index {
            0x6040 => d.set_controlword(bytes_u16(data)),
            0x607A => {
                let t = pos(bytes_i32(data));
                if t > hi {
                    return Err(AbortCode::VALUE_TOO_HIGH);
                }
                if t < lo {
                    return Err(AbortCode::VALUE_TOO_LOW);
                }
                d.set_target(t);
            }
            0x60B1 => {
                let v = pos(bytes_i32(data));
                if v.abs() > p.max_velocity {
                    return Err(if v > 0.0 {
                        AbortCode::VALUE_TOO_HIGH
                    } else {
                        AbortCode::VALUE_TOO_LOW
                    });
                }
                d.set_velocity_offset(v);
            }
            0x60B2 => {
                let t = f64::from(bytes_i16(data)) * tandem_canopen::TORQUE_OFFSET_SCALE;
                if t.abs() > p.max_effort {
                    return Err(if t > 0.0 {
                        AbortCode::VALUE_TOO_HIGH
                    } else {
                        AbortCode::VALUE_TOO_LOW
                    });
                }
                d.set_torque_offset(t);
            }
            0x6065 => {
                let v = bytes_u32(data);
                if v == 0 || v > i32::MAX as u32 {
                    return Err(AbortCode::INVALID_VALUE);
                }
                d.params.following_error_limit = f64::from(v) * 1e-6;
            }
            0x6072 => {
                let v = bytes_u16(data);
                if v == 0 {
                    return Err(AbortCode::VALUE_TOO_LOW);
                }
                d.params.max_effort = f64::from(v) * tandem_canopen::TORQUE_OFFSET_SCALE;
            }
            0x607D => {
                let v = pos(bytes_i32(data));
                let (new_lo, new_hi) = if sub == 1 { (v, hi) } else { (lo, v) };
                if new_hi < new_lo {
                    return Err(AbortCode::MAX_BELOW_MIN);
                }
                d.params.position_limits = [new_lo, new_hi];
            }
            0x607F | 0x6080 => {
                let v = bytes_u32(data);
                if v == 0 || v > i32::MAX as u32 {
                    return Err(AbortCode::INVALID_VALUE);
                }
                d.params.max_velocity = f64::from(v) * 1e-6;
            }
            0x6085 => {
                let v = bytes_u32(data);
                if v == 0 || v > i32::MAX as u32 {
                    return Err(AbortCode::INVALID_VALUE);
                }
                d.params.quick_stop_deceleration = f64::from(v) * 1e-6;
            }
            _ => return Err(AbortCode::READ_ONLY),
        }
        Ok(())
    }
}

impl Dictionary for Objects<'_> {
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8; MAX_VALUE]) -> Result<usize, AbortCode> {
        let i = entry(self.device, index, sub)?;
        if i.access == Access::Wo {
            return Err(AbortCode::WRITE_ONLY);
        }
        self.value(index, sub, buf)
    }

    fn check_write(&mut self, index: u16, sub: u8, len: Option<usize>) -> Result<(), AbortCode> {
        let i = entry(self.device, index, sub)?;
        if i.access == Access::Ro {
            return Err(AbortCode::READ_ONLY);
        }
        match len {
            Some(l) if l > i.len => Err(AbortCode::LENGTH_TOO_HIGH),
            Some(l) if l < i.len => Err(AbortCode::LENGTH_TOO_LOW),
            _ => Ok(()),
        }
    }

    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        self.check_write(index, sub, Some(data.len()))?;
        self.store(index, sub, data)
    }
}
