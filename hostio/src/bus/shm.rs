//! A CAN bus in shared memory, for machines without CAN.
//!
//! A file `/dev/shm/tandem-bus-NAME` holds a header and a ring of
//! [`CAPACITY`] frame slots. Every attached process maps it. Sending claims
//! the next sequence number `p` with one `fetch_add` on the header's `head`,
//! writes slot `p mod CAPACITY` under a seqlock (slot sequence = "writing",
//! payload words, then slot sequence = `p + 1` with release ordering) and
//! bumps a futex word to wake sleepers. Each port reads with its own cursor
//! from the `head` it saw when it attached, so every attachment sees every
//! frame sent after it attached, in one global order, like a CAN bus; a port
//! skips the frames it sent itself. All shared words are atomics, so a torn
//! read is detected (the slot sequence changed) rather than undefined.
//!
//! A reader that falls more than [`CAPACITY`] frames behind loses the
//! oldest frames and counts them ([`BusPort::lost`]). A writer that dies
//! between claiming and committing a slot leaves a hole; readers skip a hole
//! once newer frames exist and it has stayed empty for [`HOLE_TIMEOUT`].
//!
//! The all-zero file is a valid empty bus, so creation needs no
//! initialisation step that another process could observe half-done.
//!
//! The header counts the ports attached; the last port to detach (its
//! `Drop`) removes the file, so stand-alone processes on `shm:NAME` leave
//! nothing in `/dev/shm`. A process that dies without detaching leaves the
//! count up: `tandem run` removes its session's bus itself when it ends.

use super::{BusPort, PortError};
use embedded_can::{ExtendedId, Frame, Id, StandardId};
use memmap2::MmapMut;
use std::path::PathBuf;
use std::sync::atomic::{fence, AtomicU32, AtomicU64, Ordering};
use std::time::Duration;
use tandem_canopen::BusFrame;

/// Slots in the ring.
pub const CAPACITY: u64 = 4096;
/// How long a claimed but unwritten slot may block readers.
pub const HOLE_TIMEOUT: Duration = Duration::from_millis(5);
const MAGIC: u64 = 0x7461_6e64_656d_4231; // "tandemB1"
const WRITING: u64 = u64::MAX;

#[repr(C)]
struct Header {
    magic: AtomicU64,
    head: AtomicU64,
    notify: AtomicU32,
    waiters: AtomicU32,
    next_port: AtomicU32,
    /// Ports attached now; the last one to detach removes the file.
    attached: AtomicU32,
}

#[repr(C)]
struct Slot {
    seq: AtomicU64,
    meta: AtomicU64,
    data: [AtomicU64; 8],
}

const HEADER_BYTES: usize = 64;
const SLOT_BYTES: usize = std::mem::size_of::<Slot>();
const FILE_BYTES: usize = HEADER_BYTES + SLOT_BYTES * CAPACITY as usize;

/// The file backing bus `name`.
pub fn path_for(name: &str) -> PathBuf {
    PathBuf::from(format!("/dev/shm/tandem-bus-{name}"))
}

fn header_of(map: &MmapMut) -> &Header {
    // SAFETY: the map is at least FILE_BYTES long (checked in `open`) and
    // page-aligned; Header is 32 bytes of atomics (valid for any bit
    // pattern) at offset 0.
    unsafe { &*(map.as_ptr() as *const Header) }
}

fn slot_of(map: &MmapMut, seq: u64) -> &Slot {
    let i = (seq % CAPACITY) as usize;
    // SAFETY: i < CAPACITY, so the slot lies inside the FILE_BYTES-long map;
    // the offset is a multiple of 8 (HEADER_BYTES and SLOT_BYTES are), which
    // is Slot's alignment; Slot is atomics only.
    unsafe { &*(map.as_ptr().add(HEADER_BYTES + i * SLOT_BYTES) as *const Slot) }
}

/// An attachment to a shared-memory bus.
pub struct ShmPort {
    map: MmapMut,
    name: String,
    port_id: u32,
    cursor: u64,
    lost: u64,
    hole_since: Option<std::time::Instant>,
}

