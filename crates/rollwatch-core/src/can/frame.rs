//! A classic CAN frame with its receive time: what every adapter (socket, candump log,
//! simulator) hands to the core.

use core::fmt;

/// CAN_EFF_FLAG, CAN_RTR_FLAG, CAN_ERR_FLAG of `linux/can.h`.
pub const EFF_FLAG: u32 = 0x8000_0000;
pub const RTR_FLAG: u32 = 0x4000_0000;
pub const ERR_FLAG: u32 = 0x2000_0000;
/// Error class bits of an error frame's id (`linux/can/error.h`).
pub const ERR_MASK: u32 = 0x1FFF_FFFF;
pub const ERR_CRTL: u32 = 0x0000_0004;
pub const ERR_PROT: u32 = 0x0000_0008;
pub const ERR_BUSOFF: u32 = 0x0000_0040;
pub const ERR_BUSERROR: u32 = 0x0000_0080;
pub const ERR_RESTARTED: u32 = 0x0000_0100;

/// What a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    Data,
    /// Remote transmission request: carries a DLC but no data.
    Remote,
    /// Controller or bus error report; the id holds the error class bits.
    Error,
}

/// A classic CAN frame (up to 8 data bytes) and when it was received.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    /// 11- or 29-bit identifier; for error frames the error class bits.
    pub id: u32,
    /// 29-bit (extended) identifier.
    pub extended: bool,
    pub kind: FrameKind,
    /// Data length (0..=8); for remote frames the requested length.
    pub len: u8,
    pub data: [u8; 8],
    /// Receive time, ns since the Unix epoch (kernel SO_TIMESTAMPNS or the log's).
    pub t_ns: i64,
}

impl Frame {
    /// A data frame; `None` if the id does not fit or there are more than 8 bytes.
    pub fn data(id: u32, extended: bool, bytes: &[u8], t_ns: i64) -> Option<Frame> {
        let max_id = if extended { 0x1FFF_FFFF } else { 0x7FF };
        if id > max_id || bytes.len() > 8 {
            return None;
        }
        let mut data = [0u8; 8];
        data[..bytes.len()].copy_from_slice(bytes);
        Some(Frame {
            id,
            extended,
            kind: FrameKind::Data,
            len: bytes.len() as u8,
            data,
            t_ns,
        })
    }

    /// When it was received (or recorded), as the core's [`Timestamp`].
    ///
    /// [`Timestamp`]: crate::time::Timestamp
    #[inline]
    pub fn timestamp(&self) -> crate::time::Timestamp {
        crate::time::Timestamp::from_ns(self.t_ns)
    }

    /// The data bytes actually carried.
    #[inline]
    pub fn payload(&self) -> &[u8] {
        match self.kind {
            FrameKind::Remote => &[],
            _ => &self.data[..usize::from(self.len.min(8))],
        }
    }

    /// The id as Linux's `can_id` word, with the EFF/RTR/ERR flags.
    pub fn can_id_word(&self) -> u32 {
        let mut w = self.id;
        if self.extended {
            w |= EFF_FLAG;
        }
        match self.kind {
            FrameKind::Data => {}
            FrameKind::Remote => w |= RTR_FLAG,
            FrameKind::Error => w = (self.id & ERR_MASK) | ERR_FLAG,
        }
        w
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Frame({:?} ", self.kind)?;
        if self.extended {
            write!(f, "{:08X}", self.id)?;
        } else {
            write!(f, "{:03X}", self.id)?;
        }
        write!(f, "#")?;
        for b in self.payload() {
            write!(f, "{b:02X}")?;
        }
        write!(f, " t={}ns)", self.t_ns)
    }
}
