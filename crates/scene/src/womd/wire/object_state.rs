//! `ObjectState` at fixed offsets: the layouts real WOMD files use for the ~90 states of
//! every track, read without a key-by-key walk (the general walk in `messages` takes the rest).

use super::cursor::{FIXED32, FIXED64, le32, le64};
use crate::scenario::ObjectState;

/// Key offsets of the two complete `ObjectState` layouts of real files (59 bytes: fields 2..=10
/// fixed, `valid` a one-byte varint), in field order 2, 3, ..., 11: written in field order,
/// and in reverse field order.
const STATE_KEYS: [u8; 10] = [0x11, 0x19, 0x21, 0x2d, 0x35, 0x3d, 0x45, 0x4d, 0x55, 0x58];
const STATE_FORWARD: [usize; 10] = [0, 9, 18, 27, 32, 37, 42, 47, 52, 57];
const STATE_REVERSE: [usize; 10] = [50, 41, 32, 27, 22, 17, 12, 7, 2, 0];

/// `ObjectState` in one of the layouts real files use (complete state in field order or in
/// reverse order; invalid state as `center_z` + `valid` in either order), read at fixed
/// offsets; `None` for any other layout.
#[inline]
pub(super) fn object_state_layout(b: &[u8]) -> Option<ObjectState> {
    match b.len() {
        59 => {
            let at = if STATE_KEYS
                .iter()
                .zip(STATE_FORWARD)
                .all(|(&k, o)| b[o] == k)
            {
                STATE_FORWARD
            } else if STATE_KEYS
                .iter()
                .zip(STATE_REVERSE)
                .all(|(&k, o)| b[o] == k)
            {
                STATE_REVERSE
            } else {
                return None;
            };
            let v = b[at[9] + 1];
            if v >= 0x80 {
                return None;
            }
            Some(ObjectState {
                center_x: le64(b, at[0] + 1),
                center_y: le64(b, at[1] + 1),
                center_z: le64(b, at[2] + 1),
                length: le32(b, at[3] + 1),
                width: le32(b, at[4] + 1),
                height: le32(b, at[5] + 1),
                heading: le32(b, at[6] + 1) as f64,
                velocity_x: le32(b, at[7] + 1) as f64,
                velocity_y: le32(b, at[8] + 1) as f64,
                valid: v != 0,
            })
        }
        11 => {
            let (z, v) = if b[0] == 0x21 && b[9] == 0x58 {
                (1, 10)
            } else if b[0] == 0x58 && b[2] == 0x21 {
                (3, 1)
            } else {
                return None;
            };
            if b[v] >= 0x80 {
                return None;
            }
            Some(ObjectState {
                center_z: le64(b, z),
                valid: b[v] != 0,
                ..Default::default()
            })
        }
        _ => None,
    }
}

/// `ObjectState` when every key is one of its one-byte keys with the declared wire type and
/// `valid` is a one-byte varint (any field order, repeats: last wins); `None` otherwise.
#[inline]
pub(super) fn object_state_simple(b: &[u8]) -> Option<ObjectState> {
    let mut s = ObjectState::default();
    let n = b.len();
    let mut i = 0;
    while i < n {
        let k = b[i];
        if k & 7 == FIXED64 {
            if i + 9 > n {
                return None;
            }
            let v = le64(b, i + 1);
            match k {
                0x11 => s.center_x = v,
                0x19 => s.center_y = v,
                0x21 => s.center_z = v,
                _ => return None,
            }
            i += 9;
        } else if k & 7 == FIXED32 {
            if i + 5 > n {
                return None;
            }
            let v = le32(b, i + 1);
            match k {
                0x2d => s.length = v,
                0x35 => s.width = v,
                0x3d => s.height = v,
                0x45 => s.heading = v as f64,
                0x4d => s.velocity_x = v as f64,
                0x55 => s.velocity_y = v as f64,
                _ => return None,
            }
            i += 5;
        } else if k == 0x58 && i + 2 <= n && b[i + 1] < 0x80 {
            s.valid = b[i + 1] != 0;
            i += 2;
        } else {
            return None;
        }
    }
    Some(s)
}