impl ShmPort {
    /// Attach to bus `name`, creating it if needed.
    pub fn open(name: &str) -> anyhow::Result<Self> {
        anyhow::ensure!(
            !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_'),
            "shared-memory bus name must be [A-Za-z0-9_-]+, got {name:?}"
        );
        let path = path_for(name);
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)?;
        let len = file.metadata()?.len();
        if len < FILE_BYTES as u64 {
            // Growing a file fills it with zeros: an empty bus.
            file.set_len(FILE_BYTES as u64)?;
        }
        // SAFETY: the mapping is shared with other processes, which is the
        // point; every location any process touches concurrently is accessed
        // only through the atomics of `Header` and `Slot`, never as plain memory.
        let map = unsafe { MmapMut::map_mut(&file)? };
        anyhow::ensure!(map.len() >= FILE_BYTES, "{} is too small", path.display());
        let mut port = ShmPort {
            map,
            name: name.into(),
            port_id: 0,
            cursor: 0,
            lost: 0,
            hole_since: None,
        };
        let h = port.header();
        match h
            .magic
            .compare_exchange(0, MAGIC, Ordering::AcqRel, Ordering::Acquire)
        {
            Ok(_) => {}
            Err(m) if m == MAGIC => {}
            Err(m) => anyhow::bail!(
                "{} is not a tandem bus (magic {m:#x}); remove it",
                path.display()
            ),
        }
        h.attached.fetch_add(1, Ordering::AcqRel);
        let id = h.next_port.fetch_add(1, Ordering::AcqRel).wrapping_add(1) & 0x00FF_FFFF;
        let head = h.head.load(Ordering::Acquire);
        port.port_id = id.max(1);
        port.cursor = head;
        Ok(port)
    }

    fn header(&self) -> &Header {
        header_of(&self.map)
    }

    /// Ports attached to this bus now (this one included).
    pub fn attached(&self) -> u32 {
        self.header().attached.load(Ordering::Acquire)
    }

    fn slot(&self, seq: u64) -> &Slot {
        slot_of(&self.map, seq)
    }

    fn pack_meta(frame: &BusFrame, sender: u32) -> u64 {
        let (raw, ext) = match frame.id() {
            Id::Standard(s) => (u64::from(s.as_raw()), 0u64),
            Id::Extended(e) => (u64::from(e.as_raw()), 1u64),
        };
        raw | ext << 29
            | u64::from(frame.is_fd()) << 30
            | u64::from(frame.is_remote_frame()) << 31
            | (frame.data().len() as u64 & 0xFF) << 32
            | u64::from(sender & 0x00FF_FFFF) << 40
    }

    fn unpack(meta: u64, words: &[u64; 8]) -> Option<(BusFrame, u32)> {
        let raw = (meta & 0x1FFF_FFFF) as u32;
        let ext = meta >> 29 & 1 == 1;
        let fd = meta >> 30 & 1 == 1;
        let remote = meta >> 31 & 1 == 1;
        let len = ((meta >> 32) & 0xFF) as usize;
        let sender = (meta >> 40) as u32;
        let id: Id = if ext {
            ExtendedId::new(raw)?.into()
        } else {
            StandardId::new(raw as u16)?.into()
        };
        let mut bytes = [0u8; 64];
        for (chunk, w) in bytes.chunks_exact_mut(8).zip(words) {
            chunk.copy_from_slice(&w.to_le_bytes());
        }
        let frame = if remote {
            BusFrame::new_remote(id, len)?
        } else if fd {
            BusFrame::fd(id, bytes.get(..len)?)?
        } else {
            BusFrame::new(id, bytes.get(..len)?)?
        };
        Some((frame, sender))
    }

    fn futex(word: &AtomicU32, op: i32, val: u32, timeout: Option<Duration>) {
        let ts = timeout.map(|d| libc::timespec {
            tv_sec: d.as_secs() as libc::time_t,
            tv_nsec: d.subsec_nanos() as libc::c_long,
        });
        let ts_ptr = ts
            .as_ref()
            .map_or(std::ptr::null(), |t| t as *const libc::timespec);
        // SAFETY: `word` points into the shared mapping (a 4-byte aligned
        // u32 that lives as long as `self`); FUTEX_WAIT/FUTEX_WAKE without
        // the PRIVATE flag are the cross-process futex operations and only
        // read the word. The timespec outlives the call.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                word.as_ptr(),
                op,
                val,
                ts_ptr,
                std::ptr::null::<u32>(),
                0u32,
            );
        }
    }

    /// Frames pending for this port (an upper bound: includes own frames).
    pub fn pending(&self) -> u64 {
        self.header()
            .head
            .load(Ordering::Acquire)
            .saturating_sub(self.cursor)
    }
}

