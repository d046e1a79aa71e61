//! A hand-made NIfTI-1 single file, for the readers' and the orientation tests.

/// What goes into a hand-made NIfTI-1 header. The layout is the NIfTI-1 standard's
/// (nifti1.h): offsets in bytes.
pub(crate) struct Nii {
    pub(crate) dim: [i16; 8],
    pub(crate) datatype: i16,
    pub(crate) bitpix: i16,
    pub(crate) pixdim: [f32; 8],
    pub(crate) vox_offset: f32,
    pub(crate) slope: f32,
    pub(crate) inter: f32,
    pub(crate) magic: [u8; 4],
    pub(crate) big: bool,
    /// `srow_x`, `srow_y`, `srow_z`, written with `sform_code` 2 (aligned) when present.
    pub(crate) sform: Option<[[f32; 4]; 3]>,
    /// `(quatern_b, c, d)` and `(qoffset_x, y, z)`, written with `qform_code` 1 when present.
    pub(crate) qform: Option<([f32; 3], [f32; 3])>,
    /// `intent_code` (0: none; 1002: a label map).
    pub(crate) intent: i16,
}

impl Nii {
    /// A 4 x 3 x 2 header of `datatype` with anisotropic pixdim, no scaling, no orientation.
    pub(crate) fn new(datatype: i16, bitpix: i16) -> Nii {
        Nii {
            dim: [3, 4, 3, 2, 1, 1, 1, 1],
            datatype,
            bitpix,
            pixdim: [1.0, 0.9, 1.1, 2.5, 1.0, 1.0, 1.0, 1.0],
            vox_offset: 352.0,
            slope: 0.0,
            inter: 0.0,
            magic: *b"n+1\0",
            big: false,
            sform: None,
            qform: None,
            intent: 0,
        }
    }

    /// The header, the 4-byte extension flag and `data`.
    pub(crate) fn bytes(&self, data: &[u8]) -> Vec<u8> {
        let mut h = vec![0u8; 352];
        let big = self.big;
        let mut put = |at: usize, b: &[u8]| h[at..at + b.len()].copy_from_slice(b);
        let i32b = |v: i32| {
            if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        };
        let i16b = |v: i16| {
            if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        };
        let f32b = |v: f32| {
            if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        };
        put(0, &i32b(348));
        for (i, &d) in self.dim.iter().enumerate() {
            put(40 + 2 * i, &i16b(d));
        }
        put(68, &i16b(self.intent));
        put(70, &i16b(self.datatype));
        put(72, &i16b(self.bitpix));
        for (i, &p) in self.pixdim.iter().enumerate() {
            put(76 + 4 * i, &f32b(p));
        }
        put(108, &f32b(self.vox_offset));
        put(112, &f32b(self.slope));
        put(116, &f32b(self.inter));
        if let Some((q, o)) = self.qform {
            put(252, &i16b(1));
            for (i, v) in q.iter().chain(o.iter()).enumerate() {
                put(256 + 4 * i, &f32b(*v));
            }
        }
        if let Some(rows) = self.sform {
            put(254, &i16b(2));
            for (r, row) in rows.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    put(280 + 16 * r + 4 * c, &f32b(*v));
                }
            }
        }
        put(344, &self.magic);
        h.extend_from_slice(data);
        h
    }
}
