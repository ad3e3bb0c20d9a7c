//! The wire-format cursor: varints, fixed-width values, length-delimited bodies, typed field
//! readers that insist on the declared wire type, and prost's recursion limit.

use super::super::locate::{RECURSION_LIMIT, skip_unknown};

/// A structural fault (the words of [`WireFault::Malformed`]).
#[derive(Debug)]
pub(super) struct Malformed(pub(super) &'static str);

pub(super) type WireResult<T> = Result<T, Malformed>;

pub(super) const VARINT: u8 = 0;
pub(super) const FIXED64: u8 = 1;
pub(super) const LEN: u8 = 2;
pub(super) const START_GROUP: u8 = 3;
pub(super) const END_GROUP: u8 = 4;
pub(super) const FIXED32: u8 = 5;

const TRUNCATED: Malformed = Malformed("a value runs past the end of its message");
const WRONG_WIRE_TYPE: Malformed = Malformed("a field with another wire type than declared");

/// A cursor over one message's bytes.
pub(super) struct WireCursor<'a> {
    pub(super) b: &'a [u8],
    pub(super) pos: usize,
    /// What is left of prost's recursion limit for messages and groups below this one.
    budget: u32,
}

impl<'a> WireCursor<'a> {
    pub(super) fn new(b: &'a [u8]) -> Self {
        WireCursor {
            b,
            pos: 0,
            budget: RECURSION_LIMIT,
        }
    }

    #[inline]
    pub(super) fn more(&self) -> bool {
        self.pos < self.b.len()
    }

    /// LEB128, at most 10 bytes, the 10th at most 1 (prost's overflow rule). Keys and most
    /// lengths and values are one byte: that case is small enough to inline at every call.
    #[inline]
    pub(super) fn varint(&mut self) -> WireResult<u64> {
        if let Some(&byte) = self.b.get(self.pos)
            && byte < 0x80
        {
            self.pos += 1;
            return Ok(u64::from(byte));
        }
        self.longer_varint()
    }

    #[inline(never)]
    fn longer_varint(&mut self) -> WireResult<u64> {
        let mut v = 0u64;
        for i in 0..10 {
            let byte = *self.b.get(self.pos).ok_or(TRUNCATED)?;
            self.pos += 1;
            v |= u64::from(byte & 0x7f) << (7 * i);
            if byte < 0x80 {
                if i == 9 && byte > 1 {
                    return Err(Malformed("a varint that overflows 64 bits"));
                }
                return Ok(v);
            }
        }
        Err(Malformed("a varint longer than 10 bytes"))
    }

    /// (field number, wire type) of the next field.
    #[inline]
    pub(super) fn key(&mut self) -> WireResult<(u32, u8)> {
        let k = self.varint()?;
        if k > u64::from(u32::MAX) {
            return Err(Malformed("a field key out of range"));
        }
        let wt = (k & 7) as u8;
        let tag = (k as u32) >> 3;
        if tag == 0 {
            return Err(Malformed("field number 0"));
        }
        if wt > FIXED32 {
            return Err(Malformed("an invalid wire type"));
        }
        Ok((tag, wt))
    }

    #[inline]
    pub(super) fn take(&mut self, n: usize) -> WireResult<&'a [u8]> {
        if self.b.len() - self.pos < n {
            return Err(TRUNCATED);
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    #[inline]
    pub(super) fn f64(&mut self) -> WireResult<f64> {
        let s = self.take(8)?;
        Ok(le64(s, 0))
    }

    #[inline]
    pub(super) fn f32(&mut self) -> WireResult<f32> {
        let s = self.take(4)?;
        Ok(le32(s, 0))
    }

    #[inline]
    pub(super) fn bytes(&mut self) -> WireResult<&'a [u8]> {
        let n = self.varint()?;
        if n > (self.b.len() - self.pos) as u64 {
            return Err(TRUNCATED);
        }
        self.take(n as usize)
    }