impl Drop for ShmPort {
    fn drop(&mut self) {
        if self.header().attached.fetch_sub(1, Ordering::AcqRel) == 1 {
            let _ = std::fs::remove_file(path_for(&self.name));
        }
    }
}

impl BusPort for ShmPort {
    fn send(&mut self, frame: &BusFrame) -> Result<(), PortError> {
        let h = self.header();
        let p = h.head.fetch_add(1, Ordering::AcqRel);
        let slot = self.slot(p);
        slot.seq.store(WRITING, Ordering::Relaxed);
        fence(Ordering::Release);
        slot.meta
            .store(Self::pack_meta(frame, self.port_id), Ordering::Relaxed);
        let mut bytes = [0u8; 64];
        if let Some(dst) = bytes.get_mut(..frame.data().len()) {
            dst.copy_from_slice(frame.data());
        }
        for (w, chunk) in slot.data.iter().zip(bytes.chunks_exact(8)) {
            let mut b = [0u8; 8];
            b.copy_from_slice(chunk);
            w.store(u64::from_le_bytes(b), Ordering::Relaxed);
        }
        slot.seq.store(p + 1, Ordering::Release);
        h.notify.fetch_add(1, Ordering::SeqCst);
        if h.waiters.load(Ordering::SeqCst) > 0 {
            Self::futex(&h.notify, libc::FUTEX_WAKE, i32::MAX as u32, None);
        }
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<BusFrame>, PortError> {
        loop {
            let head = self.header().head.load(Ordering::Acquire);
            if self.cursor >= head {
                return Ok(None);
            }
            if head - self.cursor > CAPACITY {
                let skip_to = head - CAPACITY;
                self.lost += skip_to - self.cursor;
                self.cursor = skip_to;
            }
            let r = self.cursor;
            let slot = slot_of(&self.map, r);
            let s1 = slot.seq.load(Ordering::Acquire);
            if s1 != r + 1 {
                if s1 != WRITING && s1 > r + 1 {
                    // Overwritten by a later lap.
                    self.lost += 1;
                    self.cursor += 1;
                    continue;
                }
                // Claimed, not yet committed.
                let since = *self.hole_since.get_or_insert_with(std::time::Instant::now);
                if since.elapsed() > HOLE_TIMEOUT {
                    self.hole_since = None;
                    self.lost += 1;
                    self.cursor += 1;
                    continue;
                }
                return Ok(None);
            }
            self.hole_since = None;
            let meta = slot.meta.load(Ordering::Relaxed);
            let mut words = [0u64; 8];
            for (w, a) in words.iter_mut().zip(&slot.data) {
                *w = a.load(Ordering::Relaxed);
            }
            fence(Ordering::Acquire);
            let s2 = slot.seq.load(Ordering::Relaxed);
            self.cursor += 1;
            if s2 != s1 {
                self.lost += 1;
                continue;
            }
            match Self::unpack(meta, &words) {
                Some((_, sender)) if sender == self.port_id => continue,
                Some((frame, _)) => return Ok(Some(frame)),
                None => {
                    self.lost += 1;
                    continue;
                }
            }
        }
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), PortError> {
        let h = self.header();
        let w = h.notify.load(Ordering::SeqCst);
        if h.head.load(Ordering::Acquire) > self.cursor {
            return Ok(());
        }
        h.waiters.fetch_add(1, Ordering::SeqCst);
        Self::futex(&h.notify, libc::FUTEX_WAIT, w, Some(timeout));
        h.waiters.fetch_sub(1, Ordering::SeqCst);
        Ok(())
    }

    fn lost(&self) -> u64 {
        self.lost
    }

    fn describe(&self) -> String {
        format!("shm:{}", self.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unique(tag: &str) -> String {
        format!("test-{tag}-{}", std::process::id())
    }

    #[test]
    fn every_other_port_sees_every_frame_in_order() {
        let name = unique("order");
        let mut a = ShmPort::open(&name).unwrap();
        let mut b = ShmPort::open(&name).unwrap();
        let mut c = ShmPort::open(&name).unwrap();
        for i in 0..100u16 {
            let f = BusFrame::standard(0x100 + (i % 0x100), &[i as u8; 12]).unwrap();
            if i % 2 == 0 {
                a.send(&f).unwrap()
            } else {
                b.send(&f).unwrap()
            }
        }
        let mut seen_c = vec![];
        while let Some(f) = c.try_recv().unwrap() {
            seen_c.push(f);
        }
        assert_eq!(seen_c.len(), 100);
        for (i, f) in seen_c.iter().enumerate() {
            assert_eq!(f.standard_id(), Some(0x100 + i as u16));
            assert!(f.is_fd());
            assert_eq!(f.data(), &[i as u8; 12]);
        }
        // a sees only b's 50 frames.
        let mut n = 0;
        while let Some(f) = a.try_recv().unwrap() {
            assert_eq!(f.standard_id().unwrap() % 2, 1);
            n += 1;
        }
        assert_eq!(n, 50);
        assert_eq!(c.lost(), 0);
        let _ = std::fs::remove_file(path_for(&name));
    }

    #[test]
    fn the_last_port_to_detach_removes_the_file() {
        let name = unique("last");
        let a = ShmPort::open(&name).unwrap();
        let b = ShmPort::open(&name).unwrap();
        assert_eq!(a.attached(), 2);
        drop(a);
        assert!(path_for(&name).exists(), "b is still attached");
        assert_eq!(b.attached(), 1);
        drop(b);
        assert!(!path_for(&name).exists());
        // A new attachment starts a new, empty bus.
        let c = ShmPort::open(&name).unwrap();
        assert_eq!(c.attached(), 1);
        drop(c);
        assert!(!path_for(&name).exists());
    }

    #[test]
    fn a_slow_reader_counts_lost_frames() {
        let name = unique("lap");
        let mut a = ShmPort::open(&name).unwrap();
        let mut b = ShmPort::open(&name).unwrap();
        let total = CAPACITY + 10;
        for i in 0..total {
            a.send(&BusFrame::standard(0x181, &(i as u32).to_le_bytes()).unwrap())
                .unwrap();
        }
        let mut n = 0;
        let mut first = None;
        while let Some(f) = b.try_recv().unwrap() {
            first.get_or_insert(u32::from_le_bytes(f.data().try_into().unwrap()));
            n += 1;
        }
        assert_eq!(n + b.lost(), total);
        assert_eq!(b.lost(), 10);
        assert_eq!(first, Some(10));
        let _ = std::fs::remove_file(path_for(&name));
    }

    #[test]
    fn wait_wakes_on_send_from_another_thread() {
        let name = unique("wake");
        let mut a = ShmPort::open(&name).unwrap();
        let mut b = ShmPort::open(&name).unwrap();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            a.send(&BusFrame::standard(0x080, &[]).unwrap()).unwrap();
        });
        let start = std::time::Instant::now();
        let mut got = None;
        while got.is_none() && start.elapsed() < Duration::from_secs(5) {
            b.wait(Duration::from_secs(5)).unwrap();
            got = b.try_recv().unwrap();
        }
        t.join().unwrap();
        assert_eq!(got.and_then(|f| f.standard_id()), Some(0x080));
        let _ = std::fs::remove_file(path_for(&name));
    }
}
