//! Compact binary buffers for the pages: little-endian `Float32`/`Uint32`/`Uint8` arrays, base64
//! encoded (RFC 4648, standard alphabet with `=` padding), which the page's script decodes with
//! `atob` into typed arrays. A vertex costs 12 bytes of positions (16 characters of base64)
//! instead of ~60 characters as a JSON number list.

use glam::DVec3;

const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Base64 (RFC 4648 §4, padded) of `bytes`.
pub fn base64(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        let chars = [(n >> 18) & 63, (n >> 12) & 63, (n >> 6) & 63, n & 63];
        for (i, c) in chars.iter().enumerate() {
            if i <= chunk.len() {
                out.push(ALPHABET[*c as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Decode padded base64 (the inverse of [`base64`]); `None` for a character outside the
/// alphabet or a length that is not a multiple of 4.
pub fn base64_decode(text: &str) -> Option<Vec<u8>> {
    let bytes = text.as_bytes();
    if bytes.len() % 4 != 0 {
        return None;
    }
    let value = |c: u8| ALPHABET.iter().position(|&a| a == c).map(|p| p as u32);
    let mut out = Vec::with_capacity(bytes.len() / 4 * 3);
    for quad in bytes.chunks(4) {
        let pad = quad.iter().rev().take_while(|&&c| c == b'=').count();
        if pad > 2 {
            return None;
        }
        let mut n = 0u32;
        for &c in &quad[..4 - pad] {
            n = n << 6 | value(c)?;
        }
        n <<= 6 * pad as u32;
        let three = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&three[..3 - pad]);
    }
    Some(out)
}

/// Positions as a flat little-endian Float32 buffer (x0 y0 z0 x1 …), base64.
pub fn positions_f32(points: &[DVec3]) -> String {
    let mut b = Vec::with_capacity(points.len() * 12);
    for p in points {
        for c in p.to_array() {
            b.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    base64(&b)
}

/// Values as a little-endian Float32 buffer, base64 (non-finite values stay NaN/±∞).
pub fn values_f32(values: &[f64]) -> String {
    let mut b = Vec::with_capacity(values.len() * 4);
    for v in values {
        b.extend_from_slice(&(*v as f32).to_le_bytes());
    }
    base64(&b)
}

/// Triangles as a flat little-endian Uint32 buffer (a0 b0 c0 a1 …), base64.
pub fn faces_u32(faces: &[[u32; 3]]) -> String {
    let mut b = Vec::with_capacity(faces.len() * 12);
    for f in faces {
        for i in f {
            b.extend_from_slice(&i.to_le_bytes());
        }
    }
    base64(&b)
}

/// Decode a Float32 buffer written by [`positions_f32`] or [`values_f32`].
pub fn decode_f32(text: &str) -> Option<Vec<f32>> {
    let b = base64_decode(text)?;
    if b.len() % 4 != 0 {
        return None;
    }
    Some(
        b.chunks(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    )
}

/// Decode a Uint32 buffer written by [`faces_u32`].
pub fn decode_u32(text: &str) -> Option<Vec<u32>> {
    let b = base64_decode(text)?;
    if b.len() % 4 != 0 {
        return None;
    }
    Some(
        b.chunks(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors_and_round_trips() {
        // RFC 4648 §10 test vectors.
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), coded);
            assert_eq!(base64_decode(coded).unwrap(), plain.as_bytes());
        }
        let all: Vec<u8> = (0..=255).collect();
        assert_eq!(base64_decode(&base64(&all)).unwrap(), all);
        assert!(base64_decode("Zm9").is_none());
        assert!(base64_decode("Zm9*").is_none());
    }

    #[test]
    fn buffers_are_little_endian_and_decode_back() {
        // 1.0f32 is 0x3F800000: bytes 00 00 80 3F little-endian.
        assert_eq!(
            base64_decode(&values_f32(&[1.0])).unwrap(),
            [0, 0, 0x80, 0x3f]
        );
        assert_eq!(
            base64_decode(&faces_u32(&[[1, 256, 65536]])).unwrap()[..8],
            [1, 0, 0, 0, 0, 1, 0, 0]
        );
        let p = [DVec3::new(1.5, -2.25, 1e3), DVec3::new(0.1, 0.2, 0.3)];
        let back = decode_f32(&positions_f32(&p)).unwrap();
        assert_eq!(back.len(), 6);
        for (i, q) in p.iter().flat_map(|v| v.to_array()).enumerate() {
            assert_eq!(back[i], q as f32);
        }
        assert_eq!(
            decode_u32(&faces_u32(&[[0, 1, 2], [7, 8, u32::MAX]])).unwrap(),
            [0, 1, 2, 7, 8, u32::MAX]
        );
    }
}