    /// Steps over an unknown field whose key was just read, as prost does (groups through
    /// the locator's walk, which follows prost's `skip_field`).
    #[inline]
    pub(super) fn skip(&mut self, tag: u32, wt: u8) -> WireResult<()> {
        match wt {
            VARINT => self.varint().map(|_| ()),
            FIXED64 => self.take(8).map(|_| ()),
            LEN => self.bytes().map(|_| ()),
            FIXED32 => self.take(4).map(|_| ()),
            START_GROUP | END_GROUP => skip_unknown(self.b, &mut self.pos, tag, wt, self.budget)
                .map_err(|_| Malformed("an unknown group that does not end as it should")),
            _ => Err(Malformed("an invalid wire type")),
        }
    }

    // Typed field readers: the wire type must be the declared one.

    #[inline]
    pub(super) fn double(&mut self, wt: u8) -> WireResult<f64> {
        if wt != FIXED64 {
            return Err(WRONG_WIRE_TYPE);
        }
        self.f64()
    }

    #[inline]
    pub(super) fn float(&mut self, wt: u8) -> WireResult<f32> {
        if wt != FIXED32 {
            return Err(WRONG_WIRE_TYPE);
        }
        self.f32()
    }

    #[inline]
    pub(super) fn int32(&mut self, wt: u8) -> WireResult<i32> {
        if wt != VARINT {
            return Err(WRONG_WIRE_TYPE);
        }
        Ok(self.varint()? as i32)
    }

    #[inline]
    pub(super) fn int64(&mut self, wt: u8) -> WireResult<i64> {
        if wt != VARINT {
            return Err(WRONG_WIRE_TYPE);
        }
        Ok(self.varint()? as i64)
    }

    #[inline]
    pub(super) fn boolean(&mut self, wt: u8) -> WireResult<bool> {
        if wt != VARINT {
            return Err(WRONG_WIRE_TYPE);
        }
        Ok(self.varint()? != 0)
    }

    /// A nested message: one level of the recursion limit.
    #[inline]
    pub(super) fn message(&mut self, wt: u8) -> WireResult<WireCursor<'a>> {
        if wt != LEN {
            return Err(WRONG_WIRE_TYPE);
        }
        if self.budget == 0 {
            return Err(Malformed("messages nested deeper than the recursion limit"));
        }
        Ok(WireCursor {
            b: self.bytes()?,
            pos: 0,
            budget: self.budget - 1,
        })
    }

    /// One occurrence of a repeated double (packed or not).
    pub(super) fn doubles(&mut self, wt: u8, out: &mut Vec<f64>) -> WireResult<()> {
        match wt {
            LEN => {
                let s = self.bytes()?;
                if !s.len().is_multiple_of(8) {
                    return Err(Malformed(
                        "packed doubles whose length is not a multiple of 8",
                    ));
                }
                out.extend(s.chunks_exact(8).map(|c| le64(c, 0)));
                Ok(())
            }
            FIXED64 => {
                out.push(self.f64()?);
                Ok(())
            }
            _ => Err(WRONG_WIRE_TYPE),
        }
    }

    /// One occurrence of a repeated varint field (packed or not), mapped by `f`.
    pub(super) fn varints<T>(
        &mut self,
        wt: u8,
        out: &mut Vec<T>,
        f: fn(u64) -> T,
    ) -> WireResult<()> {
        match wt {
            LEN => {
                let mut s = WireCursor::new(self.bytes()?);
                while s.more() {
                    out.push(f(s.varint()?));
                }
                Ok(())
            }
            VARINT => {
                out.push(f(self.varint()?));
                Ok(())
            }
            _ => Err(WRONG_WIRE_TYPE),
        }
    }
}

pub(super) fn as_i32(v: u64) -> i32 {
    v as i32
}

pub(super) fn as_i64(v: u64) -> i64 {
    v as i64
}

#[inline]
pub(super) fn le64(b: &[u8], i: usize) -> f64 {
    f64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"))
}

#[inline]
pub(super) fn le32(b: &[u8], i: usize) -> f32 {
    f32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"))
}
